// YAML configuration: the only place where configuration units (arcsec, degrees, km/s-free
// SI otherwise) are converted to the engine's SI values. The schema is documented in
// docs/configuration.md; every key is checked, and an unknown key is an error.
#pragma once

#include <functional>
#include <stdexcept>
#include <string>
#include <vector>

#include "core/geometry.hpp"

namespace tomo {

// A configuration error names the key path, the offending value and what was expected.
class ConfigError : public std::runtime_error {
 public:
  ConfigError(std::string key, std::string value, std::string expected);
  [[nodiscard]] const std::string& key() const { return key_; }
  [[nodiscard]] const std::string& value() const { return value_; }
  [[nodiscard]] const std::string& expected() const { return expected_; }

 private:
  std::string key_, value_, expected_;
};

// The simulated atmosphere of a configuration (its `atmosphere` section): the truth that the
// simulation (sim/) draws its phase screens and telemetry from. The reconstruction layers of
// the geometry are these unless `reconstruction.layers` gives others; r0 and L0 are the
// model's too.
struct AtmosphereConfig {
  double r0_m = 0.156;          // Fried parameter at 500 nm, whole atmosphere
  double outer_scale_m = 30.0;  // von Karman outer scale
  std::vector<Layer> layers;    // the true turbulence layers (altitudes, fractions, winds)
};

// A whole configuration: the geometry the engine reconstructs with, and the atmosphere a
// simulation draws.
struct Configuration {
  SystemGeometry geometry;
  AtmosphereConfig atmosphere;
};

// What the parser needs from outside the core for some keys: the reader of FITS images (the
// valid-subaperture maps given as a file; io::config_options() provides it, and without one a
// file is refused) and the folder that relative paths start from.
struct MapImage {
  int nx = 0, ny = 0;
  std::vector<double> values;  // ny rows of nx, x fastest
};
struct ConfigOptions {
  std::function<MapImage(const std::string& path)> read_image;
  std::string base_dir;  // empty: the current folder
};

// Parses YAML text, applies `overrides` ("key.path=value", the value itself YAML; sequence
// elements by index: "wfs.0.noise.sigma_rad=1e-7"), validates everything and returns the
// completed geometry (valid subapertures and grids included).
Configuration parse_configuration(const std::string& yaml_text,
                                  const std::vector<std::string>& overrides = {},
                                  const ConfigOptions& options = {});
// The geometry alone.
SystemGeometry parse_config(const std::string& yaml_text,
                            const std::vector<std::string>& overrides = {});

// `source` is a file path or the name of an embedded preset (configs/NAME.yaml); relative
// paths in a file start from its folder.
Configuration load_configuration(const std::string& source,
                                 const std::vector<std::string>& overrides = {},
                                 ConfigOptions options = {});
SystemGeometry load_config(const std::string& source,
                           const std::vector<std::string>& overrides = {});

// The bounds of a slope noise, rad (below the lower one the float normal equations no longer
// hold the regulariser).
inline constexpr double kMinSigmaRad = 1e-10;
inline constexpr double kMaxSigmaRad = 1e-3;
// The bound of a wind component or speed, m/s (faster than any jet stream).
inline constexpr double kMaxWindMs = 200;
// The bound of a PCG iteration count, per frame or per solve (the reconstructor, the tools and
// the C interface).
inline constexpr int kMaxIterations = 100'000;

// A number as its shortest text that reads back to it ("0.1", "1e+300"), for messages.
std::string format_number(double v);

// The largest thread count the engine takes (reconstructor, operators, tools, C interface):
// 4 times the machine's hardware threads, so that oversubscription can be tried but a count
// that would exhaust the OpenMP runtime is refused.
int max_threads();
// ConfigError naming `key` unless 0 <= threads <= max_threads() (0: OpenMP's default).
void check_threads(int threads, const std::string& key);

// The configuration as YAML with every override applied and every default filled in (tomo
// config, and the CONFIG extension of the files the tools write). Parsed again it gives the
// same geometry and atmosphere, bit for bit: numbers are written with 17 significant digits,
// directions in radians (x_rad, y_rad), winds as components (wind_x_ms, wind_y_ms), the time
// offsets in seconds, and each WFS's noise as the slope rms it resolves to (with elongated
// LGS spots, its detector model and elongation: their covariances are not one rms).
std::string resolved_yaml(const Configuration& c);

// Embedded presets, compiled in from configs/*.yaml.
std::vector<std::string> preset_names();
const std::string* preset_text(const std::string& name);  // nullptr when unknown

// Memory of the machine, bytes (the limit configurations are checked against).
std::size_t physical_memory_bytes();

}  // namespace tomo
