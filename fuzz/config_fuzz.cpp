// Fuzzes the configuration parser (core/config.hpp): the input is YAML text, optionally
// followed by overrides, each after a NUL byte ("text\0key.path=value\0key.path=value").
// A ConfigError is the documented refusal; any other exception, a sanitizer report, or an
// accepted configuration whose resolved YAML does not read back to itself is a finding
// (config_checks.hpp). Map files named in the YAML are served by fake_image, not read.
#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "config_checks.hpp"
#include "core/config.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view input(reinterpret_cast<const char*>(data), size);
  std::vector<std::string> pieces = tomo::fuzz::split(input, '\0');
  const std::string yaml = std::move(pieces.front());
  const std::vector<std::string> overrides(pieces.begin() + 1, pieces.end());
  tomo::fuzz::parse_and_check(
      [&] { return tomo::parse_configuration(yaml, overrides, tomo::fuzz::fuzz_options()); });
  return 0;
}
