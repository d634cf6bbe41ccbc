#include "io/telemetry_files.hpp"

#include <algorithm>
#include <cmath>

#include "core/version.hpp"

namespace tomo::io {

void write_provenance_keys(FitsWriter& w, const Provenance& p) {
  w.key("TOMOVER", version(), "tomo version (project())");
  w.key("TOMOCOMM", commit(), "git commit of the tomo build");
  w.key("PROGRAM", p.program, "what wrote this file");
  w.key("CONFIG", p.config_name, "configuration name (resolved YAML: extension CONFIG)");
}

void write_config_extension(FitsWriter& w, const Provenance& p) {
  if (p.config_yaml.empty()) return;
  w.write_text("CONFIG", p.config_yaml);
  write_provenance_keys(w, p);
}

void begin_slopes(FitsWriter& w, const SystemGeometry& g, std::int64_t frames,
                  const Provenance& p) {
  w.begin_image("SLOPES", Pixel::kFloat32, {g.n_slopes(), frames});
  w.key("BUNIT", "rad", "slopes: radians of angle of arrival");
  w.key("NSLOPES", std::int64_t(g.n_slopes()), "slopes per frame (NAXIS1)");
  w.key("NFRAMES", frames, "frames (NAXIS2)");
  w.key("NWFS", g.n_wfs(), "wavefront sensors (extensions WFS1..)");
  w.key("FRATE", g.frame_rate_hz(), "[Hz] frame rate; frame k at t = k / FRATE");
  w.key("SLOPEORD", "xxyy", "per WFS: all x slopes, then all y (valid subaps, row-major)");
  write_provenance_keys(w, p);
  w.comment("One row per frame: WFS after WFS (their first slopes: FIRST in WFSn), each with");
  w.comment("the x slopes of its valid subapertures in row-major order, then the y slopes.");
}

void write_wfs_tables(FitsWriter& w, const SystemGeometry& g) {
  for (int k = 0; k < g.n_wfs(); ++k) {
    const Wfs& s = g.wfs()[std::size_t(k)];
    const std::int64_t nv = s.n_valid(), first = g.wfs_slope_offset(k);
    w.begin_table("WFS" + std::to_string(k + 1),
                  {{"SUBAP", "1J", ""},
                   {"I", "1J", ""},
                   {"J", "1J", ""},
                   {"X_M", "1D", "m"},
                   {"Y_M", "1D", "m"},
                   {"XSLOPE", "1J", ""},
                   {"YSLOPE", "1J", ""}},
                  nv);
    std::vector<std::int32_t> sub, ci, cj, xs, ys;
    std::vector<double> x, y;
    const double x0 = -0.5 * s.n_subap * s.pitch_m;
    for (std::int64_t v = 0; v < nv; ++v) {
      const int lin = s.valid_index[std::size_t(v)];
      const int i = lin % s.n_subap, j = lin / s.n_subap;
      sub.push_back(lin);
      ci.push_back(i);
      cj.push_back(j);
      x.push_back(x0 + (i + 0.5) * s.pitch_m);
      y.push_back(x0 + (j + 0.5) * s.pitch_m);
      xs.push_back(std::int32_t(first + v));
      ys.push_back(std::int32_t(first + nv + v));
    }
    w.write_column(0, 0, sub.data(), nv);
    w.write_column(1, 0, ci.data(), nv);
    w.write_column(2, 0, cj.data(), nv);
    w.write_column(3, 0, x.data(), nv);
    w.write_column(4, 0, y.data(), nv);
    w.write_column(5, 0, xs.data(), nv);
    w.write_column(6, 0, ys.data(), nv);
    w.key("NSUBAP", s.n_subap, "subapertures across; SUBAP = J NSUBAP + I");
    w.key("PITCH_M", s.pitch_m, "[m] subaperture side");
    w.key("DIR_X", s.star.direction.x_rad, "[rad] guide-star direction, x");
    w.key("DIR_Y", s.star.direction.y_rad, "[rad] guide-star direction, y");
    w.key("LGS", s.star.is_lgs(), "laser guide star (RANGE_M given)");
    if (s.star.is_lgs()) w.key("RANGE_M", s.star.range_m, "[m] LGS range from the telescope");
    w.key("FIRST", first, "first slope of this WFS in a frame (0-based)");
    w.key("NVALID", nv, "valid subapertures (rows)");
    w.key("SIGMA", s.noise.sigma_rad, "[rad] slope noise rms per axis");
  }
}

void write_science_table(FitsWriter& w, const std::vector<Direction>& science) {
  const auto n = std::int64_t(science.size());
  w.begin_table("SCIENCE",
                {{"X_RAD", "1D", "rad"},
                 {"Y_RAD", "1D", "rad"},
                 {"X_ARCSEC", "1D", "arcsec"},
                 {"Y_ARCSEC", "1D", "arcsec"}},
                n);
  std::vector<double> xr, yr, xa, ya;
  for (const Direction& d : science) {
    xr.push_back(d.x_rad);
    yr.push_back(d.y_rad);
    xa.push_back(d.x_rad / kArcsec);
    ya.push_back(d.y_rad / kArcsec);
  }
  w.write_column(0, 0, xr.data(), n);
  w.write_column(1, 0, yr.data(), n);
  w.write_column(2, 0, xa.data(), n);
  w.write_column(3, 0, ya.data(), n);
}

void write_grid_keys(FitsWriter& w, const Grid& g) {
  w.key("NX", g.nx, "nodes along x (fastest)");
  w.key("NY", g.ny, "nodes along y");
  w.key("DX_M", g.dx, "[m] node spacing");
  w.key("X0_M", g.x0, "[m] x of the first node");
  w.key("Y0_M", g.y0, "[m] y of the first node");
}

void write_layer_grid_table(FitsWriter& w, const SystemGeometry& g) {
  const std::int64_t n = g.n_layers();
  w.begin_table("LAYERGRID",
                {{"ALT_M", "1D", "m"},
                 {"NX", "1J", ""},
                 {"NY", "1J", ""},
                 {"DX_M", "1D", "m"},
                 {"X0_M", "1D", "m"},
                 {"Y0_M", "1D", "m"},
                 {"FIRST", "1K", ""}},
                n);
  for (int l = 0; l < g.n_layers(); ++l) {
    const Grid& grid = g.grids()[std::size_t(l)];
    const double alt = g.layers()[std::size_t(l)].altitude_m, dx = grid.dx, x0 = grid.x0,
                 y0 = grid.y0;
    const std::int32_t nx = grid.nx, ny = grid.ny;
    const std::int64_t first = g.layer_offset(l);
    w.write_column(0, l, &alt, 1);
    w.write_column(1, l, &nx, 1);
    w.write_column(2, l, &ny, 1);
    w.write_column(3, l, &dx, 1);
    w.write_column(4, l, &x0, 1);
    w.write_column(5, l, &y0, 1);
    w.write_column(6, l, &first, 1);
  }
  w.comment("Layer l holds unknowns FIRST .. FIRST + NX NY - 1 of a row of LAYERS, row-major");
  w.comment("(x fastest), node (i, j) at (X0_M + i DX_M, Y0_M + j DX_M) in the layer.");
}

SlopeFile::SlopeFile(const std::string& path, const SystemGeometry& g)
    : file_(path), n_slopes_(g.n_slopes()) {
  file_.check_complete();
  file_.primary();
  const ImageInfo img = file_.image();
  if (img.type != Pixel::kFloat32 && img.type != Pixel::kFloat64)
    throw FitsError(path + ": the slope image holds " + to_string(img.type) +
                    ", expected float32 or float64 slopes (radians)");
  if (img.axes.size() != 2)
    throw FitsError(path + ": the slope image has " + std::to_string(img.axes.size()) +
                    " axes, expected 2 (n_slopes, frames)");
  if (img.axes[0] != n_slopes_)
    throw FitsError(path + ": " + std::to_string(img.axes[0]) +
                    " slopes per frame (NAXIS1), the configuration '" + g.name() + "' expects " +
                    std::to_string(n_slopes_));
  frames_ = img.axes[1];
  order_ = file_.key_string("SLOPEORD", "configured");
  if (order_ != "xxyy" && order_ != "xyxy" && order_ != "configured")
    throw FitsError(path + ": SLOPEORD = '" + order_ + "', expected xxyy or xyxy");
  for (int w = 0; w < g.n_wfs(); ++w) {
    const Wfs& s = g.wfs()[std::size_t(w)];
    wfs_first_.push_back(g.wfs_slope_offset(w));
    wfs_valid_.push_back(s.n_valid());
    // A file that states its order is read in it; slope_order is for files that do not.
    SlopeOrder o = s.slope_order.value_or(SlopeOrder::kXxyy);
    if (order_ != "configured") o = order_ == "xyxy" ? SlopeOrder::kXyxy : SlopeOrder::kXxyy;
    wfs_order_.push_back(o);
  }
  const std::vector<std::string> ext = file_.extensions();
  int tables = 0;
  for (const std::string& e : ext)
    if (e.rfind("WFS", 0) == 0 && e.size() > 3) ++tables;
  has_wfs_tables_ = tables > 0;
  if (has_wfs_tables_) {
    if (tables != g.n_wfs())
      throw FitsError(path + ": " + std::to_string(tables) + " WFS tables, the configuration '" +
                      g.name() + "' has " + std::to_string(g.n_wfs()) + " WFS");
    for (int w = 0; w < g.n_wfs(); ++w) {
      const std::string name = "WFS" + std::to_string(w + 1);
      file_.move_to(name);
      const Wfs& s = g.wfs()[std::size_t(w)];
      const std::int64_t n = file_.key_int("NSUBAP", s.n_subap);
      if (n != s.n_subap)
        throw FitsError(path + ": " + name + " has " + std::to_string(n) +
                        " subapertures across (NSUBAP), the configuration " +
                        std::to_string(s.n_subap));
      const std::vector<std::int64_t> sub = file_.column_int("SUBAP");
      if (std::int64_t(sub.size()) != s.n_valid())
        throw FitsError(path + ": " + name + " has " + std::to_string(sub.size()) +
                        " valid subapertures, the configuration " + std::to_string(s.n_valid()));
      for (std::size_t v = 0; v < sub.size(); ++v)
        if (sub[v] != s.valid_index[v])
          throw FitsError(path + ": " + name + ": valid subaperture " + std::to_string(v) +
                          " is SUBAP " + std::to_string(sub[v]) + " in the file, " +
                          std::to_string(s.valid_index[v]) + " in the configuration");
    }
  }
  for (const std::string& e : ext)
    if (e == "TRUE_OPD") {
      // The truth of tomo simulate --truth: frames x directions x nodes of the configuration.
      file_.move_to("TRUE_OPD");
      const ImageInfo t = file_.image();
      const auto nodes = std::int64_t(g.wfs()[0].nodes(g.oversampling()).size());
      const auto dirs = std::int64_t(g.science().size());
      if (t.axes != std::vector<std::int64_t>{nodes, dirs, frames_})
        throw FitsError(path + ": TRUE_OPD of " + std::to_string(t.axes.size()) + " axes (" +
                        [&] {
                          std::string a;
                          for (std::int64_t x : t.axes)
                            a += (a.empty() ? "" : " x ") + std::to_string(x);
                          return a;
                        }() +
                        ", fastest first), the configuration '" + g.name() + "' expects " +
                        std::to_string(nodes) + " x " + std::to_string(dirs) + " x " +
                        std::to_string(frames_) + " (nodes, directions, frames)");
      truth_nodes_ = nodes;
      truth_directions_ = dirs;
    }
  file_.primary();
  row_.resize(std::size_t(n_slopes_));
}

void SlopeFile::read_frame(std::int64_t k, float* out) {
  if (k < 0 || k >= frames_)
    throw FitsError(file_.path() + ": frame " + std::to_string(k) + " of " +
                    std::to_string(frames_));
  file_.primary();
  if (std::all_of(wfs_order_.begin(), wfs_order_.end(),
                  [](SlopeOrder o) { return o == SlopeOrder::kXxyy; })) {
    file_.read(k * n_slopes_, out, n_slopes_);
    return;
  }
  file_.read(k * n_slopes_, row_.data(), n_slopes_);
  for (std::size_t w = 0; w < wfs_first_.size(); ++w) {
    const std::int64_t f = wfs_first_[w], nv = wfs_valid_[w];
    const bool xy = wfs_order_[w] == SlopeOrder::kXyxy;
    for (std::int64_t v = 0; v < nv; ++v) {
      out[f + v] = row_[std::size_t(xy ? f + 2 * v : f + v)];
      out[f + nv + v] = row_[std::size_t(xy ? f + 2 * v + 1 : f + nv + v)];
    }
  }
}

void SlopeFile::read_truth(std::int64_t k, double* out) {
  if (!has_truth()) throw FitsError(file_.path() + ": no TRUE_OPD extension");
  file_.move_to("TRUE_OPD");
  const std::int64_t n = truth_nodes_ * truth_directions_;
  file_.read(k * n, out, n);
  file_.primary();
}

}  // namespace tomo::io
