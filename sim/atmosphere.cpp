#include "sim/atmosphere.hpp"

#include "fft/fft_size.hpp"

#include <algorithm>
#include <cmath>
#include <sstream>
#include <stdexcept>

namespace tomo::sim {

namespace {

struct Box {
  double xmin = kInfinity, xmax = -kInfinity, ymin = kInfinity, ymax = -kInfinity;
  void add(double cx, double cy, double half) {
    xmin = std::min(xmin, cx - half);
    xmax = std::max(xmax, cx + half);
    ymin = std::min(ymin, cy - half);
    ymax = std::max(ymax, cy + half);
  }
};

constexpr int kAutoLimit = 2048;  // beyond this, the automatic spacing doubles to pitch / 2

}  // namespace

std::vector<ScreenLayout> plan_screens(const AtmosphereConfig& atm, const SystemGeometry& g,
                                       const ScreenOptions& options) {
  if (atm.layers.empty()) throw std::invalid_argument("atmosphere: no turbulence layer");
  if (g.wfs().empty()) throw std::invalid_argument("atmosphere: no wavefront sensor");
  double pitch = kInfinity;
  for (const Wfs& w : g.wfs()) pitch = std::min(pitch, w.pitch_m);

  std::vector<Box> boxes;
  for (const Layer& layer : atm.layers) {
    const double h = layer.altitude_m;
    Box box;
    for (const Wfs& w : g.wfs())
      box.add(h * w.star.direction.x_rad, h * w.star.direction.y_rad,
              0.5 * w.n_subap * w.pitch_m * w.star.cone(h));
    for (const Direction& s : g.science())
      box.add(h * s.x_rad, h * s.y_rad, 0.5 * g.telescope().diameter_m);
    boxes.push_back(box);
  }

  const auto sizes = [&](double dx) {
    std::vector<int> n;
    for (std::size_t l = 0; l < boxes.size(); ++l) {
      if (options.size > 0) {
        n.push_back(options.size);
        continue;
      }
      const Layer& layer = atm.layers[l];
      const double extent = std::max(boxes[l].xmax - boxes[l].xmin, boxes[l].ymax - boxes[l].ymin);
      const double speed = std::max(std::hypot(layer.wind_x_ms, layer.wind_y_ms),
                                    std::max(options.min_speed_ms, 0.0));
      const double side = std::max(2.0 * extent, extent + 2.0 * speed * options.duration_s);
      n.push_back(fft_friendly_size(static_cast<int>(std::ceil(side / dx - 1e-9)), 8));
    }
    return n;
  };

  double dx = options.spacing_m > 0.0 ? options.spacing_m : pitch / 4.0;
  std::vector<int> n = sizes(dx);
  if (options.spacing_m <= 0.0 && *std::max_element(n.begin(), n.end()) > kAutoLimit) {
    dx = pitch / 2.0;
    n = sizes(dx);
  }

  std::vector<ScreenLayout> out;
  for (std::size_t l = 0; l < boxes.size(); ++l) {
    ScreenLayout s;
    s.dx = dx;
    s.n = options.size > 0 ? options.size : std::min(n[l], options.max_size);
    s.extent_x = boxes[l].xmax - boxes[l].xmin;
    s.extent_y = boxes[l].ymax - boxes[l].ymin;
    const double side = s.n * dx;
    // The footprint plus one bilinear cell must fit between two seams.
    if (side < std::max(s.extent_x, s.extent_y) + 2.0 * dx) {
      std::ostringstream m;
      m << "atmosphere: layer " << l << " footprint (" << std::max(s.extent_x, s.extent_y)
        << " m) does not fit a " << s.n << " x " << s.n << " screen of spacing " << dx << " m";
      throw std::invalid_argument(m.str());
    }
    s.origin_x = 0.5 * side - 0.5 * (boxes[l].xmin + boxes[l].xmax);
    s.origin_y = 0.5 * side - 0.5 * (boxes[l].ymin + boxes[l].ymax);
    out.push_back(s);
  }
  return out;
}

FrozenFlowAtmosphere::FrozenFlowAtmosphere(const AtmosphereConfig& atm, const SystemGeometry& g,
                                           std::uint64_t seed, const ScreenOptions& options)
    : layers_(atm.layers), layouts_(plan_screens(atm, g, options)), changes_(atm.layers.size()) {
  // The screens (double), and the complex spectrum each is drawn from, against half the
  // machine's memory: refused at the key, before any is drawn.
  double bytes = 0;
  for (const ScreenLayout& s : layouts_) bytes += double(s.n) * s.n * sizeof(double);
  double largest = 0;
  for (const ScreenLayout& s : layouts_) largest = std::max(largest, double(s.n) * s.n * 16.0);
  const double have = double(physical_memory_bytes()) / 2;
  if (bytes + largest > have)
    throw ConfigError("atmosphere.layers",
                      std::to_string(layouts_.size()) + " layers whose phase screens need " +
                          format_number(std::round((bytes + largest) / double(1 << 20))) + " MiB",
                      "screens that fit in half the machine's memory (" +
                          format_number(std::round(have / double(1 << 20))) +
                          " MiB): fewer layers, or a shorter simulation");
  for (int l = 0; l < n_layers(); ++l) {
    const ScreenLayout& s = layouts_[l];
    screens_.push_back(
        make_von_karman_screen(s.n, s.dx, atm.r0_m, atm.outer_scale_m, layers_[l].cn2_fraction,
                               mix_seed(seed, std::uint64_t(l)), options.subharmonics));
  }
}

void FrozenFlowAtmosphere::change_wind(int l, double t_s, double wind_x_ms, double wind_y_ms) {
  if (l < 0 || l >= n_layers())
    throw std::invalid_argument("atmosphere: change_wind: layer " + std::to_string(l) +
                                ": expected 0 to " + std::to_string(n_layers() - 1));
  if (!std::isfinite(t_s) || !std::isfinite(wind_x_ms) || !std::isfinite(wind_y_ms))
    throw std::invalid_argument("atmosphere: change_wind: expected a finite time and wind");
  changes_[std::size_t(l)] = {t_s, wind_x_ms, wind_y_ms};
}

double FrozenFlowAtmosphere::path(const GuideStar& star, double ax, double ay, double t) const {
  double sum = 0.0;
  for (int l = 0; l < n_layers(); ++l) {
    const double h = layers_[l].altitude_m;
    const double cone = star.cone(h);
    sum += opd(l, ax * cone + h * star.direction.x_rad, ay * cone + h * star.direction.y_rad, t);
  }
  return sum;
}

double FrozenFlowAtmosphere::seam_free_time_s() const {
  double t = kInfinity;
  for (int l = 0; l < n_layers(); ++l) {
    const ScreenLayout& s = layouts_[l];
    const double side = s.n * s.dx;
    const double vx = std::abs(layers_[l].wind_x_ms);
    const double vy = std::abs(layers_[l].wind_y_ms);
    if (vx > 0.0) t = std::min(t, (0.5 * side - 0.5 * s.extent_x - s.dx) / vx);
    if (vy > 0.0) t = std::min(t, (0.5 * side - 0.5 * s.extent_y - s.dx) / vy);
  }
  return std::max(t, 0.0);
}

std::size_t FrozenFlowAtmosphere::memory_bytes() const {
  std::size_t b = 0;
  for (const PhaseScreen& s : screens_) b += s.opd.size() * sizeof(double);
  return b;
}

}  // namespace tomo::sim
