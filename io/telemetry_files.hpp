// The project's FITS files of telemetry and of reconstructions (docs/file-formats.md): the
// header keywords and tables that state their layout, units and provenance, and the checked
// reading of a slope file against a configuration.
//
// A slope file: the primary HDU "SLOPES", a float32 (or float64) image of frames x n_slopes
// (FITS axes {n_slopes, frames}), radians, in the order named by its SLOPEORD keyword:
//   "xxyy" (the engine's): WFS after WFS, each all x slopes of its valid subapertures in
//          row-major order (x fastest), then all y slopes;
//   "xyxy": WFS after WFS, x and y of each valid subaperture in turn.
// Extensions WFS1..WFSn (optional when another program writes the file, checked when there)
// hold each WFS's layout; CONFIG the resolved configuration (YAML) that made it.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "core/geometry.hpp"
#include "io/fits.hpp"

namespace tomo::io {

// What every file the project writes says of where it comes from: the version and the commit
// of the build (core/version.hpp), the program, the configuration's name and its resolved YAML.
struct Provenance {
  std::string program;      // "tomo simulate", ...
  std::string config_name;  // the configuration's name
  std::string config_yaml;  // the resolved configuration (empty: none written)
};
// TOMOVER, TOMOCOMM, PROGRAM and CONFIG keywords on the current HDU.
void write_provenance_keys(FitsWriter& w, const Provenance& p);
// The CONFIG extension (the resolved YAML, one line per row), when there is one.
void write_config_extension(FitsWriter& w, const Provenance& p);

// Starts a slope file: the primary HDU "SLOPES" for `frames` frames of g (float32, order
// "xxyy"), with its keywords; the caller writes frames x n_slopes values, then the layout.
void begin_slopes(FitsWriter& w, const SystemGeometry& g, std::int64_t frames, const Provenance& p);
// The extensions WFS1..WFSn: per valid subaperture its index (SUBAP = j n + i), column I, row
// J, centre X_M, Y_M (metres, pupil plane) and the indices of its x and y slopes in a frame
// (XSLOPE, YSLOPE, order "xxyy"); keywords: subapertures across, pitch, guide-star direction
// and range, first slope, valid count, noise.
void write_wfs_tables(FitsWriter& w, const SystemGeometry& g);
// The extension SCIENCE: the science directions (X_RAD, Y_RAD, X_ARCSEC, Y_ARCSEC).
void write_science_table(FitsWriter& w, const std::vector<Direction>& science);
// Keywords of a grid of nodes (NX, NY, DX_M, X0_M, Y0_M; row-major, x fastest).
void write_grid_keys(FitsWriter& w, const Grid& g);
// The extension LAYERGRID: per reconstruction layer its altitude, grid and first unknown.
void write_layer_grid_table(FitsWriter& w, const SystemGeometry& g);

// A slope file opened against a geometry: everything is checked before the first frame is
// read (FitsError naming what the file holds and what the configuration expects): FITS, not
// truncated, a 2-D float32 or float64 image, n_slopes per frame, a known slope order, and,
// when the file has WFS tables, the same WFS count and valid subapertures, and a TRUE_OPD of
// the configuration's science directions and nodes. The slope order is the file's SLOPEORD
// for every WFS when it has one, else each WFS's slope_order (xxyy when it has none).
class SlopeFile {
 public:
  SlopeFile(const std::string& path, const SystemGeometry& g);

  [[nodiscard]] std::int64_t frames() const { return frames_; }
  // The file's SLOPEORD, or "configured" when it has none (each WFS's slope_order).
  [[nodiscard]] const std::string& order() const { return order_; }
  [[nodiscard]] bool has_wfs_tables() const { return has_wfs_tables_; }
  // Frame k in the engine's order ("xxyy"), n_slopes values.
  void read_frame(std::int64_t k, float* out);
  // The true science OPD of frame k (extension TRUE_OPD, written by tomo simulate --truth):
  // n_science x nodes values; false when the file has none.
  [[nodiscard]] bool has_truth() const { return truth_nodes_ > 0; }
  [[nodiscard]] std::int64_t truth_nodes() const { return truth_nodes_; }
  [[nodiscard]] std::int64_t truth_directions() const { return truth_directions_; }
  void read_truth(std::int64_t k, double* out);

 private:
  FitsReader file_;
  std::vector<std::int64_t> wfs_first_, wfs_valid_;  // per WFS: first slope, valid count
  std::vector<SlopeOrder> wfs_order_;                // per WFS: its order in the file
  std::int64_t n_slopes_ = 0, frames_ = 0;
  std::string order_ = "xxyy";
  bool has_wfs_tables_ = false;
  std::int64_t truth_nodes_ = 0, truth_directions_ = 0;
  std::vector<float> row_;
};

}  // namespace tomo::io
