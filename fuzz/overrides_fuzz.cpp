// Fuzzes the overrides ("--set key.path=value", core/config.hpp) on the embedded presets: the
// first byte picks the preset (configs/*.yaml, in preset_names() order), the rest is one
// override per line. The checks are those of config_fuzz.cpp (config_checks.hpp).
#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "config_checks.hpp"
#include "core/config.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size == 0) return 0;
  static const std::vector<std::string> presets = tomo::preset_names();
  const std::string& preset = presets[data[0] % presets.size()];
  const std::string_view text(reinterpret_cast<const char*>(data) + 1, size - 1);
  std::vector<std::string> overrides;
  if (!text.empty()) overrides = tomo::fuzz::split(text, '\n');
  // The preset's text as load_configuration("NAME") reads it, never a file of that name.
  const std::string& yaml = *tomo::preset_text(preset);
  tomo::fuzz::parse_and_check(
      [&] { return tomo::parse_configuration(yaml, overrides, tomo::fuzz::fuzz_options()); });
  return 0;
}
