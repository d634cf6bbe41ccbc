#include "core/config.hpp"

#include <unistd.h>
#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <fstream>
#include <functional>
#include <memory>
#include <optional>
#include <set>
#include <sstream>
#include <thread>

#include "core/spot.hpp"

namespace tomo {

std::string format_number(double v) {
  char text[32];
  const auto r = std::to_chars(text, text + sizeof text, v);
  return std::string(text, r.ptr);
}

int max_threads() {
  const unsigned hw = std::thread::hardware_concurrency();
  return 4 * int(std::clamp(hw, 1U, 4096U));
}

void check_threads(int threads, const std::string& key) {
  if (threads < 0 || threads > max_threads())
    throw ConfigError(key, std::to_string(threads),
                      "0 (OpenMP's default) to " + std::to_string(max_threads()) +
                          " (4 x this machine's " +
                          std::to_string(std::max(1U, std::thread::hardware_concurrency())) +
                          " hardware threads)");
}

ConfigError::ConfigError(std::string key, std::string value, std::string expected)
    : std::runtime_error("configuration error at '" + key + "': got " + value + ", expected " +
                         expected),
      key_(std::move(key)),
      value_(std::move(value)),
      expected_(std::move(expected)) {}

namespace {

std::string one_line(const YAML::Node& node) {
  if (!node.IsDefined() || node.IsNull()) return "nothing";
  YAML::Emitter out;
  out << YAML::Flow << node;
  std::string text = out.c_str();
  std::replace(text.begin(), text.end(), '\n', ' ');
  if (text.size() > 80) text = text.substr(0, 77) + "...";
  return node.IsScalar() ? "'" + text + "'" : text;
}

std::string join(const std::vector<std::string>& words) {
  std::string out;
  for (const auto& w : words) out += (out.empty() ? "" : ", ") + w;
  return out;
}

// A YAML node and the key path that leads to it, for error messages.
class Reader {
 public:
  Reader(YAML::Node node, std::string path) : node_(std::move(node)), path_(std::move(path)) {}

  [[nodiscard]] const std::string& path() const { return path_; }
  [[nodiscard]] const YAML::Node& node() const { return node_; }
  [[nodiscard]] std::string text() const { return one_line(node_); }

  // Checks that this is a mapping whose keys are all in `allowed`.
  const Reader& map(const std::vector<std::string>& allowed) const {
    if (!node_.IsMap()) fail("a mapping with keys " + join(allowed));
    std::set<std::string> seen;
    for (const auto& kv : node_) {
      if (!kv.first.IsScalar())
        throw ConfigError(child_path("?"), one_line(kv.first),
                          "a plain key (one of " + join(allowed) + ")");
      const auto key = kv.first.as<std::string>();
      if (!seen.insert(key).second)
        throw ConfigError(child_path(key), one_line(kv.second), "each key once (repeated key)");
      if (std::find(allowed.begin(), allowed.end(), key) == allowed.end())
        throw ConfigError(child_path(key), one_line(kv.second),
                          "no such key (unknown key; allowed here: " + join(allowed) + ")");
    }
    return *this;
  }
  [[nodiscard]] bool has(const std::string& key) const {
    return node_.IsMap() && node_[key].IsDefined();
  }
  [[nodiscard]] Reader at(const std::string& key) const {
    if (!has(key)) throw ConfigError(child_path(key), "nothing (missing key)", "a value here");
    return {node_[key], child_path(key)};
  }
  [[nodiscard]] std::size_t size(const std::string& what) const {
    if (!node_.IsSequence()) fail("a list of " + what);
    return node_.size();
  }
  [[nodiscard]] Reader element(std::size_t i) const {
    return {node_[i], path_ + "[" + std::to_string(i) + "]"};
  }

  [[nodiscard]] double number() const {
    if (node_.IsScalar()) {
      try {
        return node_.as<double>();
      } catch (const YAML::Exception&) {
      }
    }
    fail("a number");
  }
  [[nodiscard]] int integer() const {
    if (node_.IsScalar()) {
      try {
        return node_.as<int>();
      } catch (const YAML::Exception&) {
      }
    }
    fail("a whole number");
  }
  [[nodiscard]] std::string string() const {
    if (!node_.IsScalar()) fail("a string");
    return node_.as<std::string>();
  }
  [[noreturn]] void fail(const std::string& expected) const {
    throw ConfigError(path_.empty() ? "(document)" : path_, text(), expected);
  }

  // Typed access to a child with a check: `ok` returns true for acceptable values.
  double number(const std::string& key, const std::function<bool(double)>& ok,
                const std::string& expected) const {
    const Reader r = at(key);
    const double v = r.number();
    if (!std::isfinite(v) && expected.find("infinity") == std::string::npos) r.fail(expected);
    if (!ok(v)) r.fail(expected);
    return v;
  }
  double number_or(const std::string& key, double fallback, const std::function<bool(double)>& ok,
                   const std::string& expected) const {
    return has(key) ? number(key, ok, expected) : fallback;
  }
  int integer(const std::string& key, const std::function<bool(int)>& ok,
              const std::string& expected) const {
    const Reader r = at(key);
    const int v = r.integer();
    if (!ok(v)) r.fail(expected);
    return v;
  }
  int integer_or(const std::string& key, int fallback, const std::function<bool(int)>& ok,
                 const std::string& expected) const {
    return has(key) ? integer(key, ok, expected) : fallback;
  }

 private:
  [[nodiscard]] std::string child_path(const std::string& key) const {
    return path_.empty() ? key : path_ + "." + key;
  }
  YAML::Node node_;
  std::string path_;
};

const auto positive = [](double v) { return v > 0.0; };
// lo <= v <= hi: the bounds within which the numerics build (docs/configuration.md, "Bounds").
auto within(double lo, double hi) {
  return [lo, hi](double v) { return v >= lo && v <= hi; };
}
std::string range(double lo, double hi, const std::string& unit) {
  return format_number(lo) + " to " + format_number(hi) + (unit.empty() ? "" : " " + unit);
}
constexpr double kMaxAngleArcsec = 3600;  // a degree off axis
constexpr double kMaxAltitudeM = 1e5;     // the top of the atmosphere

const auto non_negative = [](double v) { return v >= 0.0; };
const auto any_number = [](double) { return true; };

// Reads a key from the entry, else from the defaults block (both named in errors).
struct WithDefaults {
  const Reader& entry;
  const Reader* defaults;
  [[nodiscard]] const Reader* source(const std::string& key) const {
    if (entry.has(key)) return &entry;
    if (defaults != nullptr && defaults->has(key)) return defaults;
    return nullptr;
  }
};

const std::vector<std::string> kWfsKeys = {"subapertures", "valid_threshold",    "range_m",
                                           "noise",        "valid_subapertures", "pupil_amplitude",
                                           "slope_order"};

// The FITS image whose path `r` gives (relative to o.base_dir), through o.read_image; its
// path in `path`. Failures are ConfigErrors at r's key.
MapImage read_map_file(const Reader& r, const ConfigOptions& o, const std::string& expected,
                       std::string& path) {
  path = r.string();
  if (!path.empty() && path[0] != '/' && !o.base_dir.empty()) path = o.base_dir + "/" + path;
  if (!o.read_image)
    r.fail(expected + " (a FITS file is read by the tools and the Python module only)");
  try {
    return o.read_image(path);
  } catch (const std::exception& e) {
    throw ConfigError(r.path(), "'" + path + "' (" + e.what() + ")", expected);
  }
}

// A valid-subaperture map: n rows (row 0 at the lowest y) of n flags, each row a list of 0/1
// or a string of '0'/'1'; or the path of a FITS image of n x n (non-zero: valid).
std::vector<std::uint8_t> read_valid_map(const Reader& r, int n, const ConfigOptions& o) {
  const std::string expected = "a valid-subaperture map of " + std::to_string(n) + " x " +
                               std::to_string(n) +
                               ": a list of rows of 0/1 (row 0 at the lowest y), or the path "
                               "of a FITS image of that size";
  std::vector<std::uint8_t> map;
  if (r.node().IsScalar()) {
    std::string path;
    MapImage img = read_map_file(r, o, expected, path);
    if (img.nx != n || img.ny != n)
      throw ConfigError(r.path(),
                        "'" + path + "', an image of " + std::to_string(img.nx) + " x " +
                            std::to_string(img.ny),
                        expected);
    for (double v : img.values) {
      if (!std::isfinite(v))
        throw ConfigError(r.path(), "'" + path + "' with a non-finite pixel", expected);
      map.push_back(v != 0 ? 1 : 0);
    }
    return map;
  }
  if (r.size("rows of the valid-subaperture map") != std::size_t(n)) r.fail(expected);
  for (int j = 0; j < n; ++j) {
    const Reader row = r.element(std::size_t(j));
    if (row.node().IsScalar()) {
      const std::string text = row.string();
      if (text.size() != std::size_t(n) || text.find_first_not_of("01") != std::string::npos)
        row.fail(expected + " (a row of " + std::to_string(n) + " characters 0 or 1)");
      for (char c : text) map.push_back(c == '1' ? 1 : 0);
      continue;
    }
    if (row.size("flags of a row") != std::size_t(n)) row.fail(expected);
    for (int i = 0; i < n; ++i) {
      const Reader f = row.element(std::size_t(i));
      const int v = f.integer();
      if (v != 0 && v != 1) f.fail("0 or 1");
      map.push_back(std::uint8_t(v));
    }
  }
  return map;
}
// A pupil amplitude map: the path of a FITS image, or a list of rows of numbers (row 0 at the
// lowest y), square, a multiple m of n pixels per side (m pixels per subaperture side, m at
// most kMaxAmplitudePixels), values finite and >= 0. Sets w.amplitude and w.amplitude_side.
constexpr int kMaxAmplitudePixels = 64;
constexpr std::size_t kMaxAmplitudeValues = std::size_t(1) << 22;
void read_amplitude(const Reader& r, WfsConfig& w, const ConfigOptions& o) {
  const int n = w.n_subap;
  const std::string expected =
      "a pupil amplitude map of m n x m n values >= 0 (n = " + std::to_string(n) +
      " subapertures, m from 1 to " + std::to_string(kMaxAmplitudePixels) +
      " pixels per subaperture, at most " + std::to_string(kMaxAmplitudeValues) +
      " values): the path of a FITS image, or a list of rows (row 0 at the lowest y)";
  auto check_side = [&](int nx, int ny, const std::string& what) {
    if (nx != ny || nx < n || nx % n != 0 || nx / n > kMaxAmplitudePixels ||
        std::size_t(nx) * std::size_t(ny) > kMaxAmplitudeValues)
      throw ConfigError(r.path(), what + ", " + std::to_string(nx) + " x " + std::to_string(ny),
                        expected);
  };
  std::vector<double> values;
  int side = 0;
  if (r.node().IsScalar()) {
    std::string path;
    MapImage img = read_map_file(r, o, expected, path);
    check_side(img.nx, img.ny, "'" + path + "', an image");
    values = std::move(img.values);
    side = img.nx;
    for (double v : values)
      if (!(v >= 0.0 && std::isfinite(v)))
        throw ConfigError(r.path(), "'" + path + "' with a pixel of " + format_number(v), expected);
  } else {
    const std::size_t rows = r.size("rows of the pupil amplitude map");
    if (rows > std::size_t(n) * kMaxAmplitudePixels) r.fail(expected);
    side = int(rows);
    for (std::size_t j = 0; j < rows; ++j) {
      const Reader row = r.element(j);
      if (row.size("values of a row") != rows)
        check_side(int(row.size("values of a row")), side, "a map with a row");
      for (std::size_t i = 0; i < rows; ++i) {
        const Reader e = row.element(i);
        const double v = e.number();
        if (!(v >= 0.0 && std::isfinite(v))) e.fail("a finite amplitude >= 0");
        values.push_back(v);
      }
    }
    check_side(side, side, "a map");
  }
  w.amplitude = std::move(values);
  w.amplitude_side = side;
  if (w.valid_map.empty()) return;
  for (int j = 0; j < n; ++j)
    for (int i = 0; i < n; ++i)
      if (w.valid_map[std::size_t(j) * n + i] != 0 && !(amplitude_fraction(w, i, j) > 0.0))
        throw ConfigError(r.path(),
                          "a map with no light in valid subaperture (" + std::to_string(i) + ", " +
                              std::to_string(j) + ")",
                          expected + " that lights every valid subaperture");
}

const std::vector<std::string> kDirectionKeys = {
    "x_arcsec", "y_arcsec", "radius_arcsec", "angle_deg", "ring", "x_rad", "y_rad"};

// A list of directions: each entry gives x/y, or radius/angle, or a ring of `count` stars.
// Calls `add(entry, direction)` for each direction (a ring entry gives several).
void read_directions(const Reader& entry, const std::function<void(Direction)>& add) {
  const bool xy = entry.has("x_arcsec") || entry.has("y_arcsec");
  const bool polar = entry.has("radius_arcsec") || entry.has("angle_deg");
  const bool ring = entry.has("ring");
  const bool rad = entry.has("x_rad") || entry.has("y_rad");  // as resolved_yaml writes them
  if (int(xy) + int(polar) + int(ring) + int(rad) != 1)
    entry.fail("exactly one way to give the direction: x_arcsec/y_arcsec, "
               "radius_arcsec/angle_deg, ring, or x_rad/y_rad");
  if (rad) {
    const double max_rad = kMaxAngleArcsec * kArcsec;
    add({entry.number_or("x_rad", 0.0, within(-max_rad, max_rad),
                         "an angle of " + range(-max_rad, max_rad, "rad")),
         entry.number_or("y_rad", 0.0, within(-max_rad, max_rad),
                         "an angle of " + range(-max_rad, max_rad, "rad"))});
    return;
  }
  if (xy) {
    const auto ok = within(-kMaxAngleArcsec, kMaxAngleArcsec);
    const std::string e = "an angle of " + range(-kMaxAngleArcsec, kMaxAngleArcsec, "arcsec");
    add({entry.number_or("x_arcsec", 0.0, ok, e) * kArcsec,
         entry.number_or("y_arcsec", 0.0, ok, e) * kArcsec});
    return;
  }
  if (polar) {
    const double r = entry.number("radius_arcsec", within(0, kMaxAngleArcsec),
                                  "a radius of " + range(0, kMaxAngleArcsec, "arcsec"));
    const double a = entry.number_or("angle_deg", 0.0, any_number, "a position angle, degrees");
    add({r * kArcsec * std::cos(a * kDeg), r * kArcsec * std::sin(a * kDeg)});
    return;
  }
  const Reader rr = entry.at("ring");
  rr.map({"count", "radius_arcsec", "angle0_deg"});
  // Bounded before the ring is expanded (each star is a WFS or a direction to evaluate).
  const int count = rr.integer(
      "count", [](int v) { return v >= 1 && v <= 1000; }, "a count of 1 to 1000");
  const double r = rr.number("radius_arcsec", within(0, kMaxAngleArcsec),
                             "a radius of " + range(0, kMaxAngleArcsec, "arcsec"));
  const double a0 = rr.number_or("angle0_deg", 0.0, any_number, "a position angle, degrees");
  for (int k = 0; k < count; ++k) {
    const double a = (a0 + 360.0 * k / count) * kDeg;
    add({r * kArcsec * std::cos(a), r * kArcsec * std::sin(a)});
  }
}

std::vector<Layer> read_layers(const Reader& list) {
  std::vector<Layer> layers;
  const std::size_t n = list.size("layers");
  if (n == 0 || n > 1000) list.fail("1 to 1000 layers");
  double sum = 0.0;
  for (std::size_t i = 0; i < n; ++i) {
    const Reader r = list.element(i);
    r.map({"altitude_m", "cn2_fraction", "wind_speed_ms", "wind_direction_deg", "wind_x_ms",
           "wind_y_ms"});
    Layer layer;
    layer.altitude_m = r.number("altitude_m", within(0, kMaxAltitudeM),
                                "an altitude of " + range(0, kMaxAltitudeM, "m"));
    layer.cn2_fraction =
        r.number("cn2_fraction", within(1e-6, 1), "a fraction of " + range(1e-6, 1, ""));
    if (r.has("wind_x_ms") || r.has("wind_y_ms")) {  // components, as resolved_yaml writes them
      if (r.has("wind_speed_ms") || r.has("wind_direction_deg"))
        r.fail("the wind as wind_speed_ms/wind_direction_deg or as wind_x_ms/wind_y_ms, not both");
      const auto ok = within(-kMaxWindMs, kMaxWindMs);
      const std::string e = "a wind component of " + range(-kMaxWindMs, kMaxWindMs, "m/s");
      layer.wind_x_ms = r.number_or("wind_x_ms", 0.0, ok, e);
      layer.wind_y_ms = r.number_or("wind_y_ms", 0.0, ok, e);
    } else {
      const double speed = r.number_or("wind_speed_ms", 0.0, within(0, kMaxWindMs),
                                       "a speed of " + range(0, kMaxWindMs, "m/s"));
      const double dir = r.number_or("wind_direction_deg", 0.0, any_number, "an angle, degrees");
      layer.wind_x_ms = speed * std::cos(dir * kDeg);
      layer.wind_y_ms = speed * std::sin(dir * kDeg);
    }
    sum += layer.cn2_fraction;
    layers.push_back(layer);
  }
  if (std::abs(sum - 1.0) > 1e-3) {
    std::ostringstream s;
    s << "Cn2 fractions summing to " << sum;
    throw ConfigError(list.path() + "[*].cn2_fraction", s.str(), "fractions summing to 1 (+-1e-3)");
  }
  return layers;
}

// The sodium elongation of an LGS WFS's spots (core/spot.hpp), and the check that the
// detector's window holds at least kMinWindowLight of the longest spot (that of a subaperture
// at the pupil's edge, D/2 beyond the launch's offset from the centre).
SodiumElongation read_elongation(const Reader& r, const SlopeNoise& n, double range_m,
                                 double diameter_m, int n_subap) {
  r.map({"sodium_altitude_km", "sodium_half_width_km", "launch_x_m", "launch_y_m"});
  if (!std::isfinite(range_m))
    r.fail("no elongation on an NGS (elongated spots are those of a sodium LGS, a WFS with "
           "range_m)");
  // Every subaperture's spot is imaged once (core/spot.hpp): bound that work.
  const double pixels = double(n_subap) * n_subap * n.window_pixels * n.window_pixels;
  if (pixels > kMaxSpotPixels) {
    std::ostringstream v, e;
    v << n.window_pixels << " (" << n_subap << "^2 subapertures of " << n.window_pixels
      << "^2 pixels)";
    e << "at most " << kMaxSpotPixels
      << " spot pixels per WFS with elongated spots (subapertures^2 x window_pixels^2)";
    throw ConfigError(r.path().substr(0, r.path().rfind('.')) + ".window_pixels", v.str(), e.str());
  }
  SodiumElongation e;
  e.on = true;
  e.altitude_m = r.number_or("sodium_altitude_km", 88.0, within(10, 1000),
                             "a sodium-layer altitude of " + range(10, 1000, "km")) *
                 1e3;
  e.half_width_m =
      r.number_or(
          "sodium_half_width_km", 5.0, [&](double v) { return v > 0 && v * 2e3 < e.altitude_m; },
          "a half width above 0 and below half the layer's altitude (km)") *
      1e3;
  const auto launch = [&](const char* key) {
    return r.number_or(key, 0.0, within(-100, 100),
                       "a launch position in the pupil of " + range(-100, 100, "m"));
  };
  e.launch_x_m = launch("launch_x_m");
  e.launch_y_m = launch("launch_y_m");
  SlopeNoise with = n;
  with.elongation = e;
  const double reach = std::hypot(e.launch_x_m, e.launch_y_m) + 0.5 * diameter_m;
  const SpotImage img = spot_image(with, e.launch_x_m + reach, e.launch_y_m);
  const double held = img.held();
  if (held < kMinWindowLight * img.photons) {
    std::ostringstream v;
    v << n.window_pixels << " (it holds " << 100.0 * held / img.photons
      << "% of the spot of a subaperture " << reach << " m from the launch, "
      << spot_elongation_rad(with, e.launch_x_m + reach, e.launch_y_m) / kArcsec
      << " arcsec rms of elongation)";
    throw ConfigError(r.path().substr(0, r.path().rfind('.')) + ".window_pixels", v.str(),
                      "a window holding at least " + format_number(100.0 * kMinWindowLight) +
                          "% of every subaperture's spot (more pixels, or larger ones)");
  }
  return e;
}

SlopeNoise read_noise(const Reader& r, double range_m, double diameter_m, int n_subap) {
  r.map({"sigma_rad", "photons", "read_noise_e", "spot_fwhm_arcsec", "pixel_scale_arcsec",
         "window_pixels", "elongation"});
  SlopeNoise n;
  if (r.has("sigma_rad")) {
    for (const char* key : {"photons", "read_noise_e", "spot_fwhm_arcsec", "pixel_scale_arcsec",
                            "window_pixels", "elongation"})
      if (r.has(key))
        r.fail(std::string("either sigma_rad alone or photons with its detector keys, not both (") +
               key + " given with sigma_rad)");
    // Below 1e-10 rad the float normal equations no longer hold the regulariser.
    n.sigma_rad = r.number("sigma_rad", within(kMinSigmaRad, kMaxSigmaRad),
                           "a slope noise of " + range(kMinSigmaRad, kMaxSigmaRad, "rad"));
    return n;
  }
  n.photons = r.number("photons", within(1e-3, 1e12),
                       "photo-electrons per subaperture and frame, " + range(1e-3, 1e12, ""));
  n.read_noise_e =
      r.number_or("read_noise_e", 0.0, within(0, 1e4), "a read noise of " + range(0, 1e4, "e-"));
  n.spot_fwhm_rad = r.number_or("spot_fwhm_arcsec", 1.0, within(1e-3, 100),
                                "a spot FWHM of " + range(1e-3, 100, "arcsec")) *
                    kArcsec;
  n.pixel_rad = r.number_or("pixel_scale_arcsec", 0.5, within(1e-3, 100),
                            "a pixel scale of " + range(1e-3, 100, "arcsec")) *
                kArcsec;
  n.window_pixels = r.integer_or(
      "window_pixels", 6, [](int v) { return v >= 2 && v <= 1000; },
      "a window of 2 to 1000 pixels");
  n.sigma_rad =
      centroid_noise_rad(n.photons, n.read_noise_e, n.spot_fwhm_rad, n.pixel_rad, n.window_pixels);
  if (r.has("elongation")) {
    n.elongation = read_elongation(r.at("elongation"), n, range_m, diameter_m, n_subap);
    // The rms of the spot next to the launch, a lower bound of the WFS's (the geometry sets
    // the rms over its subapertures); for the range check.
    const SlopeCovariance c =
        centroid_covariance(spot_image(n, n.elongation.launch_x_m, n.elongation.launch_y_m));
    n.sigma_rad = std::sqrt(0.5 * (c.xx + c.yy));
  }
  if (!(n.sigma_rad >= kMinSigmaRad && n.sigma_rad <= kMaxSigmaRad))
    throw ConfigError(r.path(),
                      "a detector giving a slope noise of " + format_number(n.sigma_rad) + " rad",
                      "a slope noise of " + range(kMinSigmaRad, kMaxSigmaRad, "rad"));
  return n;
}

// The error of a configuration that needs more than half the machine's memory: its grids
// `need` bytes, or (`early`: before the geometry is built) its grids and maps at least that.
[[noreturn]] void refuse_memory(int oversampling, std::size_t need, bool early) {
  std::ostringstream v, e;
  v << oversampling << (early ? " (the grids and maps need at least " : " (the grids need ")
    << static_cast<double>(need) / double(1 << 30) << " GiB)";
  e << "grids that fit in half the machine's memory ("
    << static_cast<double>(physical_memory_bytes()) / double(1 << 30) << " GiB)";
  throw ConfigError("reconstruction.oversampling", v.str(), e.str());
}

void read_wfs(const Reader& root, const std::vector<Layer>& atmosphere, GeometryConfig& g,
              const ConfigOptions& options) {
  // The memory check of parse_configuration, made as the WFS are read, before an entry is
  // copied (a ring entry makes one copy per star) or built: on a lower bound of the grids'
  // memory (solver_memory_bytes: two node buffers of doubles per WFS and time offset) plus
  // the maps the WFS carry, in the three copies parsing keeps (this list, the geometry's
  // configuration and its WFS). Without it a ring of 1000 WFS of 2000 x 2000 subapertures
  // took hours to be refused, and one of 1000 amplitude maps of 2048 x 2048 ran out of memory.
  std::size_t memory = 0;
  std::unique_ptr<Reader> defaults;
  if (root.has("wfs_defaults")) {
    defaults = std::make_unique<Reader>(root.at("wfs_defaults"));
    defaults->map(kWfsKeys);
  }
  const Reader list = root.at("wfs");
  const std::size_t n = list.size("wavefront sensors");
  if (n == 0) list.fail("at least one wavefront sensor");
  double top = 0.0;
  for (const Layer& l : atmosphere) top = std::max(top, l.altitude_m);
  for (const Layer& l : g.layers) top = std::max(top, l.altitude_m);
  for (std::size_t i = 0; i < n; ++i) {
    const Reader entry = list.element(i);
    std::vector<std::string> keys = kWfsKeys;
    keys.insert(keys.end(), kDirectionKeys.begin(), kDirectionKeys.end());
    entry.map(keys);
    const WithDefaults src{entry, defaults.get()};
    auto need = [&](const std::string& key) -> const Reader& {
      const Reader* s = src.source(key);
      if (s == nullptr) (void)entry.at(key);  // throws: missing key
      return *s;
    };
    WfsConfig w;
    w.n_subap = need("subapertures")
                    .integer(
                        "subapertures", [](int v) { return v >= 1 && v <= 2000; },
                        "a number of subapertures from 1 to 2000");
    w.pitch_m = g.telescope.diameter_m / w.n_subap;
    if (const Reader* s = src.source("valid_threshold"))
      w.valid_threshold = s->number(
          "valid_threshold", [](double v) { return v > 0 && v <= 1; },
          "an illuminated fraction in (0, 1]");
    if (const Reader* s = src.source("range_m")) {
      const Reader r = s->at("range_m");
      w.star.range_m =
          s->number("range_m", within(1, 1e7),
                    "a guide-star range of " + range(1, 1e7, "m") + " (leave it out for an NGS)");
      if (w.star.range_m <= top) {
        std::ostringstream e;
        e << "an LGS range above the highest layer (" << top << " m)";
        r.fail(e.str());
      }
    }
    w.noise =
        read_noise(need("noise").at("noise"), w.star.range_m, g.telescope.diameter_m, w.n_subap);
    if (const Reader* s = src.source("valid_subapertures"))
      w.valid_map = read_valid_map(s->at("valid_subapertures"), w.n_subap, options);
    if (const Reader* s = src.source("pupil_amplitude"))
      read_amplitude(s->at("pupil_amplitude"), w, options);
    if (const Reader* s = src.source("slope_order")) {
      const Reader r = s->at("slope_order");
      const std::string order = r.string();
      if (order != "xxyy" && order != "xyxy")
        r.fail("xxyy (all x then all y, the engine's) or xyxy (x, y of each subaperture)");
      w.slope_order = order == "xyxy" ? SlopeOrder::kXyxy : SlopeOrder::kXxyy;
    }
    const auto side = std::size_t(w.n_subap) * std::size_t(g.oversampling) + 1;
    const std::size_t per_wfs = 2 * side * side * sizeof(double) +
                                3 * (w.amplitude.size() * sizeof(double) + w.valid_map.size());
    std::vector<Direction> directions;
    read_directions(entry, [&](Direction d) { directions.push_back(d); });
    memory += directions.size() * per_wfs;
    if (memory > physical_memory_bytes() / 2) refuse_memory(g.oversampling, memory, true);
    for (const Direction& d : directions) {
      WfsConfig copy = w;
      copy.star.direction = d;
      g.wfs.push_back(copy);
    }
  }
}

void read_time_offsets(const Reader& root, GeometryConfig& g) {
  g.offsets_frames = {0};
  if (!root.has("time_offsets")) return;
  const Reader r = root.at("time_offsets");
  r.map({"dt_s", "count", "dt_max_s"});
  std::vector<std::pair<double, Reader>> dts;
  if (r.has("dt_s")) {
    if (r.has("count") || r.has("dt_max_s"))
      r.fail("either dt_s (a list) or count with dt_max_s, not both");
    const Reader list = r.at("dt_s");
    const std::size_t n = list.size("time offsets in seconds");
    if (n > 1000) list.fail("at most 1000 time offsets");  // before they are checked pairwise
    for (std::size_t i = 0; i < n; ++i) dts.emplace_back(list.element(i).number(), list.element(i));
  } else if (r.has("count") || r.has("dt_max_s")) {
    // Bounded before the offsets are expanded and checked pairwise.
    const int n = r.integer(
        "count", [](int v) { return v >= 0 && v <= 1000; }, "a number of steps of 0 to 1000");
    const double dt_max =
        r.number("dt_max_s", within(1e-6, 1e4), "a time of " + range(1e-6, 1e4, "s"));
    for (int j = 1; j <= n; ++j) dts.emplace_back(dt_max * j / n, r.at("dt_max_s"));
  }
  const double frame = 1.0 / g.frame_rate_hz;
  for (const auto& [dt, where] : dts) {
    const double frames = dt * g.frame_rate_hz;
    // Whole frames from 1 to 1e7 once rounded (the bound on the rounded count, so that the
    // resolved configuration's dt = frames / rate reads back to the same count).
    if (!(frames >= 0.5 && frames < 1e7 + 0.5)) {
      std::ostringstream e;
      e << "a positive time offset that rounds to a whole number of frames from 1 to 1e7 (one "
           "frame is "
        << frame * 1e3 << " ms at " << g.frame_rate_hz << " Hz)";
      throw ConfigError(where.path(), where.text() + " (" + format_number(frames) + " frames)",
                        e.str());
    }
    const long rounded = std::lround(frames);
    if (std::find(g.offsets_frames.begin(), g.offsets_frames.end(), rounded) !=
        g.offsets_frames.end())
      throw ConfigError(where.path(), where.text() + " (" + std::to_string(rounded) + " frames)",
                        "time offsets that differ by at least one whole frame");
    g.offsets_frames.push_back(static_cast<int>(rounded));
  }
  std::sort(g.offsets_frames.begin(), g.offsets_frames.end());
}

void apply_override(YAML::Node& root, const std::string& text) {
  const auto eq = text.find('=');
  if (eq == std::string::npos || eq == 0)
    throw ConfigError("--set", "'" + text + "'", "key.path=value");
  const std::string path = text.substr(0, eq);
  YAML::Node value;
  try {
    value = YAML::Load(text.substr(eq + 1));
  } catch (const YAML::Exception& e) {
    throw ConfigError(path, "'" + text.substr(eq + 1) + "'",
                      std::string("valid YAML (") + e.what() + ")");
  }
  std::vector<std::string> parts;
  std::stringstream ss(path);
  for (std::string part; std::getline(ss, part, '.');) parts.push_back(part);
  YAML::Node cur = root;
  std::string walked;
  for (std::size_t k = 0; k < parts.size(); ++k) {
    const std::string& p = parts[k];
    walked += (walked.empty() ? "" : ".") + p;
    YAML::Node next;
    if (cur.IsSequence()) {
      if (p.empty() || p.size() > 9 || !std::all_of(p.begin(), p.end(), ::isdigit))
        throw ConfigError(walked, "'" + p + "'", "an index into a list (digits only)");
      const std::size_t idx = std::stoul(p);
      if (idx >= cur.size())
        throw ConfigError(walked, "'" + p + "'",
                          "an index below the list's length " + std::to_string(cur.size()));
      next.reset(cur[idx]);
    } else {
      if (!cur.IsMap() && cur.IsDefined() && !cur.IsNull())
        throw ConfigError(walked, one_line(cur), "a mapping to set '" + p + "' in");
      next.reset(cur[p]);
    }
    if (k + 1 == parts.size()) {
      next = value;  // assigns through to the tree
    }
    cur.reset(next);
  }
}

}  // namespace

Configuration parse_configuration(const std::string& yaml_text,
                                  const std::vector<std::string>& overrides,
                                  const ConfigOptions& options) {
  YAML::Node doc;
  try {
    doc = YAML::Load(yaml_text);
  } catch (const YAML::Exception& e) {
    throw ConfigError("(document)", "text that is not YAML",
                      std::string("valid YAML: ") + e.what());
  }
  for (const auto& o : overrides) apply_override(doc, o);
  const Reader root(doc, "");
  root.map({"name", "description", "telescope", "frame_rate_hz", "atmosphere", "wfs_defaults",
            "wfs", "science", "time_offsets", "reconstruction"});

  GeometryConfig g;
  AtmosphereConfig atmosphere;
  g.name = root.has("name") ? root.at("name").string() : "unnamed";

  const Reader tel = root.at("telescope");
  tel.map({"diameter_m", "central_obstruction_m"});
  g.telescope.diameter_m =
      tel.number("diameter_m", within(0.1, 1000), "a diameter of " + range(0.1, 1000, "m"));
  g.telescope.obstruction_m = tel.number_or(
      "central_obstruction_m", 0.0, [&](double v) { return v >= 0 && v < g.telescope.diameter_m; },
      "an obstruction >= 0 m and smaller than the diameter");
  g.frame_rate_hz =
      root.number("frame_rate_hz", within(0.01, 1e6), "a loop rate of " + range(0.01, 1e6, "Hz"));

  const Reader atm = root.at("atmosphere");
  atm.map({"r0_m", "outer_scale_m", "layers"});
  atmosphere.r0_m = atm.number("r0_m", within(1e-3, 100),
                               "a Fried parameter of " + range(1e-3, 100, "m") + " (at 500 nm)");
  atmosphere.outer_scale_m =
      atm.number("outer_scale_m", within(0.1, 1e6), "an outer scale of " + range(0.1, 1e6, "m"));
  atmosphere.layers = read_layers(atm.at("layers"));
  // The model's turbulence: the atmosphere's r0 and L0, its layers unless
  // reconstruction.layers gives others.
  g.r0_m = atmosphere.r0_m;
  g.outer_scale_m = atmosphere.outer_scale_m;
  g.layers = atmosphere.layers;
  if (root.has("reconstruction")) {
    const Reader rec = root.at("reconstruction");
    rec.map({"oversampling", "epsilon", "layers", "cone_coordinates"});
    g.oversampling = rec.integer_or(
        "oversampling", 1, [](int v) { return v >= 1 && v <= 4; },
        "grid points per subaperture side, 1 to 4");
    g.epsilon = rec.number_or("epsilon", g.epsilon, within(1e-12, 1e6),
                              "a relative Tikhonov weight of " + range(1e-12, 1e6, ""));
    if (rec.has("layers")) {
      const Reader l = rec.at("layers");
      if (!(l.node().IsScalar() && l.string() == "atmosphere")) g.layers = read_layers(l);
    }
  }
  read_wfs(root, atmosphere.layers, g, options);
  // Cone coordinates: "auto" (default) uses them when every WFS is an LGS at one range.
  {
    std::string mode = "auto";
    Reader where(YAML::Node(), "reconstruction.cone_coordinates");
    if (root.has("reconstruction") && root.at("reconstruction").has("cone_coordinates")) {
      where = root.at("reconstruction").at("cone_coordinates");
      const YAML::Node& n = where.node();
      if (n.IsScalar() && (n.as<std::string>() == "auto" || n.as<std::string>() == "true" ||
                           n.as<std::string>() == "false"))
        mode = n.as<std::string>();
      else
        where.fail("true, false or auto");
    }
    bool one_range = true;
    for (const WfsConfig& w : g.wfs)
      one_range = one_range && w.star.is_lgs() && w.star.range_m == g.wfs[0].star.range_m;
    if (mode == "true" && !one_range)
      where.fail("cone coordinates only when every WFS is an LGS at one range");
    if (mode == "true" || (mode == "auto" && one_range)) g.cone_range_m = g.wfs[0].star.range_m;
  }
  if (root.has("science")) {
    const Reader list = root.at("science");
    const std::size_t n = list.size("science directions");
    for (std::size_t i = 0; i < n; ++i) {
      const Reader e = list.element(i);
      e.map(kDirectionKeys);
      read_directions(e, [&](Direction d) { g.science.push_back(d); });
    }
  }
  read_time_offsets(root, g);
  std::optional<SystemGeometry> geometry;
  try {
    geometry.emplace(g);
  } catch (const std::length_error& e) {
    std::ostringstream expected;
    expected << "grids that fit in half the machine's memory ("
             << static_cast<double>(physical_memory_bytes()) / double(1 << 30) << " GiB)";
    throw ConfigError("reconstruction.oversampling",
                      std::to_string(g.oversampling) + " (" + e.what() + ")", expected.str());
  } catch (const std::invalid_argument& e) {
    throw ConfigError("(geometry)", e.what(), "a geometry the engine can reconstruct");
  }
  const std::size_t need = solver_memory_bytes(*geometry, sizeof(double));
  if (need > physical_memory_bytes() / 2) refuse_memory(g.oversampling, need, false);
  return {std::move(*geometry), std::move(atmosphere)};
}

namespace {

void emit_layers(YAML::Emitter& out, const std::vector<Layer>& layers) {
  out << YAML::BeginSeq;
  for (const Layer& l : layers)
    out << YAML::Flow << YAML::BeginMap << YAML::Key << "altitude_m" << YAML::Value << l.altitude_m
        << YAML::Key << "cn2_fraction" << YAML::Value << l.cn2_fraction << YAML::Key << "wind_x_ms"
        << YAML::Value << l.wind_x_ms << YAML::Key << "wind_y_ms" << YAML::Value << l.wind_y_ms
        << YAML::EndMap;
  out << YAML::EndSeq;
}

void emit_direction(YAML::Emitter& out, const Direction& d) {
  out << YAML::Key << "x_rad" << YAML::Value << d.x_rad << YAML::Key << "y_rad" << YAML::Value
      << d.y_rad;
}

}  // namespace

std::string resolved_yaml(const Configuration& c) {
  const GeometryConfig& g = c.geometry.config();
  YAML::Emitter out;
  out.SetDoublePrecision(17);
  out << YAML::Comment("resolved: every override applied, every default filled in");
  out << YAML::BeginMap;
  out << YAML::Key << "name" << YAML::Value << g.name;
  out << YAML::Key << "telescope" << YAML::Value << YAML::Flow << YAML::BeginMap << YAML::Key
      << "diameter_m" << YAML::Value << g.telescope.diameter_m << YAML::Key
      << "central_obstruction_m" << YAML::Value << g.telescope.obstruction_m << YAML::EndMap;
  out << YAML::Key << "frame_rate_hz" << YAML::Value << g.frame_rate_hz;
  out << YAML::Key << "atmosphere" << YAML::Value << YAML::BeginMap;
  out << YAML::Key << "r0_m" << YAML::Value << c.atmosphere.r0_m;
  out << YAML::Key << "outer_scale_m" << YAML::Value << c.atmosphere.outer_scale_m;
  out << YAML::Key << "layers" << YAML::Value;
  emit_layers(out, c.atmosphere.layers);
  out << YAML::EndMap;
  out << YAML::Key << "wfs" << YAML::Value << YAML::BeginSeq;
  for (const WfsConfig& w : g.wfs) {
    out << YAML::Flow << YAML::BeginMap;
    emit_direction(out, w.star.direction);
    if (w.star.is_lgs()) out << YAML::Key << "range_m" << YAML::Value << w.star.range_m;
    out << YAML::Key << "subapertures" << YAML::Value << w.n_subap;
    out << YAML::Key << "valid_threshold" << YAML::Value << w.valid_threshold;
    if (!w.valid_map.empty()) {  // written out: the resolved file needs no other file
      out << YAML::Key << "valid_subapertures" << YAML::Value << YAML::Flow << YAML::BeginSeq;
      for (int j = 0; j < w.n_subap; ++j) {
        std::string row;
        for (int i = 0; i < w.n_subap; ++i)
          row += w.valid_map[std::size_t(j) * w.n_subap + i] != 0 ? '1' : '0';
        out << YAML::DoubleQuoted << row;
      }
      out << YAML::EndSeq;
    }
    if (!w.amplitude.empty()) {  // written out too
      out << YAML::Key << "pupil_amplitude" << YAML::Value << YAML::BeginSeq;
      for (int j = 0; j < w.amplitude_side; ++j) {
        out << YAML::Flow << YAML::BeginSeq;
        for (int i = 0; i < w.amplitude_side; ++i)
          out << w.amplitude[std::size_t(j) * w.amplitude_side + i];
        out << YAML::EndSeq;
      }
      out << YAML::EndSeq;
    }
    if (w.slope_order)
      out << YAML::Key << "slope_order" << YAML::Value << to_string(*w.slope_order);
    // The noise as the slope rms it resolves to; with elongated spots, whose covariance per
    // subaperture one rms does not give, the detector model and the elongation.
    out << YAML::Key << "noise" << YAML::Value << YAML::Flow << YAML::BeginMap;
    if (const SodiumElongation& e = w.noise.elongation; e.on) {
      out << YAML::Key << "photons" << YAML::Value << w.noise.photons << YAML::Key << "read_noise_e"
          << YAML::Value << w.noise.read_noise_e << YAML::Key << "spot_fwhm_arcsec" << YAML::Value
          << w.noise.spot_fwhm_rad / kArcsec << YAML::Key << "pixel_scale_arcsec" << YAML::Value
          << w.noise.pixel_rad / kArcsec << YAML::Key << "window_pixels" << YAML::Value
          << w.noise.window_pixels << YAML::Key << "elongation" << YAML::Value << YAML::Flow
          << YAML::BeginMap << YAML::Key << "sodium_altitude_km" << YAML::Value
          << e.altitude_m / 1e3 << YAML::Key << "sodium_half_width_km" << YAML::Value
          << e.half_width_m / 1e3 << YAML::Key << "launch_x_m" << YAML::Value << e.launch_x_m
          << YAML::Key << "launch_y_m" << YAML::Value << e.launch_y_m << YAML::EndMap;
    } else {
      out << YAML::Key << "sigma_rad" << YAML::Value << w.noise.sigma_rad;
    }
    out << YAML::EndMap;
    out << YAML::EndMap;
  }
  out << YAML::EndSeq;
  out << YAML::Key << "science" << YAML::Value << YAML::BeginSeq;
  for (const Direction& d : g.science) {
    out << YAML::Flow << YAML::BeginMap;
    emit_direction(out, d);
    out << YAML::EndMap;
  }
  out << YAML::EndSeq;
  out << YAML::Key << "time_offsets" << YAML::Value << YAML::Flow << YAML::BeginMap << YAML::Key
      << "dt_s" << YAML::Value << YAML::Flow << YAML::BeginSeq;
  for (std::size_t k = 1; k < g.offsets_frames.size(); ++k)
    out << g.offsets_frames[k] / g.frame_rate_hz;
  out << YAML::EndSeq << YAML::EndMap;
  out << YAML::Key << "reconstruction" << YAML::Value << YAML::BeginMap;
  out << YAML::Key << "oversampling" << YAML::Value << g.oversampling;
  out << YAML::Key << "epsilon" << YAML::Value << g.epsilon;
  out << YAML::Key << "cone_coordinates" << YAML::Value
      << (std::isfinite(g.cone_range_m) ? "true" : "false");
  out << YAML::Key << "layers" << YAML::Value;
  emit_layers(out, g.layers);
  out << YAML::EndMap;
  out << YAML::EndMap;
  return std::string(out.c_str()) + "\n";
}

SystemGeometry parse_config(const std::string& yaml_text,
                            const std::vector<std::string>& overrides) {
  return parse_configuration(yaml_text, overrides).geometry;
}

Configuration load_configuration(const std::string& source,
                                 const std::vector<std::string>& overrides, ConfigOptions options) {
  std::ifstream file(source);
  if (file) {
    std::stringstream text;
    text << file.rdbuf();
    if (options.base_dir.empty()) {
      const auto slash = source.find_last_of('/');
      options.base_dir = slash == std::string::npos ? "" : source.substr(0, slash);
    }
    return parse_configuration(text.str(), overrides, options);
  }
  if (const std::string* text = preset_text(source))
    return parse_configuration(*text, overrides, options);
  throw ConfigError("CONFIG", "'" + source + "'",
                    "a readable YAML file or a preset name (" + join(preset_names()) + ")");
}

SystemGeometry load_config(const std::string& source, const std::vector<std::string>& overrides) {
  return load_configuration(source, overrides).geometry;
}

std::size_t physical_memory_bytes() {
  const long pages = sysconf(_SC_PHYS_PAGES);
  const long page = sysconf(_SC_PAGE_SIZE);
  return (pages > 0 && page > 0) ? std::size_t(pages) * std::size_t(page) : std::size_t(1) << 34;
}

}  // namespace tomo
