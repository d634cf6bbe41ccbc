// The C interface (c_api/tomo_c.h): argument checks with codes and messages naming the
// argument, configuration errors naming the key, results bit-identical to Reconstructor<float>
// on the same frames, NaN handling, flags and model updates.
#include "c_api/tomo_c.h"

#include <gtest/gtest.h>

#include <climits>

#include <array>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <string>
#include <thread>
#include <vector>

#include "core/config.hpp"
#include "engine/reconstructor.hpp"
#include "sim/atmosphere.hpp"
#include "sim/telemetry.hpp"
#include "tests/support/test_geometry.hpp"
#include "tools/alloc_counter/alloc_counter.hpp"

namespace tomo {
namespace {

// Whether `text` contains `part`, with both in the failure message.
::testing::AssertionResult Contains(const std::string& text, const std::string& part) {
  if (text.find(part) != std::string::npos) return ::testing::AssertionSuccess();
  return ::testing::AssertionFailure() << "'" << text << "' does not contain '" << part << "'";
}

// Owns a handle; fails the test when creation fails.
struct Handle {
  explicit Handle(const char* source = "small", const tomo_rtc_options* o = nullptr) {
    const int rc = tomo_rtc_create_from_file(source, nullptr, 0, o, &rtc);
    EXPECT_EQ(rc, TOMO_OK) << tomo_last_create_error();
  }
  ~Handle() { tomo_rtc_destroy(rtc); }
  Handle(const Handle&) = delete;
  Handle& operator=(const Handle&) = delete;
  tomo_rtc* rtc = nullptr;
};

// A deterministic synthetic frame (radians): smooth plus a little pseudo-random texture.
std::vector<float> synthetic_frame(std::size_t n, int k) {
  std::vector<float> s(n);
  std::uint32_t state = 977u * std::uint32_t(k) + 11u;
  for (std::size_t i = 0; i < n; ++i) {
    state = state * 1664525u + 1013904223u;
    const double noise = double(state) / 4294967296.0 - 0.5;
    s[i] = static_cast<float>(2e-6 * std::sin(0.21 * double(i) + 0.13 * k) + 2e-7 * noise);
  }
  return s;
}

// Frames of the simulated atmosphere of `c` (frozen flow, with noise), as floats.
std::vector<std::vector<float>> simulated_frames(const Configuration& c, int n) {
  sim::ScreenOptions so;
  so.duration_s = n / c.geometry.frame_rate_hz();
  const sim::FrozenFlowAtmosphere atm(c.atmosphere, c.geometry, 1, so);
  const sim::ShTelemetry wfs(c.geometry, atm, 2, 2, true);
  Eigen::VectorXd slopes(c.geometry.n_slopes());
  std::vector<std::vector<float>> frames;
  for (int k = 0; k < n; ++k) {
    wfs.frame(wfs.frame_time(k), slopes);
    frames.emplace_back(slopes.data(), slopes.data() + slopes.size());
  }
  return frames;
}

std::vector<float> science(const tomo_rtc* rtc, int k) {
  std::vector<float> out(tomo_rtc_science_size(rtc));
  EXPECT_EQ(tomo_rtc_science(rtc, k, out.data(), out.size()), TOMO_OK) << tomo_rtc_last_error(rtc);
  return out;
}

std::vector<float> layers(const tomo_rtc* rtc) {
  std::vector<float> out(tomo_rtc_n_unknowns(rtc));
  EXPECT_EQ(tomo_rtc_layers(rtc, out.data(), out.size()), TOMO_OK) << tomo_rtc_last_error(rtc);
  return out;
}

std::vector<float> as_vector(const Vec<float>& v) { return {v.data(), v.data() + v.size()}; }

bool same_bits(const std::vector<float>& a, const std::vector<float>& b) {
  return a.size() == b.size() && std::memcmp(a.data(), b.data(), a.size() * sizeof(float)) == 0;
}

TEST(CApi, DefaultOptionsAreThoseOfReconstructorOptions) {
  tomo_rtc_options o;
  std::memset(&o, 0x7f, sizeof o);
  tomo_rtc_default_options(&o);
  // Each field against the C++ default it stands for, through the codes tomo_c.h documents
  // (warm_start: 0 none, 1 previous, 2 advected; preconditioner: 0 fd, 1 jacobi, 2 none).
  const ReconstructorOptions d;
  constexpr WarmStart kWarm[] = {WarmStart::kNone, WarmStart::kPrevious, WarmStart::kAdvected};
  constexpr PreconditionerKind kPre[] = {PreconditionerKind::kFourier, PreconditionerKind::kJacobi,
                                         PreconditionerKind::kIdentity,
                                         PreconditionerKind::kTwoLevel};
  EXPECT_EQ(o.iterations, d.iterations);
  ASSERT_GE(o.warm_start, 0);
  ASSERT_LE(o.warm_start, 2);
  EXPECT_EQ(kWarm[o.warm_start], d.warm_start);
  ASSERT_GE(o.preconditioner, 0);
  ASSERT_LE(o.preconditioner, 3);
  EXPECT_EQ(kPre[o.preconditioner], d.preconditioner);
  EXPECT_EQ(o.threads, d.threads);
  EXPECT_EQ(o.fft_measure, d.fourier.planning.measure ? 1 : 0);
  EXPECT_EQ(o.fft_wisdom, nullptr);
  EXPECT_TRUE(d.fourier.planning.wisdom_file.empty());
  EXPECT_EQ(o.outlier_sigma, d.outlier_sigma);
  EXPECT_EQ(o.max_slope_rad, d.max_slope_rad);
  EXPECT_EQ(o.residual_period, d.residual_period);
  EXPECT_EQ(o.coarse_spacing, d.coarse_spacing);
  EXPECT_EQ(o.n_coarse_layer_spacings, 0);
  EXPECT_EQ(o.coarse_layer_spacings, nullptr);
  EXPECT_TRUE(d.coarse_layer_spacings.empty());
  EXPECT_EQ(o.start_iterations, d.start_iterations);
  EXPECT_EQ(o.start_preconditioner, -1);  // -1: the same as preconditioner
  EXPECT_FALSE(d.start_preconditioner.has_value());
  tomo_rtc_default_options(nullptr);  // no-op
}

// The version-1 struct sizes, up to the end of their last fields: the smallest the library
// accepts (sizeof may add padding past them).
constexpr std::size_t kOptionsFirst = offsetof(tomo_rtc_options, fft_wisdom) + sizeof(char*);
constexpr std::size_t kStatusFirst = offsetof(tomo_frame_status, model_updated) + sizeof(int);

std::string served(std::size_t first, std::size_t own) {
  return first == own ? std::to_string(own) : std::to_string(first) + " to " + std::to_string(own);
}

TEST(CApi, VersionAndStructSizes) {
  // This file tests the interface of version 5 field by field (version 1's fields from
  // kOptionsFirst and kStatusFirst down, the appended ones of versions 2 to 5, and the checks
  // below): a library or header of another version fails here until its tests are written.
  // The library reports the version of the header it was built with.
  EXPECT_EQ(TOMO_API_VERSION, 5);
  EXPECT_EQ(tomo_api_version(), 5);
  tomo_rtc_options o;
  std::memset(&o, 0x7f, sizeof o);
  EXPECT_EQ(tomo_rtc_default_options(&o), TOMO_OK);
  EXPECT_EQ(o.struct_size, sizeof o);
  EXPECT_EQ(o.outlier_sigma, ReconstructorOptions{}.outlier_sigma);
  EXPECT_EQ(o.max_slope_rad, 0.0);
  EXPECT_EQ(o.residual_period, ReconstructorOptions{}.residual_period);
  // A version-2 caller's options (up to max_slope_rad): residual_period is neither written
  // nor read.
  constexpr std::size_t kOptionsV2 = offsetof(tomo_rtc_options, max_slope_rad) + sizeof(double);
  tomo_rtc_options v2;
  std::memset(&v2, 0xff, sizeof v2);  // residual_period -1, refused if read
  ASSERT_EQ(tomo_rtc_default_options_sized(&v2, kOptionsV2), TOMO_OK);
  EXPECT_EQ(v2.residual_period, -1);
  {
    Handle old("small", &v2);
    ASSERT_NE(old.rtc, nullptr);
  }
  // A version-4 caller's options (up to residual_period): the version-5 fields are neither
  // written nor read (coarse_spacing -1 and start_preconditioner -1 ... -1 would be refused
  // or change the start frames).
  constexpr std::size_t kOptionsV4 = offsetof(tomo_rtc_options, residual_period) + sizeof(int);
  tomo_rtc_options v4;
  std::memset(&v4, 0xff, sizeof v4);
  ASSERT_EQ(tomo_rtc_default_options_sized(&v4, kOptionsV4), TOMO_OK);
  EXPECT_EQ(v4.residual_period, ReconstructorOptions{}.residual_period);
  EXPECT_EQ(v4.coarse_spacing, -1);
  EXPECT_EQ(v4.start_iterations, -1);
  {
    Handle old("small", &v4);
    ASSERT_NE(old.rtc, nullptr);
    const std::vector<float> f = synthetic_frame(tomo_rtc_n_slopes(old.rtc), 0);
    tomo_frame_status s4;
    tomo_frame_status_init(&s4);
    ASSERT_EQ(tomo_rtc_reconstruct(old.rtc, f.data(), f.size(), &s4), TOMO_OK);
    EXPECT_EQ(s4.iterations, ReconstructorOptions{}.iterations);  // no start iterations
  }
  // A version-1 caller's options (struct_size kOptionsFirst): the version-2 fields are
  // neither written nor read (the defaults apply: outliers are rejected).
  tomo_rtc_options v1;
  std::memset(&v1, 0xff, sizeof v1);  // NaN and -1 in the later fields, refused if read
  ASSERT_EQ(tomo_rtc_default_options_sized(&v1, kOptionsFirst), TOMO_OK);
  unsigned char tail[sizeof v1];
  std::memcpy(tail, &v1, sizeof v1);
  for (std::size_t i = kOptionsFirst; i < sizeof tail; ++i) EXPECT_EQ(tail[i], 0xff) << i;
  {
    Handle old("small", &v1);
    ASSERT_NE(old.rtc, nullptr);
  }
  tomo_frame_status st;
  std::memset(&st, 0x7f, sizeof st);
  EXPECT_EQ(tomo_frame_status_init(&st), TOMO_OK);
  EXPECT_EQ(st.struct_size, sizeof st);
  EXPECT_EQ(st.frame, 0u);
  EXPECT_EQ(st.iterations, 0);
  EXPECT_EQ(st.model_updated, 0);
  EXPECT_EQ(st.outlier_subapertures, 0);
  EXPECT_EQ(st.held, 0);
  EXPECT_EQ(st.start_frame, 0);
  EXPECT_EQ(tomo_frame_status_init(nullptr), TOMO_OK);  // no-op
  EXPECT_EQ(tomo_rtc_default_options(nullptr), TOMO_OK);

  // Options whose struct_size was left at 0, is smaller than version 1's or larger than the
  // library's own (a newer header) are refused, naming the size.
  const std::string options_range = served(kOptionsFirst, sizeof(tomo_rtc_options));
  for (const std::size_t bad : {std::size_t(0), kOptionsFirst - 8, sizeof o + 8}) {
    tomo_rtc_options b;
    tomo_rtc_default_options(&b);
    b.struct_size = bad;
    tomo_rtc* out = nullptr;
    EXPECT_EQ(tomo_rtc_create_from_file("small", nullptr, 0, &b, &out), TOMO_ERR_ARGUMENT);
    EXPECT_TRUE(Contains(tomo_last_create_error(), "options->struct_size: got " +
                                                       std::to_string(bad) + ", expected " +
                                                       options_range));
    EXPECT_EQ(out, nullptr);
  }
  // The init functions refuse such sizes too, writing nothing.
  tomo_rtc_options before = o, after = o;
  EXPECT_EQ(tomo_rtc_default_options_sized(&after, sizeof o + 8), TOMO_ERR_ARGUMENT);
  EXPECT_TRUE(
      Contains(tomo_last_create_error(), "struct_size: got " + std::to_string(sizeof o + 8)));
  EXPECT_EQ(std::memcmp(&before, &after, sizeof o), 0);
  tomo_frame_status st_before = st, st_after = st;
  EXPECT_EQ(tomo_frame_status_init_sized(&st_after, kStatusFirst - 4), TOMO_ERR_ARGUMENT);
  EXPECT_EQ(std::memcmp(&st_before, &st_after, sizeof st), 0);

  // A status whose struct_size the library cannot serve is refused before the frame is used;
  // a good one keeps its struct_size through the call.
  Handle h("small");
  ASSERT_NE(h.rtc, nullptr);
  const std::vector<float> frame = synthetic_frame(tomo_rtc_n_slopes(h.rtc), 0);
  const std::string status_range = served(kStatusFirst, sizeof st);
  for (const std::size_t bad : {std::size_t(0), kStatusFirst - 4, sizeof st + 8}) {
    st.struct_size = bad;
    EXPECT_EQ(tomo_rtc_reconstruct(h.rtc, frame.data(), frame.size(), &st), TOMO_ERR_ARGUMENT);
    EXPECT_TRUE(Contains(tomo_rtc_last_error(h.rtc),
                         "tomo_rtc_reconstruct: status->struct_size: got " + std::to_string(bad) +
                             ", expected " + status_range));
  }
  st.struct_size = sizeof st;
  ASSERT_EQ(tomo_rtc_reconstruct(h.rtc, frame.data(), frame.size(), &st), TOMO_OK);
  EXPECT_EQ(st.struct_size, sizeof st);
  EXPECT_EQ(st.frame, 0u);  // the refused calls consumed no frame
  EXPECT_EQ(st.iterations, ReconstructorOptions{}.iterations);

  // A caller whose struct ends at the last version-1 field (a struct_size below sizeof, as an
  // older header's would be): nothing past struct_size is written, by the init or the frame.
  tomo_frame_status small;
  std::memset(&small, 0xAB, sizeof small);
  ASSERT_EQ(tomo_frame_status_init_sized(&small, kStatusFirst), TOMO_OK);
  ASSERT_EQ(tomo_rtc_reconstruct(h.rtc, frame.data(), frame.size(), &small), TOMO_OK);
  EXPECT_EQ(small.struct_size, kStatusFirst);
  EXPECT_EQ(small.frame, 1u);
  unsigned char bytes[sizeof small];
  std::memcpy(bytes, &small, sizeof small);
  for (std::size_t i = kStatusFirst; i < sizeof bytes; ++i) EXPECT_EQ(bytes[i], 0xAB) << i;
}

TEST(CApi, SizesAreThoseOfTheGeometry) {
  const SystemGeometry g = load_config("small");
  Handle h("small");
  ASSERT_NE(h.rtc, nullptr);
  EXPECT_EQ(tomo_rtc_n_slopes(h.rtc), std::size_t(g.n_slopes()));
  EXPECT_EQ(tomo_rtc_n_unknowns(h.rtc), std::size_t(g.n_unknowns()));
  EXPECT_EQ(tomo_rtc_n_layers(h.rtc), g.n_layers());
  EXPECT_EQ(tomo_rtc_n_wfs(h.rtc), g.n_wfs());
  EXPECT_EQ(tomo_rtc_n_science(h.rtc), int(g.science().size()));
  const Grid nodes = g.wfs()[0].nodes(g.oversampling());
  EXPECT_EQ(tomo_rtc_science_size(h.rtc), std::size_t(nodes.size()));
  int nx = 0, ny = 0;
  double x0 = 0, y0 = 0, dx = 0;
  ASSERT_EQ(tomo_rtc_science_grid(h.rtc, &nx, &ny, &x0, &y0, &dx), TOMO_OK);
  EXPECT_EQ(nx, nodes.nx);
  EXPECT_EQ(ny, nodes.ny);
  EXPECT_EQ(x0, nodes.x0);
  EXPECT_EQ(y0, nodes.y0);
  EXPECT_EQ(dx, nodes.dx);
  for (int w = 0; w < g.n_wfs(); ++w) {
    int nv = -1;
    std::size_t first = 0;
    ASSERT_EQ(tomo_rtc_wfs_layout(h.rtc, w, &nv, &first), TOMO_OK);
    EXPECT_EQ(nv, g.wfs()[w].n_valid());
    EXPECT_EQ(first, std::size_t(g.wfs_slope_offset(w)));
  }
  EXPECT_EQ(tomo_rtc_wfs_layout(h.rtc, g.n_wfs(), nullptr, nullptr), TOMO_ERR_ARGUMENT);
  EXPECT_TRUE(Contains(tomo_rtc_last_error(h.rtc), "wfs: got 3, expected 0 <= wfs < 3"));
  // Zero before the first frame.
  for (float v : science(h.rtc, 0)) EXPECT_EQ(v, 0.0f);
}

TEST(CApi, CreateChecksItsArguments) {
  tomo_rtc* out = reinterpret_cast<tomo_rtc*>(&out);  // not NULL: must be reset on failure
  EXPECT_EQ(tomo_rtc_create_from_file("small", nullptr, 0, nullptr, nullptr), TOMO_ERR_ARGUMENT);
  EXPECT_TRUE(Contains(tomo_last_create_error(), "tomo_rtc_create_from_file: out: got NULL"));

  EXPECT_EQ(tomo_rtc_create_from_file(nullptr, nullptr, 0, nullptr, &out), TOMO_ERR_ARGUMENT);
  EXPECT_EQ(out, nullptr);
  EXPECT_TRUE(Contains(tomo_last_create_error(), "config_path_or_preset: got NULL"));
  EXPECT_EQ(tomo_rtc_create_from_string(nullptr, nullptr, 0, nullptr, &out), TOMO_ERR_ARGUMENT);
  EXPECT_TRUE(Contains(tomo_last_create_error(), "tomo_rtc_create_from_string: yaml: got NULL"));

  EXPECT_EQ(tomo_rtc_create_from_file("small", nullptr, -1, nullptr, &out), TOMO_ERR_ARGUMENT);
  EXPECT_TRUE(Contains(tomo_last_create_error(), "n_overrides: got -1, expected 0 to 100000"));
  EXPECT_EQ(tomo_rtc_create_from_file("small", nullptr, 2, nullptr, &out), TOMO_ERR_ARGUMENT);
  EXPECT_TRUE(Contains(tomo_last_create_error(), "overrides: got NULL"));
  const char* overrides[] = {"frame_rate_hz=200", nullptr};
  EXPECT_EQ(tomo_rtc_create_from_file("small", overrides, 2, nullptr, &out), TOMO_ERR_ARGUMENT);
  EXPECT_TRUE(Contains(tomo_last_create_error(), "overrides[1]: got NULL"));
  EXPECT_EQ(out, nullptr);

  struct Case {
    void (*set)(tomo_rtc_options&);
    const char* message;
  };
  const Case cases[] = {
      {[](tomo_rtc_options& o) { o.iterations = 0; }, "options->iterations: got 0"},
      {[](tomo_rtc_options& o) { o.warm_start = 3; }, "options->warm_start: got 3, expected 0"},
      {[](tomo_rtc_options& o) { o.warm_start = -1; }, "options->warm_start: got -1"},
      {[](tomo_rtc_options& o) { o.preconditioner = 7; }, "options->preconditioner: got 7"},
      {[](tomo_rtc_options& o) { o.threads = -2; },
       "options->threads: got -2, expected 0 (OpenMP's default) to"},
      // A count the OpenMP runtime would not survive: refused, not a crash.
      {[](tomo_rtc_options& o) { o.threads = INT_MAX; },
       "options->threads: got 2147483647, expected 0 (OpenMP's default) to"},
      {[](tomo_rtc_options& o) { o.fft_measure = 2; }, "options->fft_measure: got 2, expected 0"},
      {[](tomo_rtc_options& o) { o.fft_wisdom = ""; }, "options->fft_wisdom: got an empty path"},
  };
  for (const Case& c : cases) {
    tomo_rtc_options o;
    tomo_rtc_default_options(&o);
    c.set(o);
    EXPECT_EQ(tomo_rtc_create_from_file("small", nullptr, 0, &o, &out), TOMO_ERR_ARGUMENT);
    EXPECT_TRUE(Contains(tomo_last_create_error(), c.message));
    EXPECT_EQ(out, nullptr);
  }
}

TEST(CApi, ConfigurationErrorsNameTheKey) {
  tomo_rtc* out = nullptr;
  // An unknown preset or file.
  EXPECT_EQ(tomo_rtc_create_from_file("no_such_preset", nullptr, 0, nullptr, &out),
            TOMO_ERR_CONFIG);
  EXPECT_TRUE(Contains(tomo_last_create_error(), "'no_such_preset'"));
  EXPECT_TRUE(Contains(tomo_last_create_error(), "preset name"));
  // A misspelt key in an override.
  const char* typo[] = {"telescope.diamter_m=3"};
  EXPECT_EQ(tomo_rtc_create_from_file("small", typo, 1, nullptr, &out), TOMO_ERR_CONFIG);
  EXPECT_TRUE(Contains(tomo_last_create_error(), "telescope.diamter_m"));
  EXPECT_TRUE(Contains(tomo_last_create_error(), "unknown key"));
  // A value out of range.
  const char* negative[] = {"frame_rate_hz=-5"};
  EXPECT_EQ(tomo_rtc_create_from_file("small", negative, 1, nullptr, &out), TOMO_ERR_CONFIG);
  EXPECT_TRUE(Contains(tomo_last_create_error(), "'frame_rate_hz': got '-5'"));
  // A finite extreme is a configuration error at its key, not an internal one later.
  const char* tiny_r0[] = {"atmosphere.r0_m=1e-300"};
  EXPECT_EQ(tomo_rtc_create_from_file("small", tiny_r0, 1, nullptr, &out), TOMO_ERR_CONFIG);
  EXPECT_NE(std::string(tomo_last_create_error()).find("atmosphere.r0_m"), std::string::npos)
      << tomo_last_create_error();
  // A misspelt key in the YAML text itself.
  std::string yaml = test::kSmallYaml;
  yaml.replace(yaml.find("outer_scale_m"), std::strlen("outer_scale_m"), "outer_scal_m");
  EXPECT_EQ(tomo_rtc_create_from_string(yaml.c_str(), nullptr, 0, nullptr, &out), TOMO_ERR_CONFIG);
  EXPECT_TRUE(Contains(tomo_last_create_error(),
                       "tomo_rtc_create_from_string: configuration error at "
                       "'atmosphere.outer_scal_m'"));
  // Not YAML at all.
  EXPECT_EQ(tomo_rtc_create_from_string("{ [", nullptr, 0, nullptr, &out), TOMO_ERR_CONFIG);
  EXPECT_TRUE(Contains(tomo_last_create_error(), "valid YAML"));
  EXPECT_EQ(out, nullptr);
  // The message is per thread: another thread's failure does not overwrite this one.
  const std::string mine = tomo_last_create_error();
  std::thread([] {
    tomo_rtc* o = nullptr;
    EXPECT_EQ(tomo_rtc_create_from_file("other_missing", nullptr, 0, nullptr, &o), TOMO_ERR_CONFIG);
  }).join();
  EXPECT_EQ(mine, tomo_last_create_error());
  // An override on a string configuration works.
  const char* rate[] = {"frame_rate_hz=200"};
  ASSERT_EQ(tomo_rtc_create_from_string(test::kSmallYaml, rate, 1, nullptr, &out), TOMO_OK)
      << tomo_last_create_error();
  tomo_rtc_destroy(out);
}

TEST(CApi, EveryCallChecksItsArguments) {
  // A NULL handle: an argument error, the message in tomo_last_create_error.
  float f[4] = {};
  double d[4] = {1, 1, 1, 1};
  EXPECT_EQ(tomo_rtc_reconstruct(nullptr, f, 4, nullptr), TOMO_ERR_ARGUMENT);
  EXPECT_TRUE(Contains(tomo_last_create_error(), "tomo_rtc_reconstruct: rtc: got NULL"));
  EXPECT_EQ(tomo_rtc_science(nullptr, 0, f, 4), TOMO_ERR_ARGUMENT);
  EXPECT_EQ(tomo_rtc_layers(nullptr, f, 4), TOMO_ERR_ARGUMENT);
  EXPECT_EQ(tomo_rtc_flag_subaperture(nullptr, 0, 0), TOMO_ERR_ARGUMENT);
  EXPECT_EQ(tomo_rtc_flag_wfs(nullptr, 0), TOMO_ERR_ARGUMENT);
  EXPECT_EQ(tomo_rtc_update_wind(nullptr, d, d, 2), TOMO_ERR_ARGUMENT);
  EXPECT_EQ(tomo_rtc_update_profile(nullptr, d, 2), TOMO_ERR_ARGUMENT);
  EXPECT_EQ(tomo_rtc_update_noise(nullptr, d, 3), TOMO_ERR_ARGUMENT);
  EXPECT_TRUE(Contains(tomo_last_create_error(), "tomo_rtc_update_noise: rtc: got NULL"));
  EXPECT_EQ(tomo_rtc_wind(nullptr, d, d, 2), TOMO_ERR_ARGUMENT);
  EXPECT_EQ(tomo_rtc_wfs_layout(nullptr, 0, nullptr, nullptr), TOMO_ERR_ARGUMENT);
  EXPECT_EQ(tomo_rtc_science_grid(nullptr, nullptr, nullptr, nullptr, nullptr, nullptr),
            TOMO_ERR_ARGUMENT);
  EXPECT_EQ(tomo_rtc_n_slopes(nullptr), 0u);
  EXPECT_EQ(tomo_rtc_n_unknowns(nullptr), 0u);
  EXPECT_EQ(tomo_rtc_science_size(nullptr), 0u);
  EXPECT_EQ(tomo_rtc_n_science(nullptr), 0);
  EXPECT_EQ(tomo_rtc_n_layers(nullptr), 0);
  EXPECT_EQ(tomo_rtc_n_wfs(nullptr), 0);
  EXPECT_TRUE(Contains(tomo_rtc_last_error(nullptr), "rtc: got NULL"));
  tomo_rtc_destroy(nullptr);

  Handle h("small");
  ASSERT_NE(h.rtc, nullptr);
  tomo_rtc* r = h.rtc;
  EXPECT_STREQ(tomo_rtc_last_error(r), "");
  const std::size_t ns = tomo_rtc_n_slopes(r);
  const std::string n_slopes = std::to_string(ns);
  std::vector<float> frame = synthetic_frame(ns, 0);

  EXPECT_EQ(tomo_rtc_reconstruct(r, nullptr, ns, nullptr), TOMO_ERR_ARGUMENT);
  EXPECT_TRUE(Contains(tomo_rtc_last_error(r), "tomo_rtc_reconstruct: slopes: got NULL"));
  EXPECT_EQ(tomo_rtc_reconstruct(r, frame.data(), ns - 1, nullptr), TOMO_ERR_SIZE);
  EXPECT_TRUE(Contains(tomo_rtc_last_error(r),
                       "n_slopes: got " + std::to_string(ns - 1) + ", expected " + n_slopes));
  EXPECT_EQ(tomo_rtc_reconstruct(r, frame.data(), ns + 1, nullptr), TOMO_ERR_SIZE);

  const std::size_t nn = tomo_rtc_science_size(r);
  std::vector<float> out(tomo_rtc_n_unknowns(r));
  EXPECT_EQ(tomo_rtc_science(r, 1, out.data(), nn), TOMO_ERR_ARGUMENT);
  EXPECT_TRUE(Contains(tomo_rtc_last_error(r), "k: got 1, expected 0 <= k < 1"));
  EXPECT_EQ(tomo_rtc_science(r, -1, out.data(), nn), TOMO_ERR_ARGUMENT);
  EXPECT_EQ(tomo_rtc_science(r, 0, out.data(), nn + 1), TOMO_ERR_SIZE);
  EXPECT_TRUE(Contains(tomo_rtc_last_error(r), "n: got " + std::to_string(nn + 1)));
  EXPECT_EQ(tomo_rtc_science(r, 0, nullptr, nn), TOMO_ERR_ARGUMENT);
  EXPECT_TRUE(Contains(tomo_rtc_last_error(r), "out: got NULL"));
  EXPECT_EQ(tomo_rtc_layers(r, out.data(), out.size() - 1), TOMO_ERR_SIZE);
  EXPECT_TRUE(Contains(tomo_rtc_last_error(r), "tomo_rtc_layers: n: got"));
  EXPECT_EQ(tomo_rtc_layers(r, nullptr, out.size()), TOMO_ERR_ARGUMENT);

  int nv = 0;
  ASSERT_EQ(tomo_rtc_wfs_layout(r, 1, &nv, nullptr), TOMO_OK);
  EXPECT_EQ(tomo_rtc_flag_subaperture(r, 3, 0), TOMO_ERR_ARGUMENT);
  EXPECT_TRUE(Contains(tomo_rtc_last_error(r), "wfs: got 3, expected 0 <= wfs < 3"));
  EXPECT_EQ(tomo_rtc_flag_subaperture(r, 1, nv), TOMO_ERR_ARGUMENT);
  EXPECT_TRUE(Contains(tomo_rtc_last_error(r), "subap: got " + std::to_string(nv) +
                                                   ", expected 0 <= subap < " + std::to_string(nv) +
                                                   " (valid subapertures of WFS 1)"));
  EXPECT_EQ(tomo_rtc_flag_subaperture(r, 0, -1), TOMO_ERR_ARGUMENT);
  EXPECT_EQ(tomo_rtc_flag_wfs(r, -1), TOMO_ERR_ARGUMENT);
  EXPECT_TRUE(Contains(tomo_rtc_last_error(r), "tomo_rtc_flag_wfs: wfs: got -1"));

  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double wx[2] = {1.0, nan}, wy[2] = {0.0, 0.0};
  EXPECT_EQ(tomo_rtc_update_wind(r, wx, wy, 3), TOMO_ERR_SIZE);
  EXPECT_TRUE(Contains(tomo_rtc_last_error(r), "n_layers: got 3, expected 2"));
  EXPECT_EQ(tomo_rtc_update_wind(r, nullptr, wy, 2), TOMO_ERR_ARGUMENT);
  EXPECT_TRUE(Contains(tomo_rtc_last_error(r), "wind_x_ms: got NULL"));
  EXPECT_EQ(tomo_rtc_update_wind(r, wx, nullptr, 2), TOMO_ERR_ARGUMENT);
  EXPECT_TRUE(Contains(tomo_rtc_last_error(r), "wind_y_ms: got NULL"));
  EXPECT_EQ(tomo_rtc_update_wind(r, wx, wy, 2), TOMO_ERR_ARGUMENT);
  EXPECT_TRUE(Contains(tomo_rtc_last_error(r), "wind_x_ms[1]: got nan"));
  const double fractions[2] = {0.7, -0.3};
  EXPECT_EQ(tomo_rtc_update_profile(r, fractions, 1), TOMO_ERR_SIZE);
  EXPECT_EQ(tomo_rtc_update_profile(r, nullptr, 2), TOMO_ERR_ARGUMENT);
  EXPECT_EQ(tomo_rtc_update_profile(r, fractions, 2), TOMO_ERR_ARGUMENT);
  EXPECT_TRUE(Contains(tomo_rtc_last_error(r), "cn2_fractions[1]: got -0.3, expected"));
  const double sigma[3] = {1e-7, 0.0, 1e-7};
  EXPECT_EQ(tomo_rtc_update_noise(r, sigma, 2), TOMO_ERR_SIZE);
  EXPECT_TRUE(Contains(tomo_rtc_last_error(r), "n_wfs: got 2, expected 3"));
  EXPECT_EQ(tomo_rtc_update_noise(r, sigma, 3), TOMO_ERR_ARGUMENT);
  EXPECT_TRUE(Contains(tomo_rtc_last_error(r), "sigma_rad[1]: got 0"));
  double gx[2], gy[2];
  EXPECT_EQ(tomo_rtc_wind(r, gx, gy, 1), TOMO_ERR_SIZE);
  EXPECT_EQ(tomo_rtc_wind(r, gx, nullptr, 2), TOMO_ERR_ARGUMENT);

  // None of the failures changed anything: the first frame is frame 0, with no update.
  tomo_frame_status st;
  tomo_frame_status_init(&st);
  ASSERT_EQ(tomo_rtc_reconstruct(r, frame.data(), ns, &st), TOMO_OK);
  EXPECT_EQ(st.frame, 0u);
  EXPECT_EQ(st.model_updated, 0);
  EXPECT_EQ(st.flagged_subapertures, 0);
  // Successful calls leave the last message in place.
  EXPECT_TRUE(Contains(tomo_rtc_last_error(r), "tomo_rtc_wind: wind_y_ms: got NULL"));
}

TEST(CApi, ErrorNames) {
  EXPECT_STREQ(tomo_error_name(TOMO_OK), "TOMO_OK");
  EXPECT_STREQ(tomo_error_name(TOMO_ERR_CONFIG), "TOMO_ERR_CONFIG");
  EXPECT_STREQ(tomo_error_name(TOMO_ERR_SIZE), "TOMO_ERR_SIZE");
  EXPECT_STREQ(tomo_error_name(TOMO_ERR_INTERNAL), "TOMO_ERR_INTERNAL");
  EXPECT_STREQ(tomo_error_name(99), "unknown");
  for (PcgStatus s : {PcgStatus::kConverged, PcgStatus::kIterationLimit, PcgStatus::kBreakdown,
                      PcgStatus::kNonFinite})
    EXPECT_STREQ(tomo_solver_status_name(int(s)), to_string(s));
}

// options.fft_wisdom: the first handle measures its plans into the file, a second one plans
// from it and reconstructs the same bits; a file that is not float wisdom is refused.
TEST(CApi, WisdomFileGivesTheSameReconstruction) {
  const std::string file = ::testing::TempDir() + "tomo_c_api_wisdom";
  std::filesystem::remove(file);
  tomo_rtc_options o;
  tomo_rtc_default_options(&o);
  o.threads = 2;
  o.fft_wisdom = file.c_str();
  std::vector<std::vector<float>> outs;
  for (int handle = 0; handle < 2; ++handle) {
    Handle h("small", &o);
    ASSERT_NE(h.rtc, nullptr);
    EXPECT_GT(std::filesystem::file_size(file), 100u);  // measured plans, not just a header
    const std::size_t ns = tomo_rtc_n_slopes(h.rtc);
    for (int k = 0; k < 4; ++k) {
      const std::vector<float> frame = synthetic_frame(ns, k);
      ASSERT_EQ(tomo_rtc_reconstruct(h.rtc, frame.data(), ns, nullptr), TOMO_OK);
    }
    outs.push_back(layers(h.rtc));
  }
  EXPECT_TRUE(same_bits(outs[0], outs[1]));

  std::ofstream(file) << "(not wisdom)\n";
  tomo_rtc* out = nullptr;
  EXPECT_EQ(tomo_rtc_create_from_file("small", nullptr, 0, &o, &out), TOMO_ERR_ARGUMENT);
  EXPECT_TRUE(Contains(tomo_last_create_error(), "options->fft_wisdom: FFT wisdom file '" + file +
                                                     "': not FFTW wisdom for "
                                                     "float precision from this FFTW"))
      << tomo_last_create_error();
  EXPECT_TRUE(Contains(tomo_last_create_error(), "it begins '(not wisdom)'"));
  EXPECT_EQ(out, nullptr);
  std::filesystem::remove(file);
}

// The C handle and a Reconstructor<float> built from the same geometry and options, given the
// same frames, flags (NaN slopes included) and updates, agree bit for bit.
TEST(CApi, BitIdenticalToReconstructorFloat) {
  const SystemGeometry g = load_config("small");
  struct Combo {
    int warm, pre, period;  // period: residual_period (carried first residuals, warm 1)
  };
  for (const Combo c :
       {Combo{2, 0, 64}, Combo{1, 1, 3}, Combo{1, 0, 1}, Combo{1, 0, 64}, Combo{0, 2, 64}}) {
    tomo_rtc_options co;
    tomo_rtc_default_options(&co);
    co.warm_start = c.warm;
    co.preconditioner = c.pre;
    co.residual_period = c.period;
    co.iterations = 3;
    co.threads = 2;
    ReconstructorOptions ro;
    ro.warm_start =
        std::array{WarmStart::kNone, WarmStart::kPrevious, WarmStart::kAdvected}[c.warm];
    ro.preconditioner = std::array{PreconditionerKind::kFourier, PreconditionerKind::kJacobi,
                                   PreconditionerKind::kIdentity}[c.pre];
    ro.iterations = 3;
    ro.threads = 2;
    ro.residual_period = c.period;
    Handle h("small", &co);
    ASSERT_NE(h.rtc, nullptr);
    Reconstructor<float> ref(g, ro);
    const std::size_t ns = tomo_rtc_n_slopes(h.rtc);
    for (int k = 0; k < 12; ++k) {
      std::vector<float> frame = synthetic_frame(ns, k);
      if (k % 4 == 1) frame[std::size_t(k)] = std::numeric_limits<float>::quiet_NaN();
      if (k == 5) {
        ASSERT_EQ(tomo_rtc_flag_wfs(h.rtc, 2), TOMO_OK);
        EXPECT_TRUE(ref.flag_wfs(2));
      }
      if (k == 6) {
        ASSERT_EQ(tomo_rtc_flag_subaperture(h.rtc, 1, 3), TOMO_OK);
        EXPECT_TRUE(ref.flag_subaperture(1, 3));
      }
      if (k == 7) {
        const double wx[2] = {2.0, -4.0}, wy[2] = {1.0, -3.0};
        ASSERT_EQ(tomo_rtc_update_wind(h.rtc, wx, wy, 2), TOMO_OK) << tomo_rtc_last_error(h.rtc);
        ref.update_wind({2.0, -4.0}, {1.0, -3.0});
      }
      if (k == 9) {
        const double f[2] = {0.5, 0.5}, s[3] = {2e-7, 1e-7, 3e-7};
        ASSERT_EQ(tomo_rtc_update_profile(h.rtc, f, 2), TOMO_OK);
        ASSERT_EQ(tomo_rtc_update_noise(h.rtc, s, 3), TOMO_OK);
        ref.update_profile({0.5, 0.5});
        ref.update_noise({2e-7, 1e-7, 3e-7});
      }
      tomo_frame_status cs;
      tomo_frame_status_init(&cs);
      ASSERT_EQ(tomo_rtc_reconstruct(h.rtc, frame.data(), ns, &cs), TOMO_OK);
      const FrameStatus rs = ref.reconstruct(Eigen::Map<const Vec<float>>(frame.data(), Index(ns)));
      EXPECT_EQ(cs.frame, rs.frame);
      EXPECT_EQ(cs.solver, int(rs.solver));
      EXPECT_EQ(cs.iterations, rs.iterations);
      EXPECT_EQ(cs.offsets_used, rs.offsets_used);
      EXPECT_EQ(cs.nonfinite_subapertures, rs.nonfinite_subapertures);
      EXPECT_EQ(cs.flagged_subapertures, rs.flagged_subapertures);
      EXPECT_EQ(cs.flagged_wfs, rs.flagged_wfs);
      EXPECT_EQ(cs.model_updated, rs.model_updated ? 1 : 0);
      ASSERT_TRUE(same_bits(layers(h.rtc), as_vector(ref.layers())))
          << "frame " << k << " warm " << c.warm << " pre " << c.pre;
      ASSERT_TRUE(same_bits(science(h.rtc, 0), as_vector(ref.science(0)))) << "frame " << k;
    }
  }
}

// fd-coarse, its per-layer spacings and the start frames (version 5) give, through the C
// interface, what Reconstructor<float> gives with the same options, bit for bit, through a
// wind update (which rebuilds both preconditioners); the status says which frames started.
TEST(CApi, TwoLevelAndStartFramesBitIdenticalToReconstructorFloat) {
  const SystemGeometry g = load_config("small");
  ASSERT_EQ(g.n_layers(), 2);
  const int spacings[2] = {2, 3};
  struct Combo {
    int pre, start_iterations, start_pre;
    bool per_layer;
  };
  for (const Combo c : {Combo{3, 0, -1, false}, Combo{3, 0, -1, true}, Combo{0, 6, 3, false},
                        Combo{0, 5, -1, false}}) {
    tomo_rtc_options co;
    tomo_rtc_default_options(&co);
    co.preconditioner = c.pre;
    co.iterations = 2;
    co.threads = 2;
    co.coarse_spacing = 3;
    co.start_iterations = c.start_iterations;
    co.start_preconditioner = c.start_pre;
    if (c.per_layer) {
      co.coarse_layer_spacings = spacings;
      co.n_coarse_layer_spacings = 2;
    }
    constexpr PreconditionerKind kPre[] = {PreconditionerKind::kFourier,
                                           PreconditionerKind::kJacobi,
                                           PreconditionerKind::kIdentity,
                                           PreconditionerKind::kTwoLevel};
    ReconstructorOptions ro;
    ro.preconditioner = kPre[c.pre];
    ro.iterations = 2;
    ro.threads = 2;
    ro.coarse_spacing = 3;
    ro.start_iterations = c.start_iterations;
    if (c.start_pre >= 0) ro.start_preconditioner = kPre[c.start_pre];
    if (c.per_layer) ro.coarse_layer_spacings = {2, 3};
    Handle h("small", &co);
    ASSERT_NE(h.rtc, nullptr);
    Reconstructor<float> ref(g, ro);
    const std::size_t ns = tomo_rtc_n_slopes(h.rtc);
    int starts = 0;
    for (int k = 0; k < 8; ++k) {
      const std::vector<float> frame = synthetic_frame(ns, k);
      if (k == 5) {
        const double wx[2] = {2.0, -4.0}, wy[2] = {1.0, -3.0};
        ASSERT_EQ(tomo_rtc_update_wind(h.rtc, wx, wy, 2), TOMO_OK) << tomo_rtc_last_error(h.rtc);
        ref.update_wind({2.0, -4.0}, {1.0, -3.0});
      }
      tomo_frame_status cs;
      tomo_frame_status_init(&cs);
      ASSERT_EQ(tomo_rtc_reconstruct(h.rtc, frame.data(), ns, &cs), TOMO_OK)
          << tomo_rtc_last_error(h.rtc);
      const FrameStatus rs = ref.reconstruct(Eigen::Map<const Vec<float>>(frame.data(), Index(ns)));
      EXPECT_EQ(cs.iterations, rs.iterations) << "frame " << k;
      EXPECT_EQ(cs.start_frame, rs.start_frame ? 1 : 0) << "frame " << k;
      starts += cs.start_frame;
      if (cs.start_frame == 1 && c.start_iterations > 0) {
        EXPECT_EQ(cs.iterations, c.start_iterations);
      }
      ASSERT_TRUE(same_bits(layers(h.rtc), as_vector(ref.layers())))
          << "frame " << k << " pre " << c.pre << " start " << c.start_pre;
    }
    EXPECT_GE(starts, 1);  // the cold first frame at least
  }
  // The per-layer spacings are copied at creation: the caller's array may change after.
  int mine[2] = {2, 2};
  tomo_rtc_options a, b;
  tomo_rtc_default_options(&a);
  a.preconditioner = 3;
  a.coarse_layer_spacings = mine;
  a.n_coarse_layer_spacings = 2;
  b = a;
  Handle ha("small", &a);
  mine[0] = 1000;  // would be another coarse space
  int same[2] = {2, 2};
  b.coarse_layer_spacings = same;
  Handle hb("small", &b);
  const double wx[2] = {3.0, -2.0}, wy[2] = {0.5, 1.0};  // rebuilds from the stored options
  ASSERT_EQ(tomo_rtc_update_wind(ha.rtc, wx, wy, 2), TOMO_OK) << tomo_rtc_last_error(ha.rtc);
  ASSERT_EQ(tomo_rtc_update_wind(hb.rtc, wx, wy, 2), TOMO_OK) << tomo_rtc_last_error(hb.rtc);
  const std::vector<float> f = synthetic_frame(tomo_rtc_n_slopes(ha.rtc), 1);
  ASSERT_EQ(tomo_rtc_reconstruct(ha.rtc, f.data(), f.size(), nullptr), TOMO_OK);
  ASSERT_EQ(tomo_rtc_reconstruct(hb.rtc, f.data(), f.size(), nullptr), TOMO_OK);
  EXPECT_TRUE(same_bits(layers(ha.rtc), layers(hb.rtc)));
}

// The version-5 fields are checked at creation, each refusal naming the field, its value and
// what was expected, and creating nothing.
TEST(CApi, TwoLevelAndStartOptionsAreChecked) {
  const int two[2] = {4, 4}, three[3] = {4, 4, 4}, bad[2] = {4, 1};
  struct Case {
    const char* what;
    void (*set)(tomo_rtc_options&, const int*, const int*, const int*);
    const char* message;
  };
  const Case cases[] = {
      {"preconditioner 4",
       [](tomo_rtc_options& o, const int*, const int*, const int*) { o.preconditioner = 4; },
       "options->preconditioner: got 4, expected 0 (fd), 1 (jacobi), 2 (none) or 3 (fd-coarse)"},
      {"coarse_spacing 1",
       [](tomo_rtc_options& o, const int*, const int*, const int*) { o.coarse_spacing = 1; },
       "options->coarse_spacing: got 1, expected 2 to 1024 fine nodes"},
      {"coarse_spacing 1025",
       [](tomo_rtc_options& o, const int*, const int*, const int*) { o.coarse_spacing = 1025; },
       "options->coarse_spacing: got 1025, expected 2 to 1024"},
      {"a count without an array",
       [](tomo_rtc_options& o, const int*, const int*, const int*) {
         o.n_coarse_layer_spacings = 2;
       },
       "options->n_coarse_layer_spacings: got 2 with coarse_layer_spacings NULL, expected 0 "
       "with NULL or the layer count with an array"},
      {"an array without a count",
       [](tomo_rtc_options& o, const int* t, const int*, const int*) {
         o.coarse_layer_spacings = t;
       },
       "options->n_coarse_layer_spacings: got 0 with coarse_layer_spacings an array"},
      {"a negative count",
       [](tomo_rtc_options& o, const int* t, const int*, const int*) {
         o.coarse_layer_spacings = t;
         o.n_coarse_layer_spacings = -2;
       },
       "options->n_coarse_layer_spacings: got -2"},
      {"three spacings for two layers",
       [](tomo_rtc_options& o, const int*, const int* t3, const int*) {
         o.coarse_layer_spacings = t3;
         o.n_coarse_layer_spacings = 3;
       },
       "options->n_coarse_layer_spacings: got 3, expected 2 (one spacing per reconstruction "
       "layer) or 0"},
      {"a spacing of 1",
       [](tomo_rtc_options& o, const int*, const int*, const int* b) {
         o.coarse_layer_spacings = b;
         o.n_coarse_layer_spacings = 2;
       },
       "options->coarse_layer_spacings[1]: got 1, expected 2 to 1024 fine nodes"},
      {"start_iterations -1",
       [](tomo_rtc_options& o, const int*, const int*, const int*) { o.start_iterations = -1; },
       "options->start_iterations: got -1, expected 0 (the frame's iterations) to 100000"},
      {"start_preconditioner 4",
       [](tomo_rtc_options& o, const int*, const int*, const int*) { o.start_preconditioner = 4; },
       "options->start_preconditioner: got 4, expected -1 (the same as preconditioner), 0 (fd), "
       "1 (jacobi), 2 (none) or 3 (fd-coarse)"},
      {"start_preconditioner -2",
       [](tomo_rtc_options& o, const int*, const int*, const int*) { o.start_preconditioner = -2; },
       "options->start_preconditioner: got -2"},
  };
  for (const Case& c : cases) {
    tomo_rtc_options o;
    tomo_rtc_default_options(&o);
    o.preconditioner = 3;
    c.set(o, two, three, bad);
    tomo_rtc* out = nullptr;
    EXPECT_EQ(tomo_rtc_create_from_file("small", nullptr, 0, &o, &out), TOMO_ERR_ARGUMENT)
        << c.what;
    EXPECT_TRUE(Contains(tomo_last_create_error(), c.message)) << c.what;
    EXPECT_TRUE(Contains(tomo_last_create_error(), "tomo_rtc_create_from_file: ")) << c.what;
    EXPECT_EQ(out, nullptr) << c.what;
  }
  // The right count is accepted, with the kinds that ignore the spacings too.
  for (const int pre : {0, 3}) {
    tomo_rtc_options o;
    tomo_rtc_default_options(&o);
    o.preconditioner = pre;
    o.coarse_layer_spacings = two;
    o.n_coarse_layer_spacings = 2;
    Handle h("small", &o);
    EXPECT_NE(h.rtc, nullptr) << pre;
  }
}

TEST(CApi, NonFiniteSlopesAreRejectedLikeFlaggedOnes) {
  tomo_rtc_options o;
  tomo_rtc_default_options(&o);
  o.threads = 2;
  Handle bad("small", &o), clean("small", &o);
  ASSERT_NE(bad.rtc, nullptr);
  ASSERT_NE(clean.rtc, nullptr);
  const std::size_t ns = tomo_rtc_n_slopes(bad.rtc);
  int nv0 = 0;
  std::size_t first2 = 0;
  ASSERT_EQ(tomo_rtc_wfs_layout(bad.rtc, 0, &nv0, nullptr), TOMO_OK);
  ASSERT_EQ(tomo_rtc_wfs_layout(bad.rtc, 2, nullptr, &first2), TOMO_OK);
  for (int k = 0; k < 8; ++k) {
    const std::vector<float> frame = synthetic_frame(ns, k);
    std::vector<float> poisoned = frame;
    poisoned[2] = std::numeric_limits<float>::quiet_NaN();  // x slope of WFS 0, subap 2
    poisoned[std::size_t(nv0) + 5] = std::numeric_limits<float>::infinity();  // y, subap 5
    poisoned[first2 + 1] = -std::numeric_limits<float>::infinity();           // WFS 2, subap 1
    tomo_frame_status st;
    tomo_frame_status_init(&st);
    ASSERT_EQ(tomo_rtc_reconstruct(bad.rtc, poisoned.data(), ns, &st), TOMO_OK);
    EXPECT_EQ(st.nonfinite_subapertures, 3);
    EXPECT_EQ(st.flagged_subapertures, 0);
    ASSERT_EQ(tomo_rtc_flag_subaperture(clean.rtc, 0, 2), TOMO_OK);
    ASSERT_EQ(tomo_rtc_flag_subaperture(clean.rtc, 0, 5), TOMO_OK);
    ASSERT_EQ(tomo_rtc_flag_subaperture(clean.rtc, 2, 1), TOMO_OK);
    tomo_frame_status cs;
    tomo_frame_status_init(&cs);
    ASSERT_EQ(tomo_rtc_reconstruct(clean.rtc, frame.data(), ns, &cs), TOMO_OK);
    EXPECT_EQ(cs.flagged_subapertures, 3);
    EXPECT_EQ(cs.nonfinite_subapertures, 0);
    const std::vector<float> x = layers(bad.rtc);
    for (float v : x) ASSERT_TRUE(std::isfinite(v));
    for (float v : science(bad.rtc, 0)) ASSERT_TRUE(std::isfinite(v));
    EXPECT_TRUE(same_bits(x, layers(clean.rtc)));
  }
  // An all-NaN frame: every subaperture rejected, the outputs stay finite.
  const std::vector<float> nan(ns, std::numeric_limits<float>::quiet_NaN());
  tomo_frame_status st;
  tomo_frame_status_init(&st);
  ASSERT_EQ(tomo_rtc_reconstruct(bad.rtc, nan.data(), ns, &st), TOMO_OK);
  EXPECT_EQ(std::size_t(st.nonfinite_subapertures), ns / 2);
  for (float v : layers(bad.rtc)) ASSERT_TRUE(std::isfinite(v));
}

TEST(CApi, FlaggedWfsCountsAndLastsOneFrame) {
  Handle h("small");
  ASSERT_NE(h.rtc, nullptr);
  const std::size_t ns = tomo_rtc_n_slopes(h.rtc);
  int nv1 = 0;
  ASSERT_EQ(tomo_rtc_wfs_layout(h.rtc, 1, &nv1, nullptr), TOMO_OK);
  const std::vector<float> frame = synthetic_frame(ns, 0);
  ASSERT_EQ(tomo_rtc_flag_wfs(h.rtc, 1), TOMO_OK);
  ASSERT_EQ(tomo_rtc_flag_subaperture(h.rtc, 0, 0), TOMO_OK);
  tomo_frame_status st;
  tomo_frame_status_init(&st);
  ASSERT_EQ(tomo_rtc_reconstruct(h.rtc, frame.data(), ns, &st), TOMO_OK);
  EXPECT_EQ(st.flagged_wfs, 1);
  EXPECT_EQ(st.flagged_subapertures, nv1 + 1);
  ASSERT_EQ(tomo_rtc_reconstruct(h.rtc, frame.data(), ns, nullptr), TOMO_OK);  // NULL status
  ASSERT_EQ(tomo_rtc_reconstruct(h.rtc, frame.data(), ns, &st), TOMO_OK);
  EXPECT_EQ(st.frame, 2u);
  EXPECT_EQ(st.flagged_wfs, 0);
  EXPECT_EQ(st.flagged_subapertures, 0);
}

TEST(CApi, UpdatesTakeEffectAtTheNextFrame) {
  const SystemGeometry g = load_config("small");
  Handle h("small");
  ASSERT_NE(h.rtc, nullptr);
  const std::size_t ns = tomo_rtc_n_slopes(h.rtc);
  const std::vector<float> frame = synthetic_frame(ns, 1);
  ASSERT_EQ(tomo_rtc_reconstruct(h.rtc, frame.data(), ns, nullptr), TOMO_OK);
  double wx[2], wy[2];
  ASSERT_EQ(tomo_rtc_wind(h.rtc, wx, wy, 2), TOMO_OK);
  EXPECT_EQ(wx[0], g.layers()[0].wind_x_ms);
  EXPECT_EQ(wy[1], g.layers()[1].wind_y_ms);

  const double nx[2] = {1.0, -2.0}, ny[2] = {0.5, 3.0};
  ASSERT_EQ(tomo_rtc_update_wind(h.rtc, nx, ny, 2), TOMO_OK) << tomo_rtc_last_error(h.rtc);
  ASSERT_EQ(tomo_rtc_wind(h.rtc, wx, wy, 2), TOMO_OK);
  EXPECT_EQ(wx[0], g.layers()[0].wind_x_ms);  // not yet
  tomo_frame_status st;
  tomo_frame_status_init(&st);
  ASSERT_EQ(tomo_rtc_reconstruct(h.rtc, frame.data(), ns, &st), TOMO_OK);
  EXPECT_EQ(st.model_updated, 1);
  ASSERT_EQ(tomo_rtc_wind(h.rtc, wx, wy, 2), TOMO_OK);
  EXPECT_EQ(wx[0], 1.0);
  EXPECT_EQ(wy[1], 3.0);
  ASSERT_EQ(tomo_rtc_reconstruct(h.rtc, frame.data(), ns, &st), TOMO_OK);
  EXPECT_EQ(st.model_updated, 0);

  const double f[2] = {0.4, 0.6}, s[3] = {2e-7, 2e-7, 3e-7};
  ASSERT_EQ(tomo_rtc_update_profile(h.rtc, f, 2), TOMO_OK);
  ASSERT_EQ(tomo_rtc_update_noise(h.rtc, s, 3), TOMO_OK);
  ASSERT_EQ(tomo_rtc_reconstruct(h.rtc, frame.data(), ns, &st), TOMO_OK);
  EXPECT_EQ(st.model_updated, 1);

  // A wind whose footprints leave the grids is refused, names why, and changes nothing.
  const double far[2] = {199.0, 0.0}, zero[2] = {0.0, 0.0};  // within the bound
  EXPECT_EQ(tomo_rtc_update_wind(h.rtc, far, zero, 2), TOMO_ERR_ARGUMENT);
  EXPECT_TRUE(Contains(tomo_rtc_last_error(h.rtc), "tomo_rtc_update_wind: "));
  EXPECT_TRUE(Contains(tomo_rtc_last_error(h.rtc), "footprint"));
  ASSERT_EQ(tomo_rtc_reconstruct(h.rtc, frame.data(), ns, &st), TOMO_OK);
  EXPECT_EQ(st.model_updated, 0);
  ASSERT_EQ(tomo_rtc_wind(h.rtc, wx, wy, 2), TOMO_OK);
  EXPECT_EQ(wx[0], 1.0);
}

// Updates from two threads at once are applied one after the other (neither is lost), while
// the real-time thread keeps reconstructing.
TEST(CApi, ConcurrentUpdatesAreAllApplied) {
  tomo_rtc_options o;
  tomo_rtc_default_options(&o);
  o.warm_start = 0;  // cold starts: once the history is refilled, the state is the inputs'
  o.threads = 1;
  Handle h("small", &o);
  ASSERT_NE(h.rtc, nullptr);
  const std::size_t ns = tomo_rtc_n_slopes(h.rtc);
  const double wx[2] = {1.0, -2.0}, wy[2] = {0.5, 3.0}, sigma[3] = {2e-7, 1e-7, 3e-7};
  int wind_failures = 0, noise_failures = 0;
  std::thread wind([&] {
    for (int i = 0; i < 4; ++i) wind_failures += tomo_rtc_update_wind(h.rtc, wx, wy, 2) != 0;
  });
  std::thread noise([&] {
    for (int i = 0; i < 4; ++i) noise_failures += tomo_rtc_update_noise(h.rtc, sigma, 3) != 0;
  });
  for (int k = 0; k < 20; ++k) {
    const std::vector<float> frame = synthetic_frame(ns, k);
    ASSERT_EQ(tomo_rtc_reconstruct(h.rtc, frame.data(), ns, nullptr), TOMO_OK);
  }
  wind.join();
  noise.join();
  EXPECT_EQ(wind_failures, 0);
  EXPECT_EQ(noise_failures, 0);

  // The reference: both changes in the geometry from the start (same grids, as update keeps).
  const SystemGeometry initial = load_config("small");
  GeometryConfig c = initial.config();
  for (int l = 0; l < 2; ++l) {
    c.layers[std::size_t(l)].wind_x_ms = wx[l];
    c.layers[std::size_t(l)].wind_y_ms = wy[l];
  }
  for (int w = 0; w < 3; ++w) c.wfs[std::size_t(w)].noise.sigma_rad = sigma[w];
  const SystemGeometry g(c, initial);
  ReconstructorOptions ro;
  ro.warm_start = WarmStart::kNone;
  ro.threads = 1;
  Reconstructor<float> ref(g, ro);
  // Enough frames to refill the history (offsets {0, 3}): then only the model can differ.
  for (int k = 100; k < 106; ++k) {
    const std::vector<float> frame = synthetic_frame(ns, k);
    ASSERT_EQ(tomo_rtc_reconstruct(h.rtc, frame.data(), ns, nullptr), TOMO_OK);
    ref.reconstruct(Eigen::Map<const Vec<float>>(frame.data(), Index(ns)));
  }
  double gx[2], gy[2];
  ASSERT_EQ(tomo_rtc_wind(h.rtc, gx, gy, 2), TOMO_OK);
  EXPECT_EQ(gx[1], -2.0);
  EXPECT_EQ(gy[1], 3.0);
  EXPECT_TRUE(same_bits(layers(h.rtc), as_vector(ref.layers())));
}

// The real-time calls allocate nothing, their failures (and the messages) included.
TEST(CApi, RealTimeCallsAllocateNothing) {
  tomo_rtc_options o;
  tomo_rtc_default_options(&o);
  o.threads = 2;
  o.outlier_sigma = 0;  // so that the huge frame reaches the solver and fails there
  Handle h("small", &o);
  ASSERT_NE(h.rtc, nullptr);
  tomo_rtc* r = h.rtc;
  const std::size_t ns = tomo_rtc_n_slopes(r), nn = tomo_rtc_science_size(r);
  std::vector<std::vector<float>> frames;
  for (int k = 0; k < 8; ++k) frames.push_back(synthetic_frame(ns, k));
  frames[3][5] = std::numeric_limits<float>::quiet_NaN();
  const std::vector<float> huge(ns, 3e38f);
  std::vector<float> out(tomo_rtc_n_unknowns(r)), sci(nn);
  tomo_frame_status st;
  tomo_frame_status_init(&st);
  for (int k = 0; k < 5; ++k) tomo_rtc_reconstruct(r, frames[std::size_t(k)].data(), ns, &st);
  const std::size_t before = allocation_count();
  int failures = 0;
  for (int k = 0; k < 200; ++k) {
    if (k % 7 == 0) failures += tomo_rtc_flag_subaperture(r, 0, 1) != TOMO_OK;
    if (k % 13 == 0) failures += tomo_rtc_flag_wfs(r, 2) != TOMO_OK;
    failures +=
        tomo_rtc_reconstruct(r, frames[std::size_t(k) % frames.size()].data(), ns, &st) != TOMO_OK;
    failures += tomo_rtc_science(r, 0, sci.data(), nn) != TOMO_OK;
    failures += tomo_rtc_layers(r, out.data(), out.size()) != TOMO_OK;
  }
  // Refused calls and a failing solve, with their messages.
  const int short_frame = tomo_rtc_reconstruct(r, frames[0].data(), ns - 1, &st);
  const int no_frame = tomo_rtc_reconstruct(r, nullptr, ns, &st);
  const int bad_wfs = tomo_rtc_flag_wfs(r, 9);
  const int bad_k = tomo_rtc_science(r, 4, sci.data(), nn);
  const int solver = tomo_rtc_reconstruct(r, huge.data(), ns, &st);
  const char* message = tomo_rtc_last_error(r);
  const std::size_t allocations = allocation_count() - before;
  EXPECT_EQ(allocations, 0u);
  EXPECT_EQ(failures, 0);
  EXPECT_EQ(short_frame, TOMO_ERR_SIZE);
  EXPECT_EQ(no_frame, TOMO_ERR_ARGUMENT);
  EXPECT_EQ(bad_wfs, TOMO_ERR_ARGUMENT);
  EXPECT_EQ(bad_k, TOMO_ERR_ARGUMENT);
  EXPECT_EQ(solver, TOMO_ERR_SOLVER);
  EXPECT_TRUE(Contains(message, "the solver ended in non_finite"));
}

// A frame whose right-hand side overflows float: the solver reports a non-finite value,
// the call returns TOMO_ERR_SOLVER with the status filled, and the solution is kept.
TEST(CApi, SolverFailureKeepsThePreviousSolution) {
  tomo_rtc_options o;
  tomo_rtc_default_options(&o);
  o.outlier_sigma = 0;  // no outlier test: the huge slopes reach the solver
  Handle h("small", &o);
  ASSERT_NE(h.rtc, nullptr);
  const std::size_t ns = tomo_rtc_n_slopes(h.rtc);
  const std::vector<float> frame = synthetic_frame(ns, 3);
  ASSERT_EQ(tomo_rtc_reconstruct(h.rtc, frame.data(), ns, nullptr), TOMO_OK);
  const std::vector<float> before = layers(h.rtc);
  const std::vector<float> huge(ns, 3e38f);
  tomo_frame_status st;
  tomo_frame_status_init(&st);
  EXPECT_EQ(tomo_rtc_reconstruct(h.rtc, huge.data(), ns, &st), TOMO_ERR_SOLVER);
  EXPECT_EQ(st.frame, 1u);
  EXPECT_EQ(st.solver, TOMO_SOLVER_NONFINITE);
  EXPECT_TRUE(Contains(tomo_rtc_last_error(h.rtc), "frame 1: the solver ended in non_finite"));
  EXPECT_TRUE(same_bits(layers(h.rtc), before));
}

// Version 2: finite outliers are counted and left out, a frame of garbage is held (TOMO_OK,
// the solution unchanged), and the options' bounds are checked.
TEST(CApi, OutliersAreCountedAndGarbageIsHeld) {
  Handle h("small");
  ASSERT_NE(h.rtc, nullptr);
  const std::size_t ns = tomo_rtc_n_slopes(h.rtc);
  tomo_frame_status st;
  tomo_frame_status_init(&st);
  std::vector<float> f = synthetic_frame(ns, 0);
  f[3] = 1.0f;
  ASSERT_EQ(tomo_rtc_reconstruct(h.rtc, f.data(), ns, &st), TOMO_OK);
  EXPECT_EQ(st.outlier_subapertures, 1);
  EXPECT_EQ(st.held, 0);
  const std::vector<float> before = layers(h.rtc);
  const std::vector<float> garbage(ns, 1e-2f);
  ASSERT_EQ(tomo_rtc_reconstruct(h.rtc, garbage.data(), ns, &st), TOMO_OK);
  EXPECT_EQ(st.held, 1);
  EXPECT_EQ(st.iterations, 0);
  EXPECT_EQ(st.outlier_subapertures, int(ns / 2));
  EXPECT_TRUE(same_bits(layers(h.rtc), before));
  tomo_rtc_options o;
  tomo_rtc_default_options(&o);
  o.outlier_sigma = -1;
  tomo_rtc* out = nullptr;
  EXPECT_EQ(tomo_rtc_create_from_file("small", nullptr, 0, &o, &out), TOMO_ERR_ARGUMENT);
  EXPECT_TRUE(Contains(tomo_last_create_error(), "options->outlier_sigma: got -1"));
  o.outlier_sigma = 8;
  o.max_slope_rad = std::numeric_limits<double>::infinity();
  EXPECT_EQ(tomo_rtc_create_from_file("small", nullptr, 0, &o, &out), TOMO_ERR_ARGUMENT);
  EXPECT_TRUE(Contains(tomo_last_create_error(), "options->max_slope_rad: got inf"));
  o.max_slope_rad = 0;
  o.residual_period = 64;
  for (int iterations : {0, INT_MIN, INT_MAX, 100'001}) {
    o.iterations = iterations;
    EXPECT_EQ(tomo_rtc_create_from_file("small", nullptr, 0, &o, &out), TOMO_ERR_ARGUMENT);
    EXPECT_TRUE(Contains(tomo_last_create_error(),
                         "options->iterations: got " + std::to_string(iterations)));
  }
  o.iterations = 2;
  for (int period : {0, -1, INT_MIN, INT_MAX, 1'000'001}) {
    o.residual_period = period;
    EXPECT_EQ(tomo_rtc_create_from_file("small", nullptr, 0, &o, &out), TOMO_ERR_ARGUMENT);
    EXPECT_TRUE(Contains(tomo_last_create_error(),
                         "options->residual_period: got " + std::to_string(period)));
  }
  EXPECT_EQ(out, nullptr);
  EXPECT_STREQ(tomo_solver_status_name(TOMO_SOLVER_IMPLAUSIBLE), "implausible");
}

// Every entry point that takes an index or a count, at the limits of its type (INT_MIN,
// INT_MAX, SIZE_MAX, and -1): refused with TOMO_ERR_ARGUMENT or TOMO_ERR_SIZE, no crash, no
// read or write out of bounds (the sanitized pass runs this too), and nothing changed.
TEST(CApi, IndicesAndCountsAtTheLimitsOfTheirTypes) {
  Handle h("small");
  ASSERT_NE(h.rtc, nullptr);
  tomo_rtc* r = h.rtc;
  const std::size_t ns = tomo_rtc_n_slopes(r);
  const std::vector<float> frame = synthetic_frame(ns, 1);
  ASSERT_EQ(tomo_rtc_reconstruct(r, frame.data(), ns, nullptr), TOMO_OK);
  const std::vector<float> before = layers(r);
  std::vector<float> buf(std::max(ns, tomo_rtc_n_unknowns(r)));
  std::vector<double> d(64, 1.0);
  constexpr int kInts[] = {INT_MIN, -1, INT_MAX};
  constexpr std::size_t kSizes[] = {SIZE_MAX, SIZE_MAX / 2, SIZE_MAX / 4 + 1};
  for (const int i : kInts) {
    SCOPED_TRACE(i);
    EXPECT_EQ(tomo_rtc_flag_wfs(r, i), TOMO_ERR_ARGUMENT);
    EXPECT_EQ(tomo_rtc_flag_subaperture(r, i, 0), TOMO_ERR_ARGUMENT);
    EXPECT_EQ(tomo_rtc_flag_subaperture(r, 0, i), TOMO_ERR_ARGUMENT);
    EXPECT_EQ(tomo_rtc_flag_subaperture(r, i, i), TOMO_ERR_ARGUMENT);
    int n_sub = 0;
    std::size_t first = 0;
    EXPECT_EQ(tomo_rtc_wfs_layout(r, i, &n_sub, &first), TOMO_ERR_ARGUMENT);
    EXPECT_EQ(tomo_rtc_science(r, i, buf.data(), tomo_rtc_science_size(r)), TOMO_ERR_ARGUMENT);
    EXPECT_NE(tomo_rtc_update_wind(r, d.data(), d.data(), i), TOMO_OK);
    EXPECT_NE(tomo_rtc_update_profile(r, d.data(), i), TOMO_OK);
    EXPECT_NE(tomo_rtc_update_noise(r, d.data(), i), TOMO_OK);
    EXPECT_NE(tomo_rtc_wind(r, d.data(), d.data(), i), TOMO_OK);
    tomo_rtc* out = nullptr;
    // INT_MAX is beyond the bound on the count (100,000), refused before the array is read.
    const char* one[] = {"frame_rate_hz=100"};
    EXPECT_EQ(tomo_rtc_create_from_file("small", i > 0 ? one : nullptr, i, nullptr, &out),
              TOMO_ERR_ARGUMENT);
    EXPECT_TRUE(Contains(tomo_last_create_error(), "n_overrides: got " + std::to_string(i)));
    EXPECT_EQ(out, nullptr);
    EXPECT_STREQ(tomo_error_name(i), "unknown");
    EXPECT_STREQ(tomo_solver_status_name(i), "unknown");
  }
  for (const std::size_t n : kSizes) {
    SCOPED_TRACE(n);
    EXPECT_EQ(tomo_rtc_reconstruct(r, frame.data(), n, nullptr), TOMO_ERR_SIZE);
    EXPECT_EQ(tomo_rtc_science(r, 0, buf.data(), n), TOMO_ERR_SIZE);
    EXPECT_EQ(tomo_rtc_layers(r, buf.data(), n), TOMO_ERR_SIZE);
    tomo_rtc_options o;
    EXPECT_EQ(tomo_rtc_default_options_sized(&o, n), TOMO_ERR_ARGUMENT);
    tomo_frame_status st;
    EXPECT_EQ(tomo_frame_status_init_sized(&st, n), TOMO_ERR_ARGUMENT);
  }
  // A finite wind beyond the configuration's bound (a fuzzing finding: 3e298 m/s put the
  // footprints beyond any index, undefined behaviour before the grids refused it).
  const int nl = tomo_rtc_n_layers(r);
  std::vector<double> wx(std::size_t(nl), 0.0), wy(std::size_t(nl), 0.0);
  for (const double v : {1e300, -3e298, 200.5}) {
    wx[0] = v;
    EXPECT_EQ(tomo_rtc_update_wind(r, wx.data(), wy.data(), nl), TOMO_ERR_ARGUMENT);
    EXPECT_TRUE(Contains(tomo_rtc_last_error(r), "expected a wind component of -200 to 200 m/s"))
        << tomo_rtc_last_error(r);
  }
  EXPECT_TRUE(same_bits(layers(r), before));
  tomo_frame_status st;
  tomo_frame_status_init(&st);
  ASSERT_EQ(tomo_rtc_reconstruct(r, frame.data(), ns, &st), TOMO_OK);
  EXPECT_EQ(st.frame, 1u);                // the refused calls consumed no frame
  EXPECT_EQ(st.flagged_subapertures, 0);  // and flagged nothing
}

// The estimator thread through the C interface: started and stopped between frames, fed by
// tomo_rtc_reconstruct, its winds and counters read from another thread, its options checked.
TEST(CApi, EstimatorThreadFollowsTheFramesAndIsReadFromAnyThread) {
  const Configuration truth = parse_configuration(test::kTwoLayers);
  const std::string yaml = std::string(test::kTwoLayers);
  const char* zero_winds[] = {"atmosphere.layers.0.wind_speed_ms=0",
                              "atmosphere.layers.1.wind_speed_ms=0"};
  tomo_rtc_options ro;
  tomo_rtc_default_options(&ro);
  ro.iterations = 4;
  ro.threads = 1;
  tomo_rtc* r = nullptr;
  ASSERT_EQ(tomo_rtc_create_from_string(yaml.c_str(), zero_winds, 2, &ro, &r), TOMO_OK)
      << tomo_last_create_error();
  tomo_estimates e;
  tomo_estimates_init(&e);
  EXPECT_EQ(tomo_rtc_estimates(r, &e, nullptr, nullptr, nullptr, nullptr, 0), TOMO_OK);
  EXPECT_EQ(e.running, 0);
  // Options out of range, named; nothing started.
  tomo_estimator_options o;
  tomo_estimator_default_options(&o);
  EXPECT_EQ(o.window_s, 1.0);
  EXPECT_EQ(o.ring_frames, 64);
  EXPECT_EQ(o.apply, 1);
  o.window_s = 0.1;
  EXPECT_EQ(tomo_rtc_start_estimator(r, &o), TOMO_ERR_ARGUMENT);
  EXPECT_TRUE(Contains(tomo_rtc_last_error(r), "window_s"));
  tomo_estimator_default_options(&o);
  o.struct_size = 8;
  EXPECT_EQ(tomo_rtc_start_estimator(r, &o), TOMO_ERR_ARGUMENT);
  EXPECT_TRUE(Contains(tomo_rtc_last_error(r), "options->struct_size"));
  EXPECT_EQ(tomo_rtc_estimates(r, &e, nullptr, nullptr, nullptr, nullptr, 0), TOMO_OK);
  EXPECT_EQ(e.running, 0);

  tomo_estimator_default_options(&o);
  const double delays[] = {0.01, 0.02, 0.04, 0.08, 0.16};
  o.delays_s = delays;
  o.n_delays = 5;
  o.ring_frames = 1024;
  ASSERT_EQ(tomo_rtc_start_estimator(r, &o), TOMO_OK) << tomo_rtc_last_error(r);
  EXPECT_EQ(tomo_rtc_start_estimator(r, &o), TOMO_ERR_ARGUMENT);  // one at a time
  EXPECT_TRUE(Contains(tomo_rtc_last_error(r), "running already"));

  // Frames of the simulated atmosphere; another thread reads the estimates meanwhile.
  std::atomic<bool> done{false};
  std::atomic<int> reads{0};
  std::thread reader([&] {
    tomo_estimates x;
    tomo_estimates_init(&x);
    std::vector<double> wx(2), wy(2), cn2(2);
    std::vector<int> ok(2);
    while (!done.load()) {
      if (tomo_rtc_estimates(r, &x, wx.data(), wy.data(), ok.data(), cn2.data(), 2) == TOMO_OK)
        reads.fetch_add(1);
      std::this_thread::sleep_for(std::chrono::milliseconds(1));
    }
  });
  const std::vector<std::vector<float>> frames = simulated_frames(truth, 401);
  tomo_frame_status st;
  tomo_frame_status_init(&st);
  const std::size_t ns = tomo_rtc_n_slopes(r);
  for (std::size_t k = 0; k < 400; ++k)
    ASSERT_EQ(tomo_rtc_reconstruct(r, frames[k].data(), ns, &st), TOMO_OK)
        << tomo_rtc_last_error(r);
  for (int i = 0; i < 20000; ++i) {
    EXPECT_EQ(tomo_rtc_estimates(r, &e, nullptr, nullptr, nullptr, nullptr, 0), TOMO_OK);
    if (e.windows > 0) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  // The update was built on the estimator thread before it published: the next frame takes it.
  ASSERT_EQ(tomo_rtc_reconstruct(r, frames[400].data(), ns, &st), TOMO_OK);
  EXPECT_EQ(st.model_updated, 1);
  EXPECT_EQ(tomo_rtc_estimates(r, &e, nullptr, nullptr, nullptr, nullptr, 0), TOMO_OK);
  done.store(true);
  reader.join();
  EXPECT_GT(reads.load(), 0);
  EXPECT_EQ(e.running, 1);
  EXPECT_EQ(e.windows, 1u);
  EXPECT_EQ(e.last_frame, 399u);
  EXPECT_EQ(e.dropped_frames, 0u);
  EXPECT_LE(e.consumed_frames, frames.size());
  EXPECT_GE(e.consumed_frames, 400u);
  EXPECT_EQ(e.applied, 1u) << e.last_refusal;
  EXPECT_STREQ(e.last_refusal, "");
  std::vector<double> wx(2), wy(2), cn2(2, -1);
  std::vector<int> ok(2);
  ASSERT_EQ(tomo_rtc_estimates(r, &e, wx.data(), wy.data(), ok.data(), cn2.data(), 2), TOMO_OK);
  for (std::size_t l = 0; l < 2; ++l) {
    const Layer& t = truth.atmosphere.layers[l];
    EXPECT_EQ(ok[l], 1);
    EXPECT_LT(std::hypot(wx[l] - t.wind_x_ms, wy[l] - t.wind_y_ms), 0.8) << l;
    EXPECT_EQ(cn2[l], 0.0);  // no profile asked
  }
  EXPECT_EQ(tomo_rtc_estimates(r, &e, wx.data(), wy.data(), ok.data(), cn2.data(), 3),
            TOMO_ERR_SIZE);
  // The model in use has them.
  std::vector<double> mx(2), my(2);
  ASSERT_EQ(tomo_rtc_wind(r, mx.data(), my.data(), 2), TOMO_OK);
  EXPECT_EQ(mx, wx);
  EXPECT_EQ(my, wy);
  EXPECT_EQ(tomo_rtc_stop_estimator(r), TOMO_OK);
  EXPECT_EQ(tomo_rtc_estimates(r, &e, nullptr, nullptr, nullptr, nullptr, 0), TOMO_OK);
  EXPECT_EQ(e.running, 0);
  EXPECT_EQ(tomo_rtc_stop_estimator(r), TOMO_OK);  // none: no-op
  tomo_rtc_destroy(r);
}

// With the estimator running, the real-time calls still allocate nothing (a window longer
// than the test: the estimator thread only adds frames, which allocates nothing either).
TEST(CApi, RealTimeCallsAllocateNothingWithTheEstimatorRunning) {
  Handle h("small");
  ASSERT_NE(h.rtc, nullptr);
  tomo_estimator_options o;
  tomo_estimator_default_options(&o);
  o.window_s = 100.0;
  ASSERT_EQ(tomo_rtc_start_estimator(h.rtc, &o), TOMO_OK) << tomo_rtc_last_error(h.rtc);
  const std::size_t ns = tomo_rtc_n_slopes(h.rtc);
  std::vector<std::vector<float>> frames;
  for (int k = 0; k < 8; ++k) frames.push_back(synthetic_frame(ns, k));
  tomo_frame_status st;
  tomo_frame_status_init(&st);
  for (int k = 0; k < 5; ++k) tomo_rtc_reconstruct(h.rtc, frames[std::size_t(k)].data(), ns, &st);
  const std::size_t before = allocation_count();
  int failures = 0;
  for (int k = 0; k < 200; ++k)
    failures += tomo_rtc_reconstruct(h.rtc, frames[std::size_t(k) % 8].data(), ns, &st) != TOMO_OK;
  EXPECT_EQ(allocation_count() - before, 0u);
  EXPECT_EQ(failures, 0);
  // Destroying a handle with its estimator running stops it.
}

}  // namespace
}  // namespace tomo
