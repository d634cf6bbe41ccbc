// What the configuration harnesses (config_fuzz.cpp, overrides_fuzz.cpp) share: a reader of
// map images that never touches the file system, the split of an input into pieces, and the
// checks a parsed configuration must pass.
#pragma once

#include <charconv>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <optional>
#include <stdexcept>
#include <string>
#include <string_view>
#include <typeinfo>
#include <vector>

#include "core/config.hpp"

namespace tomo::fuzz {

// Stops the run with a message: libFuzzer reports the abort as a crash and keeps the input.
[[noreturn]] inline void finding(const std::string& what) {
  std::fprintf(stderr, "FINDING: %s\n", what.c_str());
  std::fflush(stderr);
  std::abort();
}

// The map images of valid_subapertures and pupil_amplitude given as a path: the path names an
// image "NXxNY[:VALUE[:PERIOD]]" (every PERIOD-th pixel 0, the others VALUE; VALUE 1 and no
// zeros by default); anything else is a missing file. Sides are bounded (at most 4096 and
// 2^23 pixels) so that the harness itself stays small.
inline MapImage fake_image(const std::string& path) {
  std::string_view p(path);
  const auto slash = p.rfind('/');
  if (slash != std::string_view::npos) p.remove_prefix(slash + 1);
  auto read_int = [&](int& v) {
    const auto r = std::from_chars(p.data(), p.data() + p.size(), v);
    if (r.ec != std::errc()) return false;
    p.remove_prefix(std::size_t(r.ptr - p.data()));
    return true;
  };
  MapImage m;
  if (!read_int(m.nx) || p.empty() || p[0] != 'x') throw std::runtime_error("no such file");
  p.remove_prefix(1);
  if (!read_int(m.ny)) throw std::runtime_error("no such file");
  if (m.nx < 0 || m.ny < 0 || m.nx > 4096 || m.ny > 4096 ||
      std::size_t(m.nx) * std::size_t(m.ny) > (std::size_t(1) << 23))
    throw std::runtime_error("an image too large for the fuzz harness");
  double value = 1.0;
  int period = 0;
  if (!p.empty() && p[0] == ':') {
    p.remove_prefix(1);
    const auto r = std::from_chars(p.data(), p.data() + p.size(), value);
    if (r.ec != std::errc()) throw std::runtime_error("not an image value");
    p.remove_prefix(std::size_t(r.ptr - p.data()));
    if (!p.empty() && p[0] == ':') {
      p.remove_prefix(1);
      if (!read_int(period) || period < 0) throw std::runtime_error("not an image period");
    }
  }
  m.values.assign(std::size_t(m.nx) * std::size_t(m.ny), value);
  if (period > 0)
    for (std::size_t i = 0; i < m.values.size(); i += std::size_t(period)) m.values[i] = 0.0;
  return m;
}

inline ConfigOptions fuzz_options() { return {.read_image = fake_image, .base_dir = "maps"}; }

// The pieces of `text` between the separators `sep`.
inline std::vector<std::string> split(std::string_view text, char sep) {
  std::vector<std::string> out;
  for (;;) {
    const auto at = text.find(sep);
    out.emplace_back(text.substr(0, at));
    if (at == std::string_view::npos) return out;
    text.remove_prefix(at + 1);
  }
}

// Checks of an accepted configuration (core/config.hpp): its resolved YAML parses again, with
// no options and no overrides, to the same resolved YAML (the same configuration bit for bit).
inline void check_accepted(const Configuration& c) {
  const std::string resolved = resolved_yaml(c);
  std::string again;
  try {
    again = resolved_yaml(parse_configuration(resolved));
  } catch (const std::exception& e) {
    finding(std::string("the resolved configuration is refused: ") + e.what() + "\n" + resolved);
  }
  if (again != resolved)
    finding("the resolved configuration reads back to another one:\n" + resolved + "\n---\n" +
            again);
}

// Parses with `parse`; a ConfigError is the documented refusal, any other exception a finding.
template <class Parse>
void parse_and_check(Parse&& parse) {
  std::optional<Configuration> c;
  try {
    c.emplace(parse());
  } catch (const ConfigError&) {
    return;
  } catch (const std::exception& e) {
    finding(std::string("an exception other than ConfigError: ") + typeid(e).name() + ": " +
            e.what());
  } catch (...) {
    finding("an exception that is not a std::exception");
  }
  check_accepted(*c);
}

}  // namespace tomo::fuzz
