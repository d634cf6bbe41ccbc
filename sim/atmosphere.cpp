#include "sim/atmosphere.hpp"

#include "fft/fft_size.hpp"

#include <algorithm>
#include <cmath>
#include <exception>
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

double Boiling::rate_per_s(double speed_ms) const {
  switch (model) {
    case Model::kFrozen: return 0.0;
    case Model::kPaper: return scale * (0.157 * std::abs(speed_ms) + 0.365);
    case Model::kTime: return 1.0 / time_s;
  }
  return 0.0;
}

const char* to_string(Boiling::Model m) {
  switch (m) {
    case Boiling::Model::kFrozen: return "frozen";
    case Boiling::Model::kPaper: return "paper";
    case Boiling::Model::kTime: return "time";
  }
  return "?";
}

Boiling parse_boiling(const std::string& model, double scale, double step_s) {
  Boiling b;
  if (!(step_s > 0 && step_s <= 1.0))
    throw std::invalid_argument("boiling step " + format_number(step_s) +
                                " s: expected > 0 and at most 1 s");
  b.step_s = step_s;
  if (!(scale > 0 && std::isfinite(scale)))
    throw std::invalid_argument("boiling scale " + format_number(scale) + ": expected > 0");
  b.scale = scale;
  if (model == "frozen") return b;
  if (model == "paper") {
    b.model = Boiling::Model::kPaper;
    return b;
  }
  std::size_t used = 0;
  double t = 0;
  try {
    t = std::stod(model, &used);
  } catch (const std::exception&) {
    used = 0;
  }
  if (used != model.size() || !(t > 0) || !std::isfinite(t))
    throw std::invalid_argument("boiling '" + model +
                                "': expected frozen, paper or an e-folding time in seconds (> 0)");
  b.model = Boiling::Model::kTime;
  b.time_s = t;
  return b;
}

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
    : layers_(atm.layers),
      layouts_(plan_screens(atm, g, options)),
      changes_(atm.layers.size()),
      boiling_(options.boiling),
      r0_m_(atm.r0_m),
      outer_scale_m_(atm.outer_scale_m),
      subharmonics_(options.subharmonics) {
  const bool boils = boiling_.model != Boiling::Model::kFrozen;
  if (boils) parse_boiling("frozen", boiling_.scale, boiling_.step_s);  // checks the numbers
  if (boiling_.model == Boiling::Model::kTime &&
      !(boiling_.time_s > 0 && std::isfinite(boiling_.time_s)))
    throw std::invalid_argument("boiling e-folding time " + format_number(boiling_.time_s) +
                                " s: expected a finite time > 0");
  // The screens (double), and the complex spectrum each is drawn from, against half the
  // machine's memory: refused at the key, before any is drawn.
  // Boiling keeps about three keyframes per layer besides.
  double bytes = 0;
  for (const ScreenLayout& s : layouts_) bytes += double(s.n) * s.n * sizeof(double);
  if (boils) bytes *= 4;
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
  if (!boils) return;
  for (int l = 0; l < n_layers(); ++l) {
    Keyframes k;
    k.rate = boiling_.rate_per_s(std::hypot(layers_[l].wind_x_ms, layers_[l].wind_y_ms));
    k.a = std::exp(-k.rate * boiling_.step_s);
    k.seed = mix_seed(seed, std::uint64_t(l));
    // The innovations' period: twice the footprint, and at least the footprint plus the
    // distance the layer travels in three e-folding times (after which a tile's pattern
    // comes back into view decorrelated by exp(-3) or more), at most the screen.
    const ScreenLayout& s = layouts_[std::size_t(l)];
    const double extent = std::max(s.extent_x, s.extent_y);
    const double speed = std::max(std::hypot(layers_[l].wind_x_ms, layers_[l].wind_y_ms),
                                  std::max(options.min_speed_ms, 0.0));
    const double side = std::max(2 * extent, extent + 3 * speed / k.rate);
    const double nodes = std::ceil(side / s.dx - 1e-9);  // may be huge for a slow boiling
    k.period = nodes >= s.n ? s.n : std::min(s.n, fft_friendly_size(int(nodes), 8));
    k.screens.push_back(screens_[std::size_t(l)]);
    boil_.push_back(std::move(k));
  }
}

void FrozenFlowAtmosphere::advance(double t_from, double t_to) {
  if (boil_.empty()) return;
  if (!(t_from >= 0) || !(t_to >= t_from) || !std::isfinite(t_to))
    throw std::invalid_argument("atmosphere: advance from " + format_number(t_from) + " to " +
                                format_number(t_to) + " s: expected 0 <= from <= to, finite");
  if (t_from < advanced_from_)
    throw std::logic_error("atmosphere: advance from " + format_number(t_from) +
                           " s, before the last one's " + format_number(advanced_from_) +
                           " s: a boiling atmosphere only goes forward");
  const long lo = long(std::floor(t_from / boiling_.step_s));
  const long hi = long(std::floor(t_to / boiling_.step_s)) + 1;
  // The keyframes held after this call: lo .. hi on every layer, against half the memory.
  double bytes = 0;
  for (const ScreenLayout& s : layouts_) bytes += double(s.n) * s.n * sizeof(double);
  const double held = double(hi - lo + 1) * bytes, have = double(physical_memory_bytes()) / 2;
  if (held > have)
    throw std::invalid_argument(
        "atmosphere: advance from " + format_number(t_from) + " to " + format_number(t_to) +
        " s holds " + std::to_string(hi - lo + 1) + " keyframes of " +
        format_number(std::round(bytes / double(1 << 20))) +
        " MiB: expected a span of keyframes that fits in half the machine's memory (a " +
        "shorter span, or a longer boiling step)");
  // The new keyframes of each layer first (nothing changes if one fails), then the commit.
  std::vector<std::vector<PhaseScreen>> made(boil_.size());
  std::exception_ptr failure;
#pragma omp parallel for schedule(dynamic, 1) if (n_layers() > 1)
  for (int l = 0; l < n_layers(); ++l) {
    try {
      const Keyframes& k = boil_[std::size_t(l)];
      const ScreenLayout& s = layouts_[std::size_t(l)];
      const double innovation = std::sqrt(std::max(0.0, 1.0 - k.a * k.a));
      std::vector<PhaseScreen>& out = made[std::size_t(l)];
      for (long next = k.first + long(k.screens.size()); next <= hi; ++next) {
        // Keyframes before lo - 1 are dropped at once: only the chain's last one is needed.
        PhaseScreen fresh =
            make_von_karman_screen(s.n, s.dx, r0_m_, outer_scale_m_,
                                   layers_[std::size_t(l)].cn2_fraction,
                                   mix_seed(k.seed, std::uint64_t(next)), subharmonics_, k.period);
        const PhaseScreen& last = out.empty() ? k.screens.back() : out.back();
        for (std::size_t i = 0; i < fresh.opd.size(); ++i)
          fresh.opd[i] = k.a * last.opd[i] + innovation * fresh.opd[i];
        if (next < lo && !out.empty())
          out.back() = std::move(fresh);
        else
          out.push_back(std::move(fresh));
      }
    } catch (...) {
#pragma omp critical(tomo_atmosphere_advance)
      if (!failure) failure = std::current_exception();
    }
  }
  if (failure) std::rethrow_exception(failure);
  advanced_from_ = t_from;
  for (std::size_t l = 0; l < boil_.size(); ++l) {
    Keyframes& k = boil_[l];
    std::vector<PhaseScreen>& out = made[l];
    if (out.empty()) {
      while (k.first < lo) {
        k.screens.pop_front();
        ++k.first;
      }
      continue;
    }
    // The made keyframes are next .. hi, or (when the earliest were dropped) hi - size + 1 .. hi.
    const long first_made = hi - long(out.size()) + 1;
    if (first_made > k.first + long(k.screens.size())) {  // the old ones are all before lo
      k.screens.clear();
      k.first = first_made;
    }
    for (PhaseScreen& s : out) k.screens.push_back(std::move(s));
    while (k.first < lo) {
      k.screens.pop_front();
      ++k.first;
    }
  }
}

bool FrozenFlowAtmosphere::covers(double t) const {
  if (boil_.empty()) return true;
  if (!(t >= 0) || !std::isfinite(t)) return false;
  const Keyframes& k = boil_.front();
  const long i = long(std::floor(t / boiling_.step_s));
  return i >= k.first && i + 1 <= k.first + long(k.screens.size()) - 1;
}

double FrozenFlowAtmosphere::boiling_sample(int l, double sx, double sy, double t) const {
  const Keyframes& k = boil_[std::size_t(l)];
  const double u = t / boiling_.step_s;
  const double fk = std::floor(u);
  const double w = u - fk;
  const auto i = std::size_t(long(fk) - k.first);
  const double s0 = k.screens[i].sample(sx, sy);
  if (w == 0.0) return s0;
  const double s1 = k.screens[i + 1].sample(sx, sy);
  const double norm = (1 - w) * (1 - w) + w * w + 2 * w * (1 - w) * k.a;
  return ((1 - w) * s0 + w * s1) / std::sqrt(norm);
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
  for (const Keyframes& k : boil_)
    for (const PhaseScreen& s : k.screens) b += s.opd.size() * sizeof(double);
  return b;
}

}  // namespace tomo::sim
