// Fuzzes the C interface (c_api/tomo_c.h) on two handles of the preset "small", created once
// (one with the default options, one with the advected warm start and Jacobi; the input's
// last byte picks one). Each input is a sequence of calls: reconstruct with the fuzzer's bytes
// as float slopes, flags, model updates, the output copies, wrong sizes, NULL pointers and
// NULL handles. After each call the documented contract is checked:
//   - every int function returns TOMO_OK or a tomo_error code, and the one its arguments call
//     for where the header says which (a wrong length: TOMO_ERR_SIZE; NULL or an index out
//     of range: TOMO_ERR_ARGUMENT; a frame: TOMO_OK, or TOMO_ERR_SOLVER exactly when the
//     status says the solve failed);
//   - a refused call changes nothing observable: the layers, the science outputs, the winds,
//     the caller's output buffers and status, the frame count and the pending update;
//   - a frame's status counts what the frame held (its index, the flagged and non-finite
//     subapertures, whether an update took effect), and a failed solve keeps the layers;
//   - the layers and the science outputs are always finite.
// Anything else, or a sanitizer report, is a finding: the harness aborts with a message.
// At the start of each input the model is restored to the preset's if an earlier input
// changed it, so inputs are nearly independent (the warm start and the slope history carry
// over; a reproducer may need the inputs run before it).
#include <fuzzer/FuzzedDataProvider.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include "c_api/tomo_c.h"
#include "core/config.hpp"

namespace {

[[noreturn]] void finding(const char* what, int rc, tomo_rtc* rtc) {
  std::fprintf(stderr, "FINDING: %s (returned %d %s; last error: %s)\n", what, rc,
               tomo_error_name(rc), rtc != nullptr ? tomo_rtc_last_error(rtc) : "");
  std::fflush(stderr);
  std::abort();
}

void expect(bool ok, const char* what, int rc, tomo_rtc* rtc) {
  if (!ok) finding(what, rc, rtc);
}

bool same_bits(const std::vector<float>& a, const std::vector<float>& b) {
  return a.size() == b.size() && std::memcmp(a.data(), b.data(), a.size() * sizeof(float)) == 0;
}
bool same_bits(const std::vector<double>& a, const std::vector<double>& b) {
  return a.size() == b.size() && std::memcmp(a.data(), b.data(), a.size() * sizeof(double)) == 0;
}

// The handle and what is known of it.
struct Harness {
  tomo_rtc* rtc = nullptr;
  std::size_t n_slopes = 0, n_unknowns = 0, science_size = 0;
  int n_science = 0, n_layers = 0, n_wfs = 0;
  std::vector<int> n_valid;
  std::vector<std::size_t> first_slope;
  // The preset's model, restored at the start of each input.
  std::vector<double> wind0_x, wind0_y, cn2_0, sigma0;
  bool model_changed = false;
  // Tracked state: the next frame's index, whether an accepted update waits for it, the
  // winds of the newest accepted model and of the model in use, and this frame's flags.
  std::uint64_t next_frame = 0;
  bool pending = false;
  std::vector<double> latest_x, latest_y, used_x, used_y;
  std::set<std::pair<int, int>> flagged;
};

// Handle 0 has the default options; handle 1 the advected warm start and Jacobi.
Harness* make_harness(int which) {
  auto* s = new Harness;
  tomo_rtc_options o;
  tomo_rtc_default_options(&o);
  o.threads = 1;  // the fuzzer runs one process per core
  if (which == 1) {
    o.warm_start = 2;
    o.preconditioner = 1;
  }
  if (tomo_rtc_create_from_file("small", nullptr, 0, &o, &s->rtc) != TOMO_OK) {
    std::fprintf(stderr, "cannot create the handle: %s\n", tomo_last_create_error());
    std::abort();
  }
  tomo_rtc* r = s->rtc;
  s->n_slopes = tomo_rtc_n_slopes(r);
  s->n_unknowns = tomo_rtc_n_unknowns(r);
  s->science_size = tomo_rtc_science_size(r);
  s->n_science = tomo_rtc_n_science(r);
  s->n_layers = tomo_rtc_n_layers(r);
  s->n_wfs = tomo_rtc_n_wfs(r);
  for (int w = 0; w < s->n_wfs; ++w) {
    int n = 0;
    std::size_t first = 0;
    if (tomo_rtc_wfs_layout(r, w, &n, &first) != TOMO_OK) std::abort();
    s->n_valid.push_back(n);
    s->first_slope.push_back(first);
  }
  s->wind0_x.resize(std::size_t(s->n_layers));
  s->wind0_y.resize(std::size_t(s->n_layers));
  if (tomo_rtc_wind(r, s->wind0_x.data(), s->wind0_y.data(), s->n_layers) != TOMO_OK) std::abort();
  const tomo::SystemGeometry g = tomo::load_config("small");
  for (const tomo::Layer& l : g.layers()) s->cn2_0.push_back(l.cn2_fraction);
  for (const tomo::Wfs& w : g.wfs()) s->sigma0.push_back(w.noise.sigma_rad);
  s->latest_x = s->used_x = s->wind0_x;
  s->latest_y = s->used_y = s->wind0_y;
  return s;
}

Harness& harness(int which) {
  static Harness* const h[2] = {make_harness(0), make_harness(1)};
  return *h[which];
}

// What a refused call must leave as it was.
struct Snapshot {
  std::vector<float> layers;
  std::vector<std::vector<float>> science;
  std::vector<double> wind_x, wind_y;
};

Snapshot snapshot(Harness& h) {
  Snapshot s;
  s.layers.resize(h.n_unknowns);
  int rc = tomo_rtc_layers(h.rtc, s.layers.data(), s.layers.size());
  expect(rc == TOMO_OK, "tomo_rtc_layers refused the right size", rc, h.rtc);
  for (int k = 0; k < h.n_science; ++k) {
    s.science.emplace_back(h.science_size);
    rc = tomo_rtc_science(h.rtc, k, s.science.back().data(), h.science_size);
    expect(rc == TOMO_OK, "tomo_rtc_science refused the right size", rc, h.rtc);
  }
  s.wind_x.resize(std::size_t(h.n_layers));
  s.wind_y.resize(std::size_t(h.n_layers));
  rc = tomo_rtc_wind(h.rtc, s.wind_x.data(), s.wind_y.data(), h.n_layers);
  expect(rc == TOMO_OK, "tomo_rtc_wind refused the right size", rc, h.rtc);
  return s;
}

// The checks after every call: finite outputs, the winds of the model in use.
void check_outputs(Harness& h, const Snapshot& now) {
  for (float v : now.layers) expect(std::isfinite(v), "a non-finite layer value", 0, h.rtc);
  for (const auto& s : now.science)
    for (float v : s) expect(std::isfinite(v), "a non-finite science output", 0, h.rtc);
  expect(same_bits(now.wind_x, h.used_x) && same_bits(now.wind_y, h.used_y),
         "tomo_rtc_wind differs from the winds of the model in use", 0, h.rtc);
}

void check_unchanged(Harness& h, const Snapshot& before, const char* what, int rc) {
  const Snapshot after = snapshot(h);
  if (!same_bits(before.layers, after.layers)) finding(what, rc, h.rtc);
  for (std::size_t k = 0; k < before.science.size(); ++k)
    if (!same_bits(before.science[k], after.science[k])) finding(what, rc, h.rtc);
  if (!same_bits(before.wind_x, after.wind_x) || !same_bits(before.wind_y, after.wind_y))
    finding(what, rc, h.rtc);
}

bool is_code(int rc) { return rc >= TOMO_OK && rc <= TOMO_ERR_INTERNAL; }

// Values that are hard on the numerics.
constexpr float kFloats[] = {0.0f,
                             -0.0f,
                             1e-7f,
                             -1e-7f,
                             1e-3f,
                             1.0f,
                             -1.0f,
                             1e30f,
                             -1e30f,
                             std::numeric_limits<float>::max(),
                             std::numeric_limits<float>::lowest(),
                             std::numeric_limits<float>::denorm_min(),
                             std::numeric_limits<float>::min(),
                             std::numeric_limits<float>::quiet_NaN(),
                             std::numeric_limits<float>::infinity(),
                             -std::numeric_limits<float>::infinity()};
constexpr double kDoubles[] = {0.0,
                               -0.0,
                               1e-300,
                               1e-10,
                               1e-7,
                               1e-6,
                               1e-3,
                               0.3,
                               0.5,
                               0.7,
                               1.0,
                               -1.0,
                               5.0,
                               -12.0,
                               200.0,
                               1e5,
                               1e300,
                               std::numeric_limits<double>::max(),
                               std::numeric_limits<double>::lowest(),
                               std::numeric_limits<double>::denorm_min(),
                               std::numeric_limits<double>::quiet_NaN(),
                               std::numeric_limits<double>::infinity(),
                               -std::numeric_limits<double>::infinity()};

double some_double(FuzzedDataProvider& in) {
  switch (in.ConsumeIntegralInRange(0, 2)) {
    case 0: return in.PickValueInArray(kDoubles);
    case 1: return in.ConsumeFloatingPointInRange(-30.0, 30.0);
    default: {
      double v = 0;
      const std::vector<std::uint8_t> b = in.ConsumeBytes<std::uint8_t>(sizeof v);
      if (!b.empty()) std::memcpy(&v, b.data(), b.size());
      return v;
    }
  }
}

// One frame of slopes: the input's bytes as floats, one value everywhere, or plausible slopes
// with some hard values put in.
std::vector<float> frame_of(FuzzedDataProvider& in, std::size_t n) {
  std::vector<float> s(n, 0.0f);
  switch (in.ConsumeIntegralInRange(0, 2)) {
    case 0: in.ConsumeData(s.data(), n * sizeof(float)); break;
    case 1: std::fill(s.begin(), s.end(), in.PickValueInArray(kFloats)); break;
    default: {
      for (float& v : s) v = float(in.ConsumeIntegralInRange(-1000, 1000)) * 1e-9f;
      const int hard = in.ConsumeIntegralInRange(0, 4);
      for (int k = 0; k < hard; ++k)
        s[in.ConsumeIntegralInRange<std::size_t>(0, n - 1)] = in.PickValueInArray(kFloats);
    }
  }
  return s;
}

// A count: mostly the right one, sometimes off by a little or by a lot.
template <class T>
T count_near(FuzzedDataProvider& in, T right) {
  switch (in.ConsumeIntegralInRange(0, 7)) {
    case 0: return T(right + in.ConsumeIntegralInRange<T>(1, 3));
    case 1: return right > 0 ? T(right - 1) : right;
    case 2: return in.ConsumeIntegral<T>();
    default: return right;
  }
}

void frame(Harness& h, FuzzedDataProvider& in) {
  const Snapshot before = snapshot(h);
  const std::vector<float> s = frame_of(in, h.n_slopes);
  const bool with_status = in.ConsumeBool();
  tomo_frame_status st;
  tomo_frame_status_init(&st);
  const int rc = tomo_rtc_reconstruct(h.rtc, s.data(), s.size(), with_status ? &st : nullptr);
  expect(rc == TOMO_OK || rc == TOMO_ERR_SOLVER, "a frame neither ok nor a solver failure", rc,
         h.rtc);
  // What the frame held.
  int nonfinite = 0, whole = 0;
  for (int w = 0; w < h.n_wfs; ++w) {
    const int nv = h.n_valid[std::size_t(w)];
    int flagged_here = 0;
    for (int v = 0; v < nv; ++v) {
      if (h.flagged.count({w, v}) != 0) {
        ++flagged_here;
        continue;
      }
      const std::size_t f = h.first_slope[std::size_t(w)] + std::size_t(v);
      if (!std::isfinite(s[f]) || !std::isfinite(s[f + std::size_t(nv)])) ++nonfinite;
    }
    if (nv > 0 && flagged_here == nv) ++whole;
  }
  if (with_status) {
    expect(st.frame == h.next_frame, "status.frame is not the frame's index", rc, h.rtc);
    expect(st.model_updated == (h.pending ? 1 : 0), "status.model_updated is wrong", rc, h.rtc);
    expect(st.flagged_subapertures == int(h.flagged.size()),
           "status.flagged_subapertures is not the count flagged", rc, h.rtc);
    expect(st.flagged_wfs == whole, "status.flagged_wfs is wrong", rc, h.rtc);
    expect(st.nonfinite_subapertures == nonfinite,
           "status.nonfinite_subapertures is not the count of NaN/Inf subapertures", rc, h.rtc);
    expect(std::strcmp(tomo_solver_status_name(st.solver), "unknown") != 0,
           "status.solver is no tomo_solver_status", rc, h.rtc);
    // TOMO_OK exactly when the solve ended normally (converged or at the iteration count).
    expect((rc == TOMO_OK) ==
               (st.solver == TOMO_SOLVER_CONVERGED || st.solver == TOMO_SOLVER_ITERATION_LIMIT),
           "the return code and status.solver disagree", rc, h.rtc);
  }
  ++h.next_frame;
  if (h.pending) {
    h.used_x = h.latest_x;
    h.used_y = h.latest_y;
    h.pending = false;
  }
  h.flagged.clear();
  const Snapshot after = snapshot(h);
  if (rc == TOMO_ERR_SOLVER)
    expect(same_bits(before.layers, after.layers), "a failed solve did not keep the layers", rc,
           h.rtc);
  check_outputs(h, after);
}

// A frame that must be refused: a wrong length, NULL slopes or a bad status->struct_size.
void refused_frame(Harness& h, FuzzedDataProvider& in) {
  const Snapshot before = snapshot(h);
  const int how = in.ConsumeIntegralInRange(0, 2);
  std::size_t n = h.n_slopes;
  if (how == 0) {
    n = count_near(in, h.n_slopes);
    if (n == h.n_slopes) n = h.n_slopes + 1;
  }
  // The buffer is as long as the call says (at least 1, at most a few more than a frame), so
  // that a read past it is caught.
  std::vector<float> s(std::clamp<std::size_t>(n, 1, h.n_slopes + 8), 1e-7f);
  tomo_frame_status st;
  tomo_frame_status_init(&st);
  if (how == 2) {  // outside the sizes of version 1 (44 to sizeof)
    st.struct_size = in.ConsumeIntegral<std::size_t>();
    if (st.struct_size >= 44 && st.struct_size <= sizeof(tomo_frame_status)) st.struct_size = 0;
  }
  const tomo_frame_status st_before = st;
  const bool with_status = how == 2 || in.ConsumeBool();
  const int rc =
      tomo_rtc_reconstruct(h.rtc, how == 1 ? nullptr : s.data(), n, with_status ? &st : nullptr);
  if (how == 0 && rc != TOMO_ERR_SIZE) finding("a wrong frame length not refused", rc, h.rtc);
  if (how != 0 && rc != TOMO_ERR_ARGUMENT)
    finding("NULL slopes or a bad struct_size not refused", rc, h.rtc);
  expect(std::memcmp(&st, &st_before, sizeof st) == 0, "a refused frame wrote the status", rc,
         h.rtc);
  check_unchanged(h, before, "a refused frame changed the outputs", rc);
  // The frame count did not move: the next frame checks it.
}

void flag(Harness& h, FuzzedDataProvider& in) {
  const Snapshot before = snapshot(h);
  const bool whole = in.ConsumeBool();
  const int w =
      in.ConsumeBool() ? in.ConsumeIntegralInRange(0, h.n_wfs - 1) : in.ConsumeIntegral<int>();
  const bool w_ok = w >= 0 && w < h.n_wfs;
  if (whole) {
    const int rc = tomo_rtc_flag_wfs(h.rtc, w);
    expect(rc == (w_ok ? TOMO_OK : TOMO_ERR_ARGUMENT), "tomo_rtc_flag_wfs: wrong return", rc,
           h.rtc);
    if (rc == TOMO_OK)
      for (int v = 0; v < h.n_valid[std::size_t(w)]; ++v) h.flagged.insert({w, v});
  } else {
    const int nv = w_ok ? h.n_valid[std::size_t(w)] : 1;
    const int s =
        in.ConsumeBool() ? in.ConsumeIntegralInRange(0, nv - 1) : in.ConsumeIntegral<int>();
    const bool ok = w_ok && s >= 0 && s < nv;
    const int rc = tomo_rtc_flag_subaperture(h.rtc, w, s);
    expect(rc == (ok ? TOMO_OK : TOMO_ERR_ARGUMENT), "tomo_rtc_flag_subaperture: wrong return", rc,
           h.rtc);
    if (rc == TOMO_OK) h.flagged.insert({w, s});
  }
  check_unchanged(h, before, "a flag changed the outputs", 0);
}

// An update (wind, profile or noise) with the fuzzer's values, count and NULLs.
void update(Harness& h, FuzzedDataProvider& in) {
  const Snapshot before = snapshot(h);
  const int which = in.ConsumeIntegralInRange(0, 2);
  const int right = which == 2 ? h.n_wfs : h.n_layers;
  const int n = count_near(in, right);
  const bool null_x = in.ConsumeIntegralInRange(0, 15) == 0;
  const bool null_y = in.ConsumeIntegralInRange(0, 15) == 0;
  // Arrays as long as the count says (bounded), so that a read past them is caught.
  const std::size_t len = std::size_t(std::clamp(n, 0, right + 4));
  std::vector<double> x(len), y(len);
  const bool near_current = in.ConsumeBool();  // small changes to the model in use
  for (std::size_t i = 0; i < len; ++i) {
    if (near_current && i < std::size_t(right)) {
      const double scale = 1.0 + 0.25 * in.ConsumeFloatingPointInRange(-1.0, 1.0);
      x[i] = (which == 0 ? h.latest_x[i] : which == 1 ? h.cn2_0[i] : h.sigma0[i]) * scale;
      y[i] = which == 0 ? h.latest_y[i] * scale : 0.0;
    } else {
      x[i] = some_double(in);
      y[i] = some_double(in);
    }
  }
  if (which == 1 && near_current && n == right && in.ConsumeBool()) {  // a profile summing to 1
    double sum = 0;
    for (double v : x) sum += v;
    for (double& v : x) v /= sum;
  }
  // `valid`: what the header allows (finite; fractions > 0 summing to 1 within 1e-3, noise
  // > 0); `sure`: also within the configuration's bounds (docs/configuration.md: fractions
  // 1e-6 to 1, noise 1e-10 to 1e-3 rad), which an update must take. Between the two the
  // library may refuse (TOMO_ERR_ARGUMENT) or take.
  int rc = 0;
  bool valid = n == right && !null_x;
  bool sure = valid;
  double sum = 0;
  switch (which) {
    case 0:
      rc = tomo_rtc_update_wind(h.rtc, null_x ? nullptr : x.data(), null_y ? nullptr : y.data(), n);
      valid = valid && !null_y;
      break;
    case 1:
      rc = tomo_rtc_update_profile(h.rtc, null_x ? nullptr : x.data(), n);
      for (std::size_t i = 0; valid && i < len; ++i) {
        valid = x[i] > 0 && std::isfinite(x[i]);
        sure = sure && x[i] >= 1e-6 && x[i] <= 1.0;
        sum += x[i];
      }
      valid = valid && std::abs(sum - 1.0) <= 1e-3;
      break;
    default:
      rc = tomo_rtc_update_noise(h.rtc, null_x ? nullptr : x.data(), n);
      for (std::size_t i = 0; valid && i < len; ++i) {
        valid = x[i] > 0 && std::isfinite(x[i]);
        sure = sure && x[i] >= 1e-10 && x[i] <= 1e-3;
      }
  }
  sure = sure && valid;
  expect(is_code(rc), "an update returned no tomo_error", rc, h.rtc);
  if (n != right)
    expect(rc == TOMO_ERR_SIZE, "an update of the wrong count not refused", rc, h.rtc);
  if (n == right && (null_x || (which == 0 && null_y)))
    expect(rc == TOMO_ERR_ARGUMENT, "an update given NULL not refused", rc, h.rtc);
  if (which == 0 && valid) {
    bool finite = true;
    for (std::size_t i = 0; i < len; ++i) finite = finite && std::isfinite(x[i] + y[i]);
    if (!finite) expect(rc == TOMO_ERR_ARGUMENT, "a non-finite wind not refused", rc, h.rtc);
    // A finite wind may be refused (footprints leaving the grids) or taken.
    expect(rc == TOMO_OK || rc == TOMO_ERR_ARGUMENT, "a wind update failed otherwise", rc, h.rtc);
  } else if (which != 0) {
    if (!valid) expect(rc != TOMO_OK, "an invalid profile or noise taken", rc, h.rtc);
    if (valid && !sure)
      expect(rc == TOMO_OK || rc == TOMO_ERR_ARGUMENT, "a profile or noise update failed", rc,
             h.rtc);
    if (sure) expect(rc == TOMO_OK, "a profile or noise within the bounds refused", rc, h.rtc);
  }
  check_unchanged(h, before, "an update changed the outputs before the next frame", rc);
  if (rc == TOMO_OK) {
    h.pending = true;
    h.model_changed = true;
    if (which == 0) {
      h.latest_x = x;
      h.latest_y = y;
    }
  }
}

// The output copies and the layout queries with wrong sizes, indices and NULLs: each refused,
// the caller's buffer untouched.
void bad_query(Harness& h, FuzzedDataProvider& in) {
  const Snapshot before = snapshot(h);
  constexpr float kSentinel = 12345.0f;
  std::vector<float> out(h.n_unknowns + h.science_size + 8, kSentinel);
  const std::vector<float> untouched = out;
  const bool null_out = in.ConsumeBool();
  int rc = 0;
  switch (in.ConsumeIntegralInRange(0, 4)) {
    case 0: {
      const int k = count_near(in, h.n_science - 1);
      std::size_t n = count_near(in, h.science_size);
      if (!null_out && k >= 0 && k < h.n_science && n == h.science_size) n += 1;
      rc = tomo_rtc_science(h.rtc, k, null_out ? nullptr : out.data(), n);
      expect(rc == TOMO_ERR_ARGUMENT || rc == TOMO_ERR_SIZE, "a bad tomo_rtc_science taken", rc,
             h.rtc);
      break;
    }
    case 1: {
      std::size_t n = count_near(in, h.n_unknowns);
      if (!null_out && n == h.n_unknowns) n += 1;
      rc = tomo_rtc_layers(h.rtc, null_out ? nullptr : out.data(), n);
      expect(rc == TOMO_ERR_ARGUMENT || rc == TOMO_ERR_SIZE, "a bad tomo_rtc_layers taken", rc,
             h.rtc);
      break;
    }
    case 2: {
      int n = count_near(in, h.n_layers);
      if (!null_out && n == h.n_layers) n += 1;
      std::vector<double> wx(std::size_t(h.n_layers) + 4, 7.0), wy = wx;
      const std::vector<double> wx0 = wx;
      rc = tomo_rtc_wind(h.rtc, null_out ? nullptr : wx.data(), wy.data(), n);
      expect(rc == TOMO_ERR_ARGUMENT || rc == TOMO_ERR_SIZE, "a bad tomo_rtc_wind taken", rc,
             h.rtc);
      expect(same_bits(wx, wx0) && same_bits(wy, wx0), "a refused tomo_rtc_wind wrote", rc, h.rtc);
      break;
    }
    case 3: {
      int w = in.ConsumeIntegral<int>();
      if (w >= 0 && w < h.n_wfs) w = h.n_wfs;
      int nsub = -7;
      std::size_t first = 7;
      rc = tomo_rtc_wfs_layout(h.rtc, w, &nsub, &first);
      expect(rc == TOMO_ERR_ARGUMENT && nsub == -7 && first == 7,
             "a bad tomo_rtc_wfs_layout taken or written", rc, h.rtc);
      break;
    }
    default: {
      // NULL outputs are allowed here: each is skipped.
      int nx = 0, ny = 0;
      rc = tomo_rtc_science_grid(h.rtc, in.ConsumeBool() ? &nx : nullptr, nullptr, nullptr, nullptr,
                                 nullptr);
      expect(rc == TOMO_OK, "tomo_rtc_science_grid with NULL outputs refused", rc, h.rtc);
      (void)ny;
    }
  }
  expect(same_bits(out, untouched), "a refused copy wrote the caller's buffer", rc, h.rtc);
  check_unchanged(h, before, "a query changed the outputs", rc);
}

// Every entry point with a NULL handle: refused (0 for the sizes), nothing else.
void null_handle(FuzzedDataProvider& in) {
  float f[4] = {};
  double d[4] = {};
  int rc = 0;
  switch (in.ConsumeIntegralInRange(0, 8)) {
    case 0: rc = tomo_rtc_reconstruct(nullptr, f, 4, nullptr); break;
    case 1: rc = tomo_rtc_science(nullptr, 0, f, 4); break;
    case 2: rc = tomo_rtc_layers(nullptr, f, 4); break;
    case 3: rc = tomo_rtc_flag_wfs(nullptr, 0); break;
    case 4: rc = tomo_rtc_flag_subaperture(nullptr, 0, 0); break;
    case 5: rc = tomo_rtc_update_wind(nullptr, d, d, 2); break;
    case 6: rc = tomo_rtc_update_noise(nullptr, d, 3); break;
    case 7: rc = tomo_rtc_wind(nullptr, d, d, 2); break;
    default:
      expect(tomo_rtc_n_slopes(nullptr) == 0 && tomo_rtc_n_unknowns(nullptr) == 0 &&
                 tomo_rtc_n_science(nullptr) == 0 && tomo_rtc_n_layers(nullptr) == 0,
             "a size of a NULL handle is not 0", 0, nullptr);
      rc = TOMO_ERR_ARGUMENT;
  }
  expect(rc == TOMO_ERR_ARGUMENT, "a call on a NULL handle not refused", rc, nullptr);
  expect(tomo_last_create_error()[0] != '\0', "no message for a NULL handle", rc, nullptr);
  const int code = in.ConsumeIntegral<int>();
  expect(tomo_error_name(code) != nullptr && tomo_solver_status_name(code) != nullptr,
         "a name of a code is NULL", code, nullptr);
}

// Back to the preset's model (taking effect at the next frame).
void restore(Harness& h) {
  if (!h.model_changed) return;
  int rc = tomo_rtc_update_wind(h.rtc, h.wind0_x.data(), h.wind0_y.data(), h.n_layers);
  expect(rc == TOMO_OK, "the preset's winds refused", rc, h.rtc);
  rc = tomo_rtc_update_profile(h.rtc, h.cn2_0.data(), h.n_layers);
  expect(rc == TOMO_OK, "the preset's profile refused", rc, h.rtc);
  rc = tomo_rtc_update_noise(h.rtc, h.sigma0.data(), h.n_wfs);
  expect(rc == TOMO_OK, "the preset's noise refused", rc, h.rtc);
  h.latest_x = h.wind0_x;
  h.latest_y = h.wind0_y;
  h.pending = true;
  h.model_changed = false;
}

}  // namespace

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  (void)harness(0);
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  FuzzedDataProvider in(data, size);
  Harness& h = harness(in.ConsumeBool() ? 1 : 0);
  restore(h);
  h.flagged.clear();
  // Flags left from an input that ended without a frame: a frame of zeros clears them.
  {
    const std::vector<float> zero(h.n_slopes, 0.0f);
    tomo_frame_status st;
    tomo_frame_status_init(&st);
    const int rc = tomo_rtc_reconstruct(h.rtc, zero.data(), zero.size(), &st);
    expect(rc == TOMO_OK || rc == TOMO_ERR_SOLVER, "a frame of zeros failed", rc, h.rtc);
    expect(st.frame == h.next_frame, "status.frame is not the frame's index", rc, h.rtc);
    ++h.next_frame;
    if (h.pending) {
      h.used_x = h.latest_x;
      h.used_y = h.latest_y;
      h.pending = false;
    }
    check_outputs(h, snapshot(h));
  }
  for (int call = 0; call < 64 && in.remaining_bytes() > 0; ++call) {
    switch (in.ConsumeIntegralInRange(0, 9)) {
      case 0:
      case 1:
      case 2: frame(h, in); break;
      case 3: refused_frame(h, in); break;
      case 4:
      case 5: flag(h, in); break;
      case 6:
      case 7: update(h, in); break;
      case 8: bad_query(h, in); break;
      default: null_handle(in);
    }
  }
  return 0;
}
