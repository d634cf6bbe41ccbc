#include "core/spot.hpp"

#include <algorithm>
#include <cmath>
#include <sstream>
#include <stdexcept>

namespace tomo {

namespace {

// The sodium column seen from (px, py): the angular offsets of its points, relative to the
// point at the layer's centre, along the unit vector (ux, uy), and their weights.
struct Column {
  double ux = 1.0, uy = 0.0;
  std::vector<double> offset, weight;
};

Column sodium_column(const SlopeNoise& n, double px, double py, double sigma_s) {
  Column c;
  const SodiumElongation& e = n.elongation;
  const double bx = e.launch_x_m - px, by = e.launch_y_m - py;
  const double b = std::hypot(bx, by);
  if (!e.on || b == 0.0) {
    c.offset = {0.0};
    c.weight = {1.0};
    return c;
  }
  c.ux = bx / b;
  c.uy = by / b;
  const double h0 = e.altitude_m, s = e.half_width_m;
  // The whole column spans b (1/(h0 - s) - 1/(h0 + s)); sample it every sigma_s / 4 or finer
  // (the sub-spots then blend into the smooth smeared spot), at least 9 and at most 257 points.
  const double extent = b * (1.0 / (h0 - s) - 1.0 / (h0 + s));
  const int k = std::clamp(int(std::ceil(4.0 * extent / sigma_s)) + 1, 9, 257) | 1;
  for (int i = 0; i < k; ++i) {
    // Midpoints of k equal slices of [h0 - s, h0 + s], each weighted by Na(h) dh.
    const double h = h0 - s + (i + 0.5) * 2.0 * s / k;
    const double z = (h - h0) / s;
    c.offset.push_back(b * (1.0 / h - 1.0 / h0));
    c.weight.push_back(std::exp(-0.5 * z * z));
  }
  double total = 0.0;
  for (double w : c.weight) total += w;
  for (double& w : c.weight) w /= total;
  return c;
}

// The Gaussian's integral over [a, b] (sigma s, centre 0).
double gauss_integral(double a, double b, double s) {
  const double k = 1.0 / (std::sqrt(2.0) * s);
  return 0.5 * (std::erf(b * k) - std::erf(a * k));
}

}  // namespace

double spot_elongation_rad(const SlopeNoise& n, double px, double py) {
  const SodiumElongation& e = n.elongation;
  if (!e.on) return 0.0;
  // rms of the truncated Gaussian over [-s, s]: s sqrt(1 - 2 phi(1) / (2 Phi(1) - 1)).
  const double phi1 = std::exp(-0.5) / std::sqrt(2.0 * kPi);
  const double mass = std::erf(1.0 / std::sqrt(2.0));
  const double rms_h = e.half_width_m * std::sqrt(1.0 - 2.0 * phi1 / mass);
  return std::hypot(e.launch_x_m - px, e.launch_y_m - py) * rms_h / (e.altitude_m * e.altitude_m);
}

double spot_elongation_angle(const SlopeNoise& n, double px, double py) {
  const SodiumElongation& e = n.elongation;
  return std::atan2(e.launch_y_m - py, e.launch_x_m - px);
}

SpotImage spot_image(const SlopeNoise& n, double px, double py) {
  if (!(n.photons > 0.0) || n.window_pixels < 1 || !(n.pixel_rad > 0.0) || !(n.spot_fwhm_rad > 0.0))
    throw std::invalid_argument("spot_image: needs the detector model (photons > 0)");
  const double sigma_s = n.spot_fwhm_rad / (2.0 * std::sqrt(2.0 * std::log(2.0)));
  const Column col = sodium_column(n, px, py, sigma_s);
  // The window is centred on the spot's centre of gravity (over the whole spot: the
  // sub-spots are symmetric Gaussians, so it is their weighted mean offset).
  double mean = 0.0;
  for (std::size_t k = 0; k < col.offset.size(); ++k) mean += col.weight[k] * col.offset[k];
  SpotImage img;
  img.n = n.window_pixels;
  img.pixel_rad = n.pixel_rad;
  img.read_noise_e = n.read_noise_e;
  img.photons = n.photons;
  img.counts.assign(std::size_t(img.n) * img.n, 0.0);
  const double h = 0.5 * n.pixel_rad;
  std::vector<double> fx(std::size_t(img.n)), fy(std::size_t(img.n));
  for (std::size_t k = 0; k < col.offset.size(); ++k) {
    const double cx = (col.offset[k] - mean) * col.ux, cy = (col.offset[k] - mean) * col.uy;
    for (int i = 0; i < img.n; ++i) {
      fx[std::size_t(i)] = gauss_integral(img.x(i) - h - cx, img.x(i) + h - cx, sigma_s);
      fy[std::size_t(i)] = gauss_integral(img.y(i) - h - cy, img.y(i) + h - cy, sigma_s);
    }
    const double w = col.weight[k] * n.photons;
    for (int j = 0; j < img.n; ++j)
      for (int i = 0; i < img.n; ++i)
        img.counts[std::size_t(j) * img.n + i] += w * fx[std::size_t(i)] * fy[std::size_t(j)];
  }
  return img;
}

double SpotImage::held() const {
  double total = 0.0;
  for (double c : counts) total += c;
  return total;
}

std::array<double, 2> SpotImage::centre() const {
  double sx = 0.0, sy = 0.0;
  for (int j = 0; j < n; ++j)
    for (int i = 0; i < n; ++i) {
      const double c = counts[std::size_t(j) * n + i];
      sx += c * x(i);
      sy += c * y(j);
    }
  const double total = held();
  return {sx / total, sy / total};
}

SlopeCovariance centroid_covariance(const SpotImage& img) {
  const double total = img.held();
  const auto [cx, cy] = img.centre();
  const double ron2 = img.read_noise_e * img.read_noise_e;
  SlopeCovariance cov;
  for (int j = 0; j < img.n; ++j)
    for (int i = 0; i < img.n; ++i) {
      const double var = img.counts[std::size_t(j) * img.n + i] + ron2;
      const double dx = img.x(i) - cx, dy = img.y(j) - cy;
      cov.xx += dx * dx * var;
      cov.xy += dx * dy * var;
      cov.yy += dy * dy * var;
    }
  const double inv = 1.0 / (total * total);
  cov.xx *= inv;
  cov.xy *= inv;
  cov.yy *= inv;
  return cov;
}

std::vector<SlopeCovariance> elongated_covariances(const Wfs& w) {
  std::vector<SlopeCovariance> out;
  out.reserve(std::size_t(w.n_valid()));
  double least = 1.0;
  int worst = 0;
  for (int s = 0; s < w.n_valid(); ++s) {
    const SpotImage img = spot_image(w.noise, w.subap_x(s), w.subap_y(s));
    if (img.held() / img.photons < least) {
      least = img.held() / img.photons;
      worst = s;
    }
    out.push_back(centroid_covariance(img));
  }
  if (least < kMinWindowLight) {
    std::ostringstream e;
    e << "noise.window_pixels: got " << w.noise.window_pixels << " (the window holds "
      << 100.0 * least << "% of the spot of subaperture " << w.valid_index[std::size_t(worst)]
      << ", " << spot_elongation_rad(w.noise, w.subap_x(worst), w.subap_y(worst)) / kArcsec
      << " arcsec rms of elongation), expected a window holding at least "
      << 100.0 * kMinWindowLight << "% of every subaperture's spot";
    throw std::invalid_argument(e.str());
  }
  return out;
}

}  // namespace tomo
