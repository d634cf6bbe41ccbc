// Tests of the YAML configuration (core/config.cpp): the embedded presets, one test per kind
// of error (each checking the key path the error names and that the message shows the bad
// value), --set overrides, time offsets, the ring shorthand and the slope-noise model.
#include "core/config.hpp"

#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <string>
#include <vector>

#include "tests/support/test_geometry.hpp"

namespace tomo {
namespace {

// 1 arcsec in radians, written out here rather than taken from the engine.
constexpr double kArcsecRad = 3.14159265358979323846 / (180.0 * 3600.0);

// A small valid system, based on configs/small.yaml (plus a central obstruction).
const std::string kBase = R"(
name: config_test
description: a small valid system for the configuration tests
telescope: {diameter_m: 4.0, central_obstruction_m: 0.5}
frame_rate_hz: 100
atmosphere:
  r0_m: 0.15
  outer_scale_m: 30.0
  layers:
    - {altitude_m: 0,    cn2_fraction: 0.7, wind_speed_ms: 5.0,  wind_direction_deg: 30}
    - {altitude_m: 6000, cn2_fraction: 0.3, wind_speed_ms: 12.0, wind_direction_deg: 200}
wfs_defaults:
  subapertures: 4
  noise: {sigma_rad: 1.0e-7}
wfs:
  - {radius_arcsec: 20, angle_deg: 10}
  - {radius_arcsec: 20, angle_deg: 190}
  - {x_arcsec: 3, y_arcsec: -7, range_m: 20000}
science:
  - {x_arcsec: 0, y_arcsec: 0}
time_offsets: {dt_s: [0.03]}
reconstruction: {oversampling: 1}
)";

// `text` with the first occurrence of `from` replaced by `to` (a test failure if absent).
std::string replaced(const std::string& text, const std::string& from, const std::string& to) {
  const auto at = text.find(from);
  if (at == std::string::npos) {
    ADD_FAILURE() << "test bug: '" << from << "' is not in the base configuration";
    return text;
  }
  std::string out = text;
  out.replace(at, from.size(), to);
  return out;
}

bool contains(const std::string& text, const std::string& part) {
  return text.find(part) != std::string::npos;
}

bool ends_with(const std::string& text, const std::string& end) {
  return text.size() >= end.size() && text.compare(text.size() - end.size(), end.size(), end) == 0;
}

// Parses and returns the ConfigError it must throw (a test failure if it throws none).
ConfigError error_of(const std::string& yaml, const std::vector<std::string>& overrides = {}) {
  try {
    (void)parse_config(yaml, overrides);
  } catch (const ConfigError& e) {
    // The documented message format.
    EXPECT_EQ(std::string(e.what()), "configuration error at '" + e.key() + "': got " + e.value() +
                                         ", expected " + e.expected());
    return e;
  }
  ADD_FAILURE() << "no ConfigError was thrown";
  return {"(no error)", "(no error)", "(no error)"};
}

// Checks the key path and that the message shows the bad value.
void expect_error(const std::string& yaml, const std::vector<std::string>& overrides,
                  const std::string& key, const std::string& value_part) {
  const ConfigError e = error_of(yaml, overrides);
  EXPECT_EQ(e.key(), key) << e.what();
  EXPECT_TRUE(contains(e.value(), value_part)) << "value part '" << value_part << "': " << e.what();
  EXPECT_TRUE(contains(e.what(), value_part)) << "value part '" << value_part << "': " << e.what();
}

// ---------------------------------------------------------------------------------------------
// The base configuration and the presets.

TEST(Config, BaseConfigurationParses) {
  const Configuration config = parse_configuration(kBase);
  const SystemGeometry& g = config.geometry;
  EXPECT_EQ(g.name(), "config_test");
  EXPECT_DOUBLE_EQ(g.telescope().diameter_m, 4.0);
  EXPECT_DOUBLE_EQ(g.telescope().obstruction_m, 0.5);
  EXPECT_DOUBLE_EQ(g.frame_rate_hz(), 100.0);
  EXPECT_DOUBLE_EQ(g.r0_m(), 0.15);
  EXPECT_DOUBLE_EQ(g.outer_scale_m(), 30.0);
  ASSERT_EQ(g.n_layers(), 2);
  ASSERT_EQ(config.atmosphere.layers.size(), 2u);
  EXPECT_DOUBLE_EQ(g.layers()[1].altitude_m, 6000.0);
  EXPECT_DOUBLE_EQ(g.layers()[1].cn2_fraction, 0.3);
  ASSERT_EQ(g.n_wfs(), 3);
  for (const Wfs& w : g.wfs()) {
    EXPECT_EQ(w.n_subap, 4);
    EXPECT_DOUBLE_EQ(w.pitch_m, 1.0);
    EXPECT_DOUBLE_EQ(w.valid_threshold, 0.5);  // default
    EXPECT_DOUBLE_EQ(w.noise.sigma_rad, 1e-7);
    EXPECT_GT(w.n_valid(), 0);
    EXPECT_EQ(w.valid.size(), 16u);
  }
  EXPECT_FALSE(g.wfs()[0].star.is_lgs());
  EXPECT_TRUE(std::isinf(g.wfs()[0].star.range_m));
  EXPECT_TRUE(g.wfs()[2].star.is_lgs());
  EXPECT_DOUBLE_EQ(g.wfs()[2].star.range_m, 20000.0);
  EXPECT_NEAR(g.wfs()[2].star.direction.x_rad, 3 * kArcsecRad, 1e-18);
  EXPECT_NEAR(g.wfs()[2].star.direction.y_rad, -7 * kArcsecRad, 1e-18);
  ASSERT_EQ(g.science().size(), 1u);
  EXPECT_EQ(g.offsets_frames(), (std::vector<int>{0, 3}));
  EXPECT_EQ(g.oversampling(), 1);
  EXPECT_DOUBLE_EQ(g.epsilon(), 1e-4);  // default
  EXPECT_EQ(g.grids().size(), 2u);
  EXPECT_GT(g.n_unknowns(), 0);
  EXPECT_EQ(g.n_slopes(),
            2 * Index(g.wfs()[0].n_valid() + g.wfs()[1].n_valid() + g.wfs()[2].n_valid()));
}

TEST(Config, DefaultsWhenOptionalBlocksAreLeftOut) {
  std::string yaml = replaced(kBase, "name: config_test\n", "");
  yaml = replaced(yaml, "science:\n  - {x_arcsec: 0, y_arcsec: 0}\n", "");
  yaml = replaced(yaml, "time_offsets: {dt_s: [0.03]}\n", "");
  yaml = replaced(yaml, "reconstruction: {oversampling: 1}\n", "");
  const Configuration config = parse_configuration(yaml);
  const SystemGeometry& g = config.geometry;
  EXPECT_EQ(g.name(), "unnamed");
  EXPECT_EQ(g.offsets_frames(), (std::vector<int>{0}));
  EXPECT_EQ(g.oversampling(), 1);
  EXPECT_DOUBLE_EQ(g.epsilon(), 1e-4);
  // No science list: one on-axis direction.
  ASSERT_EQ(g.science().size(), 1u);
  EXPECT_DOUBLE_EQ(g.science()[0].x_rad, 0.0);
  EXPECT_DOUBLE_EQ(g.science()[0].y_rad, 0.0);
  // Reconstruction layers default to the atmosphere.
  ASSERT_EQ(g.n_layers(), 2);
  EXPECT_DOUBLE_EQ(g.layers()[1].altitude_m, config.atmosphere.layers[1].altitude_m);
}

TEST(Config, ReconstructionLayersSeparateFromAtmosphere) {
  const Configuration config = parse_configuration(
      kBase, {"reconstruction={oversampling: 2, epsilon: 0.01, layers: "
              "[{altitude_m: 0, cn2_fraction: 0.5}, {altitude_m: 3000, cn2_fraction: 0.25}, "
              "{altitude_m: 9000, cn2_fraction: 0.25}]}"});
  const SystemGeometry& g = config.geometry;
  EXPECT_EQ(config.atmosphere.layers.size(), 2u);
  ASSERT_EQ(g.n_layers(), 3);
  EXPECT_DOUBLE_EQ(g.layers()[2].altitude_m, 9000.0);
  EXPECT_EQ(g.oversampling(), 2);
  EXPECT_DOUBLE_EQ(g.epsilon(), 0.01);
  EXPECT_DOUBLE_EQ(g.dx_m(), 0.5);
  const SystemGeometry same = parse_config(kBase, {"reconstruction.layers=atmosphere"});
  EXPECT_EQ(same.n_layers(), 2);
}

TEST(Config, EveryPresetParses) {
  const std::vector<std::string> names = preset_names();
  ASSERT_FALSE(names.empty());
  for (const std::string expected : {"small", "elt_8lgs_wide", "elt_8lgs_ring300"})
    EXPECT_NE(std::find(names.begin(), names.end(), expected), names.end()) << expected;
  for (const std::string& name : names) {
    SCOPED_TRACE(name);
    ASSERT_NE(preset_text(name), nullptr);
    const SystemGeometry g = load_config(name);
    EXPECT_EQ(g.name(), name);
    EXPECT_GT(g.n_unknowns(), 0);
    EXPECT_GT(g.n_slopes(), 0);
    EXPECT_EQ(g.grids().size(), g.layers().size());
    EXPECT_EQ(g.offsets_frames().front(), 0);
  }
  EXPECT_EQ(preset_text("no_such_preset"), nullptr);
}

TEST(Config, PresetEltWide) {
  const SystemGeometry g = load_config("elt_8lgs_wide");
  EXPECT_EQ(g.n_wfs(), 8);
  EXPECT_EQ(g.n_layers(), 7);
  EXPECT_EQ(g.offsets_frames(), (std::vector<int>{0, 40}));  // 0.05 s at 800 Hz
  for (const Wfs& w : g.wfs()) {
    EXPECT_EQ(w.n_subap, 60);
    EXPECT_DOUBLE_EQ(w.star.range_m, 90000.0);
  }
  EXPECT_EQ(g.science().size(), 3u);
}

TEST(Config, PresetEltRing300) {
  const SystemGeometry g = load_config("elt_8lgs_ring300");
  EXPECT_EQ(g.oversampling(), 2);
  EXPECT_DOUBLE_EQ(g.dx_m(), 0.25);
  // Every WFS is an LGS at 90 km: cone coordinates, layer spacing 0.25 m (1 - h/90 km).
  EXPECT_DOUBLE_EQ(g.cone_range_m(), 90000.0);
  for (int l = 0; l < g.n_layers(); ++l)
    EXPECT_DOUBLE_EQ(g.grids()[l].dx, 0.25 * (1.0 - g.layers()[l].altitude_m / 90000.0));
  const SystemGeometry plain =
      load_config("elt_8lgs_ring300", {"reconstruction.cone_coordinates=false"});
  EXPECT_FALSE(std::isfinite(plain.cone_range_m()));
  for (const Grid& grid : plain.grids()) EXPECT_DOUBLE_EQ(grid.dx, 0.25);
  // Refused where an NGS (or another range) is present.
  try {
    (void)load_config("raven", {"reconstruction.cone_coordinates=true"});
    ADD_FAILURE() << "cone coordinates accepted with NGS";
  } catch (const ConfigError& e) {
    EXPECT_EQ(e.key(), "reconstruction.cone_coordinates");
  }
  EXPECT_EQ(g.n_wfs(), 8);
  EXPECT_DOUBLE_EQ(g.telescope().obstruction_m, 3.6);
  EXPECT_EQ(g.offsets_frames(), (std::vector<int>{0}));  // dt_s: []
  // Position angles 0, 45, ..., 315 deg on a 300 arcsec ring.
  EXPECT_NEAR(g.wfs()[2].star.direction.x_rad, 0.0, 1e-15);
  EXPECT_NEAR(g.wfs()[2].star.direction.y_rad, 300 * kArcsecRad, 1e-15);
}

TEST(Config, LoadConfigReadsFilesAndOverrides) {
  const std::string path = ::testing::TempDir() + "tomo_config_test.yaml";
  {
    std::ofstream out(path);
    out << kBase;
  }
  const SystemGeometry g = load_config(path, {"atmosphere.r0_m=0.2"});
  EXPECT_EQ(g.name(), "config_test");
  EXPECT_DOUBLE_EQ(g.r0_m(), 0.2);
  std::remove(path.c_str());
  // Presets take overrides too.
  EXPECT_EQ(load_config("small", {"frame_rate_hz=200"}).offsets_frames(), (std::vector<int>{0, 6}));
}

TEST(ConfigError, UnknownSourceNamesConfig) {
  try {
    (void)load_config("/no/such/file_or_preset.yaml");
    ADD_FAILURE() << "no ConfigError";
  } catch (const ConfigError& e) {
    EXPECT_EQ(e.key(), "CONFIG");
    EXPECT_TRUE(contains(e.what(), "'/no/such/file_or_preset.yaml'")) << e.what();
    EXPECT_TRUE(contains(e.expected(), "small")) << e.what();  // lists the presets
  }
}

// ---------------------------------------------------------------------------------------------
// One test per kind of error.

TEST(ConfigError, UnknownKeyAtTopLevel) {
  expect_error(kBase + "colour: red\n", {}, "colour", "'red'");
  EXPECT_TRUE(contains(error_of(kBase + "colour: red\n").expected(), "unknown key"));
}

TEST(ConfigError, UnknownKeyNested) {
  const std::string typo = replaced(kBase, "diameter_m: 4.0", "diamter_m: 4.0");
  expect_error(typo, {}, "telescope.diamter_m", "'4.0'");
  const ConfigError e = error_of(typo);
  EXPECT_TRUE(contains(e.expected(), "unknown key")) << e.what();
  EXPECT_TRUE(contains(e.expected(), "diameter_m")) << e.what();  // lists the allowed keys
  // Deeper: inside a list element and inside a noise block.
  expect_error(replaced(kBase, "wind_speed_ms: 12.0", "wind_sped_ms: 12.0"), {},
               "atmosphere.layers[1].wind_sped_ms", "'12.0'");
  expect_error(replaced(kBase, "{x_arcsec: 3, y_arcsec: -7, range_m: 20000}",
                        "{x_arcsec: 3, y_arcsec: -7, range_m: 20000, noise: {sigma: 1e-7}}"),
               {}, "wfs[2].noise.sigma", "'1e-7'");
  expect_error(replaced(kBase, "subapertures: 4", "subapertures: 4\n  colour: red"), {},
               "wfs_defaults.colour", "'red'");
  // A direction key that belongs to wfs entries is not allowed in wfs_defaults.
  expect_error(replaced(kBase, "subapertures: 4", "subapertures: 4\n  x_arcsec: 1"), {},
               "wfs_defaults.x_arcsec", "'1'");
}

TEST(ConfigError, MissingRequiredKey) {
  expect_error(replaced(kBase, "diameter_m: 4.0, ", ""), {}, "telescope.diameter_m", "missing");
  expect_error(replaced(kBase, "frame_rate_hz: 100\n", ""), {}, "frame_rate_hz", "missing");
  expect_error(replaced(kBase, "  r0_m: 0.15\n", ""), {}, "atmosphere.r0_m", "missing");
  expect_error(replaced(kBase, "cn2_fraction: 0.3, ", ""), {}, "atmosphere.layers[1].cn2_fraction",
               "missing");
  const auto wfs_at = kBase.find("wfs:\n");
  const auto wfs_end = kBase.find("science:");
  ASSERT_NE(wfs_at, std::string::npos);
  const std::string no_wfs = kBase.substr(0, wfs_at) + kBase.substr(wfs_end);
  expect_error(no_wfs, {}, "wfs", "missing");
  // A WFS whose subaperture count is given neither in the entry nor in wfs_defaults.
  expect_error(replaced(kBase, "  subapertures: 4\n", ""), {}, "wfs[0].subapertures", "missing");
  expect_error(replaced(kBase, "  noise: {sigma_rad: 1.0e-7}\n", ""), {}, "wfs[0].noise",
               "missing");
  // A noise block with neither sigma_rad nor photons: photons is then required.
  expect_error(kBase, {"wfs_defaults.noise={read_noise_e: 3}"}, "wfs_defaults.noise.photons",
               "missing");
  // A telescope block that is missing altogether.
  expect_error(replaced(kBase, "telescope: {diameter_m: 4.0, central_obstruction_m: 0.5}\n", ""),
               {}, "telescope", "missing");
}

TEST(ConfigError, WrongType) {
  // A string where a number is expected.
  expect_error(kBase, {"atmosphere.r0_m=fifteen"}, "atmosphere.r0_m", "'fifteen'");
  EXPECT_EQ(error_of(kBase, {"atmosphere.r0_m=fifteen"}).expected(), "a number");
  expect_error(replaced(kBase, "frame_rate_hz: 100", "frame_rate_hz: 100 Hz"), {}, "frame_rate_hz",
               "'100 Hz'");
  // A fraction where a whole number is expected.
  expect_error(kBase, {"wfs_defaults.subapertures=4.5"}, "wfs_defaults.subapertures", "'4.5'");
  EXPECT_EQ(error_of(kBase, {"wfs_defaults.subapertures=4.5"}).expected(), "a whole number");
  // A scalar where a list is expected.
  expect_error(kBase, {"wfs=3"}, "wfs", "'3'");
  EXPECT_TRUE(contains(error_of(kBase, {"wfs=3"}).expected(), "a list"));
  expect_error(kBase, {"atmosphere.layers=7"}, "atmosphere.layers", "'7'");
  expect_error(kBase, {"time_offsets.dt_s=0.03"}, "time_offsets.dt_s", "'0.03'");
  // A scalar where a mapping is expected, and a list where a number is expected.
  expect_error(kBase, {"telescope=30"}, "telescope", "'30'");
  EXPECT_TRUE(contains(error_of(kBase, {"telescope=30"}).expected(), "a mapping"));
  expect_error(kBase, {"telescope.diameter_m=[4, 5]"}, "telescope.diameter_m", "[4, 5]");
  // Infinity and NaN are not numbers the parser accepts.
  expect_error(kBase, {"atmosphere.outer_scale_m=.inf"}, "atmosphere.outer_scale_m", "'.inf'");
  expect_error(kBase, {"atmosphere.r0_m=.nan"}, "atmosphere.r0_m", "'.nan'");
}

TEST(ConfigError, EmptyLists) {
  expect_error(kBase, {"wfs=[]"}, "wfs", "[]");
  expect_error(kBase, {"atmosphere.layers=[]"}, "atmosphere.layers", "[]");
}

TEST(ConfigError, NegativeAltitude) {
  expect_error(kBase, {"atmosphere.layers.1.altitude_m=-100"}, "atmosphere.layers[1].altitude_m",
               "'-100'");
  expect_error(replaced(kBase, "altitude_m: 0,", "altitude_m: -1,"), {},
               "atmosphere.layers[0].altitude_m", "'-1'");
}

TEST(ConfigError, OutOfRangeNumbers) {
  expect_error(kBase, {"telescope.diameter_m=0"}, "telescope.diameter_m", "'0'");
  expect_error(kBase, {"frame_rate_hz=-800"}, "frame_rate_hz", "'-800'");
  expect_error(kBase, {"atmosphere.layers.0.wind_speed_ms=-5"},
               "atmosphere.layers[0].wind_speed_ms", "'-5'");
  expect_error(kBase, {"wfs_defaults.subapertures=0"}, "wfs_defaults.subapertures", "'0'");
  expect_error(kBase, {"wfs_defaults.valid_threshold=1.5"}, "wfs_defaults.valid_threshold",
               "'1.5'");
  expect_error(kBase, {"wfs_defaults.noise.sigma_rad=0"}, "wfs_defaults.noise.sigma_rad", "'0'");
  expect_error(kBase, {"reconstruction.epsilon=0"}, "reconstruction.epsilon", "'0'");
  expect_error(kBase, {"wfs.0.radius_arcsec=-20"}, "wfs[0].radius_arcsec", "'-20'");
}

TEST(ConfigError, Cn2FractionsNotSummingToOne) {
  const ConfigError e = error_of(kBase, {"atmosphere.layers.0.cn2_fraction=0.5"});
  EXPECT_TRUE(ends_with(e.key(), "cn2_fraction")) << e.what();
  EXPECT_EQ(e.key(), "atmosphere.layers[*].cn2_fraction");
  EXPECT_TRUE(contains(e.what(), "0.8")) << e.what();  // the sum found
  // Within 1e-3 of 1 is accepted.
  EXPECT_NO_THROW((void)parse_config(kBase, {"atmosphere.layers.0.cn2_fraction=0.7005"}));
  // Reconstruction layers are checked the same way.
  const ConfigError r =
      error_of(kBase, {"reconstruction.layers=[{altitude_m: 0, cn2_fraction: 0.5}, "
                       "{altitude_m: 5000, cn2_fraction: 0.2}]"});
  EXPECT_EQ(r.key(), "reconstruction.layers[*].cn2_fraction") << r.what();
  EXPECT_TRUE(contains(r.what(), "0.7")) << r.what();
  // A single fraction must be > 0.
  expect_error(kBase, {"atmosphere.layers.0.cn2_fraction=0"}, "atmosphere.layers[0].cn2_fraction",
               "'0'");
}

TEST(ConfigError, LgsRangeBelowHighestLayer) {
  expect_error(kBase, {"wfs.2.range_m=5000"}, "wfs[2].range_m", "'5000'");
  const ConfigError e = error_of(kBase, {"wfs.2.range_m=5000"});
  EXPECT_TRUE(contains(e.expected(), "6000")) << e.what();  // the highest layer
  // At the highest layer is not above it.
  expect_error(kBase, {"wfs.2.range_m=6000"}, "wfs[2].range_m", "'6000'");
  // The reconstruction layers count too.
  expect_error(kBase,
               {"reconstruction.layers=[{altitude_m: 0, cn2_fraction: 0.5}, "
                "{altitude_m: 25000, cn2_fraction: 0.5}]"},
               "wfs[2].range_m", "'20000'");
  // A range given in wfs_defaults is reported there.
  expect_error(kBase, {"wfs_defaults.range_m=3000"}, "wfs_defaults.range_m", "'3000'");
  expect_error(kBase, {"wfs.2.range_m=-1"}, "wfs[2].range_m", "'-1'");
}

TEST(ConfigError, TimeOffsetRoundingToZeroFrames) {
  // 4 ms at 100 Hz is 0.4 frames.
  expect_error(kBase, {"time_offsets.dt_s=[0.004]"}, "time_offsets.dt_s[0]", "'0.004'");
  const ConfigError e = error_of(kBase, {"time_offsets.dt_s=[0.004]"});
  EXPECT_TRUE(contains(e.value(), "0.4")) << e.what();  // the number of frames
  expect_error(kBase, {"time_offsets.dt_s=[0.03, -0.05]"}, "time_offsets.dt_s[1]", "'-0.05'");
  // In the count form the error names dt_max_s: 50 ms / 20 = 0.25 frames.
  expect_error(kBase, {"time_offsets={count: 20, dt_max_s: 0.05}"}, "time_offsets.dt_max_s",
               "'0.05'");
}

TEST(ConfigError, DuplicateTimeOffsets) {
  // 30 ms and 31 ms both round to 3 frames at 100 Hz.
  expect_error(kBase, {"time_offsets.dt_s=[0.03, 0.031]"}, "time_offsets.dt_s[1]", "'0.031'");
  const ConfigError e = error_of(kBase, {"time_offsets.dt_s=[0.03, 0.031]"});
  EXPECT_TRUE(contains(e.value(), "3 frames")) << e.what();
  expect_error(kBase, {"time_offsets.dt_s=[0.05, 0.02, 0.05]"}, "time_offsets.dt_s[2]", "'0.05'");
  // Both forms at once.
  expect_error(kBase, {"time_offsets={dt_s: [0.03], count: 1, dt_max_s: 0.03}"}, "time_offsets",
               "dt_s");
}

TEST(ConfigError, NoiseGivenBothWays) {
  expect_error(kBase, {"wfs_defaults.noise={sigma_rad: 1e-7, photons: 500}"}, "wfs_defaults.noise",
               "photons: 500");
  EXPECT_TRUE(
      contains(error_of(kBase, {"wfs_defaults.noise={sigma_rad: 1e-7, photons: 500}"}).expected(),
               "not both"));
  expect_error(kBase, {"wfs.1.noise={sigma_rad: 1e-7, photons: 500}"}, "wfs[1].noise",
               "sigma_rad: 1e-7");
}

TEST(ConfigError, DirectionGivenTwoWays) {
  expect_error(kBase, {"wfs.0.x_arcsec=5"}, "wfs[0]", "x_arcsec: 5");
  EXPECT_TRUE(contains(error_of(kBase, {"wfs.0.x_arcsec=5"}).expected(), "exactly one way"));
  expect_error(kBase, {"wfs.2.ring={count: 3, radius_arcsec: 10}"}, "wfs[2]", "ring");
  expect_error(kBase, {"science.0.angle_deg=30"}, "science[0]", "angle_deg: 30");
  // No direction at all is the same error.
  expect_error(kBase, {"science=[{}]"}, "science[0]", "{}");
}

TEST(ConfigError, ObstructionNotSmallerThanDiameter) {
  expect_error(kBase, {"telescope.central_obstruction_m=4"}, "telescope.central_obstruction_m",
               "'4'");
  expect_error(kBase, {"telescope.central_obstruction_m=4.5"}, "telescope.central_obstruction_m",
               "'4.5'");
  expect_error(kBase, {"telescope.central_obstruction_m=-0.1"}, "telescope.central_obstruction_m",
               "'-0.1'");
}

TEST(ConfigError, OversamplingOutOfRange) {
  expect_error(kBase, {"reconstruction.oversampling=5"}, "reconstruction.oversampling", "'5'");
  expect_error(kBase, {"reconstruction.oversampling=0"}, "reconstruction.oversampling", "'0'");
  EXPECT_TRUE(contains(error_of(kBase, {"reconstruction.oversampling=0"}).expected(), "1 to 4"));
  EXPECT_EQ(parse_config(kBase, {"reconstruction.oversampling=4"}).oversampling(), 4);
}

TEST(ConfigError, GridTooLargeForMemory) {
  // A 1 km telescope with 100 x 100 subapertures of 10 m at four grid points each, and a wind
  // that carries the top layer 200,000 km in one time step: the grid of that layer has
  // about 1e8 x 1e3 nodes, terabytes. The geometry's constructor sizes the grids before it
  // makes them, so this must fail fast and without allocating them.
  const std::vector<std::string> big = {"telescope.diameter_m=1000",
                                        "telescope.central_obstruction_m=0",
                                        "wfs_defaults.subapertures=100",
                                        "reconstruction.oversampling=4"};
  // Without the wind the same system fits.
  const SystemGeometry fits = parse_config(kBase, big);
  EXPECT_LT(solver_memory_bytes(fits, sizeof(double)), physical_memory_bytes() / 2);

  std::vector<std::string> too_big = big;
  // The fastest wind allowed over the longest time offset allowed (1e6 frames at 1 Hz).
  too_big.insert(too_big.end(), {"atmosphere.layers.1.wind_speed_ms=200", "frame_rate_hz=1",
                                 "time_offsets.dt_s=[1000000]"});
  const auto start = std::chrono::steady_clock::now();
  const ConfigError e = error_of(kBase, too_big);
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  EXPECT_EQ(e.key(), "reconstruction.oversampling") << e.what();
  EXPECT_TRUE(contains(e.what(), "got 4 ")) << e.what();  // the oversampling
  EXPECT_TRUE(contains(e.value(), "GiB")) << e.what();
  EXPECT_TRUE(contains(e.expected(), "half the machine's memory")) << e.what();
  EXPECT_LT(seconds, 1.0);
}

// Found while fuzzing the configuration (docs/fuzzing.md): WFS too many and too large for the
// memory are refused as they are read, before they are copied or built (a ring of 1000 WFS of
// 2000 x 2000 subapertures took hours to be refused; 1000 copies of an amplitude map of
// 2048 x 2048, 32 GiB, ran out of memory).
TEST(ConfigError, WfsBeyondTheMemoryRefusedAsRead) {
  // Each needs over 60 GiB: a machine of more than twice that takes them.
  if (physical_memory_bytes() / 2 > (std::size_t(60) << 30)) GTEST_SKIP() << "a large machine";
  auto refused_fast = [](const std::vector<std::string>& overrides, const ConfigOptions& o) {
    const auto start = std::chrono::steady_clock::now();
    try {
      (void)parse_configuration(kBase, overrides, o);
      ADD_FAILURE() << "no ConfigError was thrown";
    } catch (const ConfigError& e) {
      EXPECT_EQ(e.key(), "reconstruction.oversampling") << e.what();
      EXPECT_TRUE(contains(e.value(), "need at least")) << e.what();
      EXPECT_TRUE(contains(e.expected(), "half the machine's memory")) << e.what();
    }
    EXPECT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count(), 5.0);
  };
  const std::string ring = "wfs.2={ring: {count: 1000, radius_arcsec: 10}, subapertures: ";
  refused_fast({ring + "2000, noise: {sigma_rad: 1e-7}}"}, {});
  ConfigOptions maps;
  maps.read_image = [](const std::string&) {
    return MapImage{2048, 2048, std::vector<double>(std::size_t(2048) * 2048, 1.0)};
  };
  refused_fast({ring + "32, noise: {sigma_rad: 1e-7}, pupil_amplitude: map.fits}"}, maps);
}

// Found with the above: marking the valid subapertures of a WFS of 2000 x 2000 subapertures
// took tens of seconds when each was sampled 16 x 16 times; only those on the pupil's edges
// are sampled now.
TEST(Config, LargeWfsParsesInSeconds) {
  const auto start = std::chrono::steady_clock::now();
  const SystemGeometry g = parse_config(kBase, {"telescope.diameter_m=30",
                                                "wfs=[{x_arcsec: 0, subapertures: 1000, noise: "
                                                "{sigma_rad: 1e-7}}]"});
  EXPECT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count(), 5.0);
  // The annulus of 30 m with a 0.5 m obstruction in subapertures of 3 cm: pi/4 (1 - (0.5 /
  // 30)^2) of the 1000^2, within the subapertures on the edges.
  const double expected = 0.25 * 3.14159265358979 * (1 - 0.25 / 900) * 1000.0 * 1000.0;
  EXPECT_NEAR(double(g.wfs()[0].n_valid()), expected, 4 * 1000.0);
}

TEST(ConfigError, ImpossibleGeometry) {
  // An obstruction so large that no subaperture is half illuminated.
  const ConfigError e = error_of(kBase, {"telescope.central_obstruction_m=3.99"});
  EXPECT_EQ(e.key(), "(geometry)") << e.what();
  EXPECT_TRUE(contains(e.what(), "no valid subaperture")) << e.what();
}

TEST(ConfigError, NotYaml) {
  const ConfigError e = error_of("telescope: {diameter_m: [4.0\n");
  EXPECT_EQ(e.key(), "(document)") << e.what();
}

// ---------------------------------------------------------------------------------------------
// --set overrides.

TEST(ConfigOverride, ValueChangesTheGeometry) {
  const SystemGeometry base = parse_config(kBase);
  const SystemGeometry g = parse_config(kBase, {"atmosphere.r0_m=0.1"});
  EXPECT_DOUBLE_EQ(base.r0_m(), 0.15);
  EXPECT_DOUBLE_EQ(g.r0_m(), 0.1);

  const SystemGeometry fine = parse_config(kBase, {"wfs.0.subapertures=8"});
  ASSERT_EQ(fine.n_wfs(), 3);
  EXPECT_EQ(fine.wfs()[0].n_subap, 8);
  EXPECT_DOUBLE_EQ(fine.wfs()[0].pitch_m, 0.5);
  EXPECT_GT(fine.wfs()[0].n_valid(), base.wfs()[0].n_valid());
  EXPECT_EQ(fine.wfs()[1].n_valid(), base.wfs()[1].n_valid());  // the others keep the defaults
  EXPECT_GT(fine.n_slopes(), base.n_slopes());
  EXPECT_DOUBLE_EQ(fine.dx_m(), 0.5);  // the finest WFS sets the grid

  // Overrides apply in order; the value is YAML (here a mapping).
  const SystemGeometry twice = parse_config(kBase, {"atmosphere.r0_m=0.1", "atmosphere.r0_m=0.2"});
  EXPECT_DOUBLE_EQ(twice.r0_m(), 0.2);
  const SystemGeometry noise = parse_config(kBase, {"wfs.2.noise={sigma_rad: 2.0e-7}"});
  EXPECT_DOUBLE_EQ(noise.wfs()[2].noise.sigma_rad, 2e-7);
  EXPECT_DOUBLE_EQ(noise.wfs()[0].noise.sigma_rad, 1e-7);
  // A key that is absent but allowed can be added.
  EXPECT_DOUBLE_EQ(parse_config(kBase, {"wfs.0.valid_threshold=0.9"}).wfs()[0].valid_threshold,
                   0.9);
}

TEST(ConfigOverride, IndexOutOfRange) {
  const ConfigError e = error_of(kBase, {"wfs.5.subapertures=8"});
  EXPECT_EQ(e.key(), "wfs.5") << e.what();
  EXPECT_TRUE(contains(e.what(), "'5'")) << e.what();
  EXPECT_TRUE(contains(e.expected(), "3")) << e.what();  // the list's length
  expect_error(kBase, {"atmosphere.layers.2.altitude_m=100"}, "atmosphere.layers.2", "'2'");
  // Not a number where the path reaches a list.
  expect_error(kBase, {"wfs.first.subapertures=8"}, "wfs.first", "'first'");
}

TEST(ConfigOverride, Malformed) {
  expect_error(kBase, {"atmosphere.r0_m"}, "--set", "'atmosphere.r0_m'");
  EXPECT_EQ(error_of(kBase, {"atmosphere.r0_m"}).expected(), "key.path=value");
  expect_error(kBase, {"=0.1"}, "--set", "'=0.1'");
  // A value that is not YAML names the path.
  const ConfigError e = error_of(kBase, {"atmosphere.r0_m=[0.1"});
  EXPECT_EQ(e.key(), "atmosphere.r0_m") << e.what();
  EXPECT_TRUE(contains(e.expected(), "valid YAML")) << e.what();
  // A path through a scalar.
  expect_error(kBase, {"telescope.diameter_m.inner=1"}, "telescope.diameter_m.inner", "'4.0'");
}

TEST(ConfigOverride, UnknownKeyIsReported) {
  const ConfigError e = error_of(kBase, {"telescope.diamter_m=3"});
  EXPECT_EQ(e.key(), "telescope.diamter_m") << e.what();
  EXPECT_TRUE(contains(e.what(), "'3'")) << e.what();
  EXPECT_TRUE(contains(e.expected(), "unknown key")) << e.what();
  // A new top-level path is reported at its first unknown key.
  expect_error(kBase, {"colour.shade=blue"}, "colour", "shade: blue");
  expect_error(kBase, {"wfs.1.colour=red"}, "wfs[1].colour", "'red'");
}

// ---------------------------------------------------------------------------------------------
// Time offsets.

TEST(ConfigTimeOffsets, CountAndMaximum) {
  const SystemGeometry g =
      parse_config(kBase, {"frame_rate_hz=800", "time_offsets={count: 2, dt_max_s: 0.05}"});
  EXPECT_EQ(g.offsets_frames(), (std::vector<int>{0, 20, 40}));
  EXPECT_DOUBLE_EQ(g.offset_s(1), 0.025);
  EXPECT_DOUBLE_EQ(g.offset_s(2), 0.05);
  EXPECT_EQ(parse_config(kBase, {"time_offsets={count: 0, dt_max_s: 0.05}"}).offsets_frames(),
            (std::vector<int>{0}));
  // count needs dt_max_s and the other way round.
  expect_error(kBase, {"time_offsets={count: 2}"}, "time_offsets.dt_max_s", "missing");
  expect_error(kBase, {"time_offsets={dt_max_s: 0.05}"}, "time_offsets.count", "missing");
  expect_error(kBase, {"time_offsets={count: -1, dt_max_s: 0.05}"}, "time_offsets.count", "'-1'");
}

TEST(ConfigTimeOffsets, RoundedToWholeFramesAndSorted) {
  // At 100 Hz: 34 ms is 3.4 frames -> 3, 16 ms is 1.6 frames -> 2, 66 ms -> 7.
  const SystemGeometry g = parse_config(kBase, {"time_offsets.dt_s=[0.034, 0.016, 0.066]"});
  EXPECT_EQ(g.offsets_frames(), (std::vector<int>{0, 2, 3, 7}));
  EXPECT_DOUBLE_EQ(g.offset_s(2), 0.03);
  // 6 ms is 0.6 frames: rounds up to one frame.
  EXPECT_EQ(parse_config(kBase, {"time_offsets.dt_s=[0.006]"}).offsets_frames(),
            (std::vector<int>{0, 1}));
  EXPECT_EQ(parse_config(kBase, {"time_offsets.dt_s=[]"}).offsets_frames(), (std::vector<int>{0}));
  // The frame rate decides: 30 ms is 24 frames at 800 Hz.
  EXPECT_EQ(parse_config(kBase, {"frame_rate_hz=800"}).offsets_frames(), (std::vector<int>{0, 24}));
}

// ---------------------------------------------------------------------------------------------
// Directions and the ring shorthand.

TEST(ConfigDirections, RingExpands) {
  const SystemGeometry g =
      parse_config(kBase, {"wfs=[{ring: {count: 4, radius_arcsec: 60, angle0_deg: 30}}, "
                           "{x_arcsec: 0, y_arcsec: 0, range_m: 90000, subapertures: 2}]"});
  ASSERT_EQ(g.n_wfs(), 5);
  const double r = 60 * kArcsecRad;
  const double a0 = 30.0 * 3.14159265358979323846 / 180.0;
  const double a1 = 120.0 * 3.14159265358979323846 / 180.0;
  EXPECT_NEAR(g.wfs()[0].star.direction.x_rad, r * std::cos(a0), 1e-15);
  EXPECT_NEAR(g.wfs()[0].star.direction.y_rad, r * std::sin(a0), 1e-15);
  EXPECT_NEAR(g.wfs()[1].star.direction.x_rad, r * std::cos(a1), 1e-15);
  EXPECT_NEAR(g.wfs()[1].star.direction.y_rad, r * std::sin(a1), 1e-15);
  for (int k = 0; k < 4; ++k) {
    const Direction& d = g.wfs()[k].star.direction;
    EXPECT_NEAR(std::hypot(d.x_rad, d.y_rad), r, 1e-15) << k;
    EXPECT_EQ(g.wfs()[k].n_subap, 4) << k;  // from wfs_defaults
    EXPECT_FALSE(g.wfs()[k].star.is_lgs()) << k;
  }
  EXPECT_EQ(g.wfs()[4].n_subap, 2);
  EXPECT_TRUE(g.wfs()[4].star.is_lgs());

  // angle0_deg defaults to 0; a ring works for science directions too.
  const SystemGeometry s = parse_config(kBase, {"science=[{ring: {count: 3, radius_arcsec: 10}}]"});
  ASSERT_EQ(s.science().size(), 3u);
  EXPECT_NEAR(s.science()[0].x_rad, 10 * kArcsecRad, 1e-18);
  EXPECT_NEAR(s.science()[0].y_rad, 0.0, 1e-18);
  EXPECT_NEAR(s.science()[1].x_rad, 10 * kArcsecRad * std::cos(2 * 3.14159265358979323846 / 3),
              1e-18);
  // Ring errors.
  expect_error(kBase, {"science=[{ring: {count: 0, radius_arcsec: 10}}]"}, "science[0].ring.count",
               "'0'");
  expect_error(kBase, {"science=[{ring: {count: 2, radius: 10}}]"}, "science[0].ring.radius",
               "'10'");
}

TEST(ConfigDirections, PolarAndCartesian) {
  const SystemGeometry g =
      parse_config(kBase, {"science=[{radius_arcsec: 30, angle_deg: 90}, {x_arcsec: 5}, "
                           "{radius_arcsec: 12}]"});
  ASSERT_EQ(g.science().size(), 3u);
  // Position angles from +x counter-clockwise: 90 deg is +y.
  EXPECT_NEAR(g.science()[0].x_rad, 0.0, 1e-18);
  EXPECT_NEAR(g.science()[0].y_rad, 30 * kArcsecRad, 1e-18);
  EXPECT_NEAR(g.science()[1].x_rad, 5 * kArcsecRad, 1e-18);
  EXPECT_DOUBLE_EQ(g.science()[1].y_rad, 0.0);
  EXPECT_NEAR(g.science()[2].x_rad, 12 * kArcsecRad, 1e-18);
  EXPECT_NEAR(g.science()[2].y_rad, 0.0, 1e-18);
  // An angle without a radius.
  expect_error(kBase, {"science=[{angle_deg: 45}]"}, "science[0].radius_arcsec", "missing");
}

TEST(ConfigUnits, WindDirectionIsTheVelocityDirection) {
  const Configuration config = parse_configuration(
      kBase, {"atmosphere.layers.0.wind_direction_deg=90", "atmosphere.layers.1.wind_speed_ms=10",
              "atmosphere.layers.1.wind_direction_deg=180"});
  EXPECT_NEAR(config.atmosphere.layers[0].wind_x_ms, 0.0, 1e-12);
  EXPECT_NEAR(config.atmosphere.layers[0].wind_y_ms, 5.0, 1e-12);
  EXPECT_NEAR(config.atmosphere.layers[1].wind_x_ms, -10.0, 1e-12);
  EXPECT_NEAR(config.atmosphere.layers[1].wind_y_ms, 0.0, 1e-12);
  // Wind speed and direction default to 0.
  const AtmosphereConfig calm =
      parse_configuration(kBase, {"atmosphere.layers=[{altitude_m: 0, cn2_fraction: 1}]"})
          .atmosphere;
  EXPECT_DOUBLE_EQ(calm.layers[0].wind_x_ms, 0.0);
  EXPECT_DOUBLE_EQ(calm.layers[0].wind_y_ms, 0.0);
}

// ---------------------------------------------------------------------------------------------
// Slope noise from photons and read noise.

TEST(ConfigNoise, PhotonModel) {
  const SystemGeometry g = parse_config(
      kBase, {"wfs_defaults.noise={photons: 500, read_noise_e: 3, spot_fwhm_arcsec: 1.2, "
              "pixel_scale_arcsec: 0.4, window_pixels: 8}"});
  const SlopeNoise& n = g.wfs()[0].noise;
  EXPECT_DOUBLE_EQ(n.photons, 500.0);
  EXPECT_DOUBLE_EQ(n.read_noise_e, 3.0);
  EXPECT_NEAR(n.spot_fwhm_rad, 1.2 * kArcsecRad, 1e-18);
  EXPECT_NEAR(n.pixel_rad, 0.4 * kArcsecRad, 1e-18);
  EXPECT_EQ(n.window_pixels, 8);
  EXPECT_DOUBLE_EQ(n.sigma_rad, centroid_noise_rad(500, 3, n.spot_fwhm_rad, n.pixel_rad, 8));
  EXPECT_GT(n.sigma_rad, 0.0);

  // Defaults: no read noise, 1 arcsec spot, 0.5 arcsec pixels, 6 x 6 window.
  const SlopeNoise d = parse_config(kBase, {"wfs_defaults.noise={photons: 500}"}).wfs()[1].noise;
  EXPECT_DOUBLE_EQ(d.read_noise_e, 0.0);
  EXPECT_NEAR(d.spot_fwhm_rad, 1.0 * kArcsecRad, 1e-18);
  EXPECT_NEAR(d.pixel_rad, 0.5 * kArcsecRad, 1e-18);
  EXPECT_EQ(d.window_pixels, 6);
  EXPECT_DOUBLE_EQ(d.sigma_rad, centroid_noise_rad(500, 0, kArcsecRad, 0.5 * kArcsecRad, 6));

  // Fewer photons, more noise.
  const double few =
      parse_config(kBase, {"wfs_defaults.noise={photons: 50, read_noise_e: 3, spot_fwhm_arcsec: "
                           "1.2, pixel_scale_arcsec: 0.4, window_pixels: 8}"})
          .wfs()[0]
          .noise.sigma_rad;
  EXPECT_GT(few, n.sigma_rad);

  expect_error(kBase, {"wfs_defaults.noise={photons: 0}"}, "wfs_defaults.noise.photons", "'0'");
  expect_error(kBase, {"wfs_defaults.noise={photons: 100, window_pixels: 1}"},
               "wfs_defaults.noise.window_pixels", "'1'");
  expect_error(kBase, {"wfs_defaults.noise={photons: 100, read_noise_e: -1}"},
               "wfs_defaults.noise.read_noise_e", "'-1'");
}

TEST(ConfigNoise, CentroidNoiseGrowsAsPhotonsDrop) {
  const double fwhm = kArcsecRad, pix = 0.5 * kArcsecRad;
  double previous = 0.0;
  for (const double photons : {10000.0, 1000.0, 100.0, 10.0, 1.0}) {
    const double s = centroid_noise_rad(photons, 3.0, fwhm, pix, 6);
    EXPECT_GT(s, previous) << photons;
    previous = s;
  }
  // Photon noise alone: sigma_spot / sqrt(N), sigma_spot = FWHM / (2 sqrt(2 ln 2)).
  const double sigma_spot = fwhm / (2.0 * std::sqrt(2.0 * std::log(2.0)));
  EXPECT_NEAR(centroid_noise_rad(100.0, 0.0, fwhm, pix, 6), sigma_spot / 10.0, 1e-20);
  // Read noise adds to it.
  EXPECT_GT(centroid_noise_rad(100.0, 3.0, fwhm, pix, 6),
            centroid_noise_rad(100.0, 0.0, fwhm, pix, 6));
}

// The resolved configuration (tomo config) parsed again is the same configuration, bit for
// bit, for every preset and for overrides of every kind of key; and it is a fixed point.
void expect_same_layers(const std::vector<Layer>& a, const std::vector<Layer>& b) {
  ASSERT_EQ(a.size(), b.size());
  for (std::size_t l = 0; l < a.size(); ++l) {
    EXPECT_EQ(a[l].altitude_m, b[l].altitude_m);
    EXPECT_EQ(a[l].cn2_fraction, b[l].cn2_fraction);
    EXPECT_EQ(a[l].wind_x_ms, b[l].wind_x_ms);
    EXPECT_EQ(a[l].wind_y_ms, b[l].wind_y_ms);
  }
}

void expect_same_configuration(const Configuration& a, const Configuration& b) {
  const GeometryConfig &x = a.geometry.config(), &y = b.geometry.config();
  EXPECT_EQ(x.name, y.name);
  EXPECT_EQ(x.telescope.diameter_m, y.telescope.diameter_m);
  EXPECT_EQ(x.telescope.obstruction_m, y.telescope.obstruction_m);
  EXPECT_EQ(x.r0_m, y.r0_m);
  EXPECT_EQ(x.outer_scale_m, y.outer_scale_m);
  EXPECT_EQ(x.frame_rate_hz, y.frame_rate_hz);
  expect_same_layers(x.layers, y.layers);
  ASSERT_EQ(x.wfs.size(), y.wfs.size());
  for (std::size_t w = 0; w < x.wfs.size(); ++w) {
    EXPECT_EQ(x.wfs[w].n_subap, y.wfs[w].n_subap);
    EXPECT_EQ(x.wfs[w].pitch_m, y.wfs[w].pitch_m);
    EXPECT_EQ(x.wfs[w].star.direction.x_rad, y.wfs[w].star.direction.x_rad);
    EXPECT_EQ(x.wfs[w].star.direction.y_rad, y.wfs[w].star.direction.y_rad);
    EXPECT_EQ(x.wfs[w].star.range_m, y.wfs[w].star.range_m);
    EXPECT_EQ(x.wfs[w].valid_threshold, y.wfs[w].valid_threshold);
    EXPECT_EQ(x.wfs[w].noise.sigma_rad, y.wfs[w].noise.sigma_rad);
    EXPECT_EQ(x.wfs[w].noise.elongation.on, y.wfs[w].noise.elongation.on);
    for (std::size_t s = 0; s < a.geometry.wfs()[w].noise_covariance.size(); ++s) {
      EXPECT_EQ(a.geometry.wfs()[w].noise_covariance[s].xx,
                b.geometry.wfs()[w].noise_covariance[s].xx);
      EXPECT_EQ(a.geometry.wfs()[w].noise_covariance[s].xy,
                b.geometry.wfs()[w].noise_covariance[s].xy);
    }
    EXPECT_EQ(a.geometry.wfs()[w].valid_index, b.geometry.wfs()[w].valid_index);
    EXPECT_EQ(x.wfs[w].valid_map, y.wfs[w].valid_map);
    EXPECT_EQ(x.wfs[w].slope_order, y.wfs[w].slope_order);
    EXPECT_EQ(x.wfs[w].amplitude, y.wfs[w].amplitude);
    EXPECT_EQ(x.wfs[w].amplitude_side, y.wfs[w].amplitude_side);
  }
  ASSERT_EQ(x.science.size(), y.science.size());
  for (std::size_t d = 0; d < x.science.size(); ++d) {
    EXPECT_EQ(x.science[d].x_rad, y.science[d].x_rad);
    EXPECT_EQ(x.science[d].y_rad, y.science[d].y_rad);
  }
  EXPECT_EQ(x.offsets_frames, y.offsets_frames);
  EXPECT_EQ(x.oversampling, y.oversampling);
  EXPECT_EQ(x.epsilon, y.epsilon);
  EXPECT_EQ(x.cone_range_m, y.cone_range_m);
  ASSERT_EQ(a.geometry.grids().size(), b.geometry.grids().size());
  for (std::size_t l = 0; l < a.geometry.grids().size(); ++l) {
    EXPECT_EQ(a.geometry.grids()[l].nx, b.geometry.grids()[l].nx);
    EXPECT_EQ(a.geometry.grids()[l].ny, b.geometry.grids()[l].ny);
    EXPECT_EQ(a.geometry.grids()[l].dx, b.geometry.grids()[l].dx);
    EXPECT_EQ(a.geometry.grids()[l].x0, b.geometry.grids()[l].x0);
    EXPECT_EQ(a.geometry.grids()[l].y0, b.geometry.grids()[l].y0);
  }
  EXPECT_EQ(a.atmosphere.r0_m, b.atmosphere.r0_m);
  EXPECT_EQ(a.atmosphere.outer_scale_m, b.atmosphere.outer_scale_m);
  expect_same_layers(a.atmosphere.layers, b.atmosphere.layers);
}

TEST(ResolvedYaml, ParsesBackToTheSameConfigurationBitForBit) {
  std::vector<Configuration> cases;
  for (const std::string& name : preset_names()) cases.push_back(load_configuration(name));
  // Overrides of each kind: a ring, polar and x/y directions, winds, reconstruction layers of
  // their own, cone coordinates, a detector noise model, an obstruction.
  cases.push_back(parse_configuration(
      test::kSmallYaml,
      {"science=[{ring: {count: 5, radius_arcsec: 33.3, angle0_deg: 7}}, {x_arcsec: 1.1}]",
       "reconstruction.layers=[{altitude_m: 0, cn2_fraction: 0.5, wind_speed_ms: 3.3, "
       "wind_direction_deg: 71}, {altitude_m: 7000, cn2_fraction: 0.5}]",
       "wfs_defaults.noise={photons: 300, read_noise_e: 3}",
       "time_offsets={count: 2, dt_max_s: 0.05}", "reconstruction.oversampling=2",
       "reconstruction.epsilon=3.3e-5"}));
  cases.push_back(parse_configuration(test::kSmallYaml, test::kConeCoordinates));
  // Elongated LGS spots: the detector model and the elongation are written, not one rms.
  cases.push_back(parse_configuration(
      test::kSmallYaml,
      {"wfs.2.noise={photons: 500, read_noise_e: 2.5, spot_fwhm_arcsec: 0.83, "
       "pixel_scale_arcsec: 0.37, window_pixels: 10, elongation: {sodium_altitude_km: 20.3, "
       "sodium_half_width_km: 1.7, launch_x_m: 1.3, launch_y_m: -0.7}}"}));
  ASSERT_TRUE(cases.back().geometry.wfs()[2].elongated());
  cases.push_back(parse_configuration(test::kSmallYaml,
                                      {"wfs.1.valid_subapertures=['0110', '1111', '1011', '0110']",
                                       "wfs.2.slope_order=xyxy"}));
  cases.push_back(parse_configuration(
      test::kSmallYaml,
      {test::amplitude_override("wfs.0.pupil_amplitude", 4, 3),
       "wfs.1.pupil_amplitude=[[0.1,0.3,1,1],[0.7,1,1,1],[1,1,0.2,1],[1,1,1,1e-3]]"}));
  ASSERT_EQ(cases.back().geometry.wfs()[0].amplitude_side, 12);
  for (const Configuration& c : cases) {
    SCOPED_TRACE(c.geometry.name());
    const std::string yaml = resolved_yaml(c);
    const Configuration back = parse_configuration(yaml);
    expect_same_configuration(c, back);
    EXPECT_EQ(resolved_yaml(back), yaml);  // a fixed point
  }
}

TEST(ResolvedYaml, ComponentsAndRadiansAreKeysOfTheirOwn) {
  EXPECT_THROW(parse_configuration(test::kSmallYaml,
                                   {"atmosphere.layers.0={altitude_m: 0, cn2_fraction: 0.6, "
                                    "wind_x_ms: 1, wind_speed_ms: 2}"}),
               ConfigError);
  EXPECT_THROW(parse_configuration(test::kSmallYaml, {"science=[{x_rad: 1e-5, x_arcsec: 2}]"}),
               ConfigError);
  const Configuration c =
      parse_configuration(test::kSmallYaml, {"science=[{x_rad: 1.25e-5, y_rad: -2e-6}]"});
  EXPECT_EQ(c.geometry.science()[0].x_rad, 1.25e-5);
  EXPECT_EQ(c.geometry.science()[0].y_rad, -2e-6);
}

// An instrument's own valid subapertures replace the threshold rule: rows of 0/1 (lists or
// strings, row 0 at the lowest y), for one WFS or in wfs_defaults; a map of the wrong size,
// a FITS file without a reader and a bad slope order are refused naming the key.
TEST(ValidSubapertureMap, ReplacesTheThresholdRule) {
  const Configuration c = parse_configuration(
      test::kSmallYaml, {"wfs.0.valid_subapertures=[[0,0,0,1],[1,1,1,1],'1001','0000']"});
  EXPECT_EQ(c.geometry.wfs()[0].valid_index, (std::vector<int>{3, 4, 5, 6, 7, 8, 11}));
  // The others keep the rule (the obstructed annulus of the test pupil).
  const SystemGeometry rule = test::small_geometry();
  EXPECT_EQ(c.geometry.wfs()[1].valid_index, rule.wfs()[1].valid_index);
  EXPECT_EQ(c.geometry.n_slopes(), rule.n_slopes() - 2 * rule.wfs()[0].n_valid() + 2 * 7);
  const Configuration d = parse_configuration(
      test::kSmallYaml, {"wfs_defaults.valid_subapertures=['1111','1111','1111','1111']"});
  for (const Wfs& w : d.geometry.wfs()) EXPECT_EQ(w.n_valid(), 16);
  auto refused = [](const std::string& override, const std::string& key, const std::string& what) {
    try {
      (void)parse_configuration(test::kSmallYaml, {override});
      ADD_FAILURE() << override << " was accepted";
    } catch (const ConfigError& e) {
      EXPECT_EQ(e.key().rfind(key, 0), 0U) << e.what();
      EXPECT_NE(std::string(e.what()).find(what), std::string::npos) << e.what();
    }
  };
  refused("wfs.0.valid_subapertures=['111','111','111']", "wfs[0].valid_subapertures",
          "a valid-subaperture map of 4 x 4");
  refused("wfs.0.valid_subapertures=['1111','1111','1111','11x1']", "wfs[0].valid_subapertures",
          "characters 0 or 1");
  refused("wfs.0.valid_subapertures=[[0,0,0,2],[1,1,1,1],'1001','0000']",
          "wfs[0].valid_subapertures", "0 or 1");
  refused("wfs.0.valid_subapertures=mask.fits", "wfs[0].valid_subapertures",
          "read by the tools and the Python module only");
  refused("wfs.0.slope_order=yyxx", "wfs[0].slope_order", "xxyy");
  refused("wfs.0.valid_subapertures=['0000','0000','0000','0000']", "(geometry)",
          "no valid subaperture");
}

// A pupil amplitude map (rows of numbers, or a FITS image through the tools) sets the
// gradient weights and, without a valid-subaperture map, the light of the threshold rule;
// maps of a wrong size, negative or non-finite values and a valid subaperture left dark are
// refused at the key.
TEST(PupilAmplitude, SetsTheThresholdRuleAndIsCheckedAtItsKey) {
  // Light only in the upper half of the pupil (rows 2 and 3 of 4 subapertures), one
  // subaperture there at 40%.
  std::ostringstream map;
  map << "wfs_defaults.pupil_amplitude=[";
  for (int j = 0; j < 8; ++j) {
    map << (j ? ",[" : "[");
    for (int i = 0; i < 8; ++i)
      map << (i ? "," : "") << (j < 4 ? 0.0 : (i < 2 && j >= 6) ? 0.4 : 1.0);
    map << "]";
  }
  map << "]";
  const std::string rows = map.str();
  const Configuration c = parse_configuration(test::kSmallYaml, {rows});
  for (const Wfs& w : c.geometry.wfs()) {
    EXPECT_EQ(w.amplitude_side, 8);
    EXPECT_EQ(w.valid_index, (std::vector<int>{8, 9, 10, 11, 13, 14, 15}));  // 12: 40% < 50%
    EXPECT_DOUBLE_EQ(amplitude_fraction(w, 0, 3), 0.4);
  }
  const Configuration low =
      parse_configuration(test::kSmallYaml, {rows, "wfs_defaults.valid_threshold=0.3"});
  EXPECT_EQ(low.geometry.wfs()[0].n_valid(), 8);
  auto refused = [](const std::vector<std::string>& overrides, const std::string& key,
                    const std::string& what) {
    try {
      (void)parse_configuration(test::kSmallYaml, overrides);
      ADD_FAILURE() << overrides.back() << " was accepted";
    } catch (const ConfigError& e) {
      EXPECT_EQ(e.key().rfind(key, 0), 0U) << e.what();
      EXPECT_NE(std::string(e.what()).find(what), std::string::npos) << e.what();
    }
  };
  refused({"wfs.0.pupil_amplitude=[[1,1,1],[1,1,1],[1,1,1]]"}, "wfs[0].pupil_amplitude", "3 x 3");
  refused({"wfs.0.pupil_amplitude=[[1,1,1,1],[1,1,1],[1,1,1,1],[1,1,1,1]]"},
          "wfs[0].pupil_amplitude", "3 x 4");
  refused({"wfs.0.pupil_amplitude=[[1,1,1,1],[1,-1,1,1],[1,1,1,1],[1,1,1,1]]"},
          "wfs[0].pupil_amplitude[1][1]", "amplitude >= 0");
  refused({"wfs.0.pupil_amplitude=[[1,1,1,1],[1,.nan,1,1],[1,1,1,1],[1,1,1,1]]"},
          "wfs[0].pupil_amplitude[1][1]", "amplitude >= 0");
  refused({"wfs.0.pupil_amplitude=pupil.fits"}, "wfs[0].pupil_amplitude",
          "read by the tools and the Python module only");
  refused({"wfs.0.valid_subapertures=['1111','1111','1111','1111']",
           "wfs.0.pupil_amplitude=[[0,1,1,1],[1,1,1,1],[1,1,1,1],[1,1,1,1]]"},
          "wfs[0].pupil_amplitude", "no light in valid subaperture (0, 0)");
  refused({"wfs.0.pupil_amplitude=[[0,0,0,0],[0,0,0,0],[0,0,0,0],[0,0,0,0]]"}, "(geometry)",
          "no valid subaperture");
}

// Every whole-number key at the limits of int and beyond (INT_MIN, -1, INT_MAX, 2^31, 2^64):
// refused at its key with its bounds, before anything is expanded; none overflows.
TEST(ConfigError, WholeNumbersAtTheLimitsOfTheirType) {
  const std::string keys[] = {"wfs_defaults.subapertures", "reconstruction.oversampling",
                              "science=[{ring: {radius_arcsec: 10, count: VALUE}}]",
                              "time_offsets={dt_max_s: 0.01, count: VALUE}",
                              "wfs_defaults.noise={photons: 700, window_pixels: VALUE}"};
  const std::string expected_key[] = {"wfs_defaults.subapertures", "reconstruction.oversampling",
                                      "science[0].ring.count", "time_offsets.count",
                                      "wfs_defaults.noise.window_pixels"};
  for (const char* value :
       {"-2147483648", "-1", "2147483647", "2147483648", "18446744073709551616"}) {
    for (std::size_t k = 0; k < std::size(keys); ++k) {
      std::string o = keys[k];
      const std::size_t at = o.find("VALUE");
      o = at == std::string::npos ? o + "=" + value : o.replace(at, 5, value);
      SCOPED_TRACE(o);
      const ConfigError e = error_of(test::kSmallYaml, {o});
      EXPECT_EQ(e.key(), expected_key[k]);
    }
  }
}

// Finite extremes are refused at their key, with the bounds the numerics build within, rather
// than failing later inside the preconditioner with a message that names no key.
TEST(ConfigError, FiniteExtremesAreRefusedAtTheirKey) {
  const std::pair<std::string, std::string> cases[] = {
      {"atmosphere.r0_m=1e-300", "atmosphere.r0_m"},
      {"atmosphere.r0_m=1e300", "atmosphere.r0_m"},
      {"telescope.diameter_m=1e300", "telescope.diameter_m"},
      {"wfs_defaults.noise.sigma_rad=1e-12", "wfs_defaults.noise.sigma_rad"},
      {"wfs_defaults.noise.sigma_rad=1e300", "wfs_defaults.noise.sigma_rad"},
      {"reconstruction.epsilon=1e-300", "reconstruction.epsilon"},
      {"atmosphere.outer_scale_m=1e-300", "atmosphere.outer_scale_m"},
      {"atmosphere.layers.0.cn2_fraction=1e-300", "atmosphere.layers[0].cn2_fraction"},
      {"frame_rate_hz=1e300", "frame_rate_hz"},
      {"atmosphere.layers.1.wind_speed_ms=1e300", "atmosphere.layers[1].wind_speed_ms"},
      // Counts bounded before they are expanded (a ring of stars, steps checked pairwise):
      // refused at once, not after seconds of work.
      {"science=[{ring: {count: 2000000000, radius_arcsec: 10}}]", "science[0].ring.count"},
      {"time_offsets={count: 2000000000, dt_max_s: 0.1}", "time_offsets.count"},
  };
  for (const auto& [override, key] : cases) {
    const ConfigError e = error_of(kBase, {override});
    EXPECT_EQ(e.key(), key) << override << ": " << e.what();
    EXPECT_TRUE(contains(e.expected(), " to ")) << e.what();  // the bounds, as numbers
    EXPECT_LT(std::string(e.what()).size(), 200U) << e.what();
  }
  // The bounds themselves build, and the reconstruction's inputs stay finite there.
  for (const char* edge : {"atmosphere.r0_m=0.001", "atmosphere.r0_m=100",
                           "wfs_defaults.noise.sigma_rad=1e-10", "reconstruction.epsilon=1e-12",
                           "reconstruction.epsilon=1e6", "atmosphere.outer_scale_m=0.1"})
    EXPECT_NO_THROW((void)parse_config(kBase, {edge})) << edge;
}

}  // namespace
}  // namespace tomo
