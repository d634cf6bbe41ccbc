// The real-time reconstructor: no allocation per frame, bad input never poisons the state,
// determinism, the slope history, updates at frame boundaries, and convergence to the
// tolerance-mode solution.
#include "engine/reconstructor.hpp"

#include <gtest/gtest.h>

#include <Eigen/Cholesky>
#include <cmath>
#include <limits>
#include <new>

#include "operators/forward_model.hpp"
#include "operators/linear_operator.hpp"
#include "operators/normal_operator.hpp"
#include "sim/atmosphere.hpp"
#include "sim/telemetry.hpp"
#include "tests/support/dot_test.hpp"
#include "tests/support/test_geometry.hpp"
#include "tools/alloc_counter/alloc_counter.hpp"

namespace tomo {
namespace {

// Frozen-flow telemetry for a geometry, in the reconstructor's precision.
template <class T>
std::vector<Vec<T>> telemetry(const SystemGeometry& g, int frames, std::uint64_t seed = 3) {
  sim::ScreenOptions so;
  so.duration_s = frames / g.frame_rate_hz();
  const sim::FrozenFlowAtmosphere atm(test::atmosphere_of(g), g, seed, so);
  const sim::ShTelemetry wfs(g, atm, 2, seed + 1);
  std::vector<Vec<T>> out;
  Eigen::VectorXd s(g.n_slopes());
  for (int k = 0; k < frames; ++k) {
    wfs.frame(wfs.frame_time(k), s);
    out.push_back(s.cast<T>());
  }
  return out;
}

// The counter behind the allocation tests sees every form of operator new, the
// non-throwing and the aligned ones included.
TEST(AllocationCounter, CountsEveryFormOfNew) {
  const std::size_t before = allocation_count();
  void* p[6] = {::operator new(8),
                ::operator new[](8),
                ::operator new(8, std::nothrow),
                ::operator new[](8, std::nothrow),
                ::operator new(64, std::align_val_t(64)),
                ::operator new(64, std::align_val_t(64), std::nothrow)};
  EXPECT_EQ(allocation_count() - before, 6u);
  ::operator delete(p[0]);
  ::operator delete[](p[1]);
  ::operator delete(p[2], std::nothrow);
  ::operator delete[](p[3], std::nothrow);
  ::operator delete(p[4], std::align_val_t(64));
  ::operator delete(p[5], std::align_val_t(64), std::nothrow);
}

TEST(Reconstructor, AllocatesNothingPerFrame) {
  const SystemGeometry g = test::small_geometry();
  for (PreconditionerKind p :
       {PreconditionerKind::kFourier, PreconditionerKind::kJacobi, PreconditionerKind::kIdentity}) {
    for (WarmStart w : {WarmStart::kNone, WarmStart::kPrevious, WarmStart::kAdvected}) {
      ReconstructorOptions o;
      o.preconditioner = p;
      o.warm_start = w;
      o.threads = 2;
      Reconstructor<float> rec(g, o);
      const auto frames = telemetry<float>(g, 20);
      for (int k = 0; k < 5; ++k) rec.reconstruct(frames[k]);  // threads and caches warm
      const std::size_t before = allocation_count();
      for (int k = 0; k < 1000; ++k) {
        if (k % 7 == 0) {
          EXPECT_TRUE(rec.flag_subaperture(0, 1));
        }
        if (k % 13 == 0) {
          EXPECT_TRUE(rec.flag_wfs(2));
        }
        rec.reconstruct(frames[k % frames.size()]);
      }
      EXPECT_EQ(allocation_count() - before, 0u) << to_string(p) << " " << to_string(w);
    }
  }
}

// ReconstructorOptions::fourier_in_float: a double reconstructor with its FD preconditioner
// in float stays close to the all-double one (the preconditioners differ by their factors'
// rounding and the transforms' precision, not in the solution they lead to), allocates
// nothing per frame; in a float reconstructor the option changes nothing.
TEST(Reconstructor, FourierInFloatTracksTheDoubleReconstructor) {
  const SystemGeometry g = test::small_geometry();
  ReconstructorOptions o;
  o.threads = 2;
  o.iterations = 4;
  ReconstructorOptions in_float = o;
  in_float.fourier_in_float = true;
  Reconstructor<double> dd(g, o), df(g, in_float);
  Reconstructor<float> ff(g, o), ff_option(g, in_float);
  const auto frames = telemetry<double>(g, 40);
  double worst = 0.0;
  for (const Vec<double>& s : frames) {
    ASSERT_TRUE(dd.reconstruct(s).ok());
    ASSERT_TRUE(df.reconstruct(s).ok());
    worst = std::max(worst, (df.layers() - dd.layers()).norm() / dd.layers().norm());
    const Vec<float> sf = s.cast<float>();
    ff.reconstruct(sf);
    ff_option.reconstruct(sf);
    EXPECT_EQ(ff.layers(), ff_option.layers());
  }
  // It is another preconditioner (half-precision factors, float transforms): after 4
  // iterations per frame on this small geometry, where the Fourier model holds least, the
  // layers differ by about 1% (under 1% in the release build, 1.1% in the sanitizer build); a
  // wrong conversion or layout would put them far apart.
  EXPECT_GT(worst, 0.0);
  EXPECT_LT(worst, 3e-2);
  const std::size_t before = allocation_count();
  for (const Vec<double>& s : frames) df.reconstruct(s);
  EXPECT_EQ(allocation_count() - before, 0u);
}

TEST(Reconstructor, NonFiniteSlopesGetZeroWeightAndNeverReachTheState) {
  const SystemGeometry g = test::small_geometry();
  ReconstructorOptions o;
  o.threads = 2;
  Reconstructor<float> rec(g, o), clean(g, o);
  auto frames = telemetry<float>(g, 10);
  for (int k = 0; k < 10; ++k) {
    Vec<float> bad = frames[k];
    bad[2] = std::numeric_limits<float>::quiet_NaN();
    bad[g.wfs()[0].n_valid() + 5] = std::numeric_limits<float>::infinity();
    const FrameStatus st = rec.reconstruct(bad);
    EXPECT_EQ(st.nonfinite_subapertures, 2);
    EXPECT_TRUE(st.ok());
    EXPECT_TRUE(rec.layers().allFinite());
    for (int s = 0; s < rec.n_science(); ++s) EXPECT_TRUE(rec.science(s).allFinite());
    // The same as flagging those two subapertures on clean data.
    EXPECT_TRUE(clean.flag_subaperture(0, 2));
    EXPECT_TRUE(clean.flag_subaperture(0, 5));
    const FrameStatus cs = clean.reconstruct(frames[k]);
    EXPECT_EQ(cs.flagged_subapertures, 2);
    EXPECT_EQ(rec.layers(), clean.layers());
  }
  // An all-NaN frame: every subaperture rejected, the solution stays finite.
  Vec<float> nan = Vec<float>::Constant(g.n_slopes(), std::numeric_limits<float>::quiet_NaN());
  const FrameStatus st = rec.reconstruct(nan);
  EXPECT_EQ(st.nonfinite_subapertures, g.n_slopes() / 2);
  EXPECT_TRUE(rec.layers().allFinite());
}

// Out-of-range flags are refused (false) and flag nothing: the next frame counts none.
TEST(Reconstructor, OutOfRangeFlagsAreRefused) {
  const SystemGeometry g = test::small_geometry({"time_offsets.dt_s=[]"});
  Reconstructor<double> rec(g, {});
  const int n_wfs = int(g.wfs().size());
  const int nv = g.wfs()[0].n_valid();
  EXPECT_FALSE(rec.flag_wfs(-1));
  EXPECT_FALSE(rec.flag_wfs(n_wfs));
  EXPECT_FALSE(rec.flag_subaperture(0, -1));
  EXPECT_FALSE(rec.flag_subaperture(0, nv));  // would be subaperture 0 of WFS 1
  EXPECT_FALSE(rec.flag_subaperture(n_wfs, 0));
  const FrameStatus st = rec.reconstruct(telemetry<double>(g, 1)[0]);
  EXPECT_EQ(st.flagged_subapertures, 0);
  EXPECT_EQ(st.flagged_wfs, 0);
  EXPECT_TRUE(rec.flag_subaperture(0, nv - 1));
  EXPECT_EQ(rec.reconstruct(telemetry<double>(g, 1)[0]).flagged_subapertures, 1);
}

TEST(Reconstructor, FlaggedWfsIsLeftOutForThatFrameOnly) {
  const SystemGeometry g = test::small_geometry({"time_offsets.dt_s=[]"});
  ReconstructorOptions o;
  o.warm_start = WarmStart::kNone;
  o.iterations = 200;
  Reconstructor<double> rec(g, o);
  const auto frames = telemetry<double>(g, 3);
  EXPECT_TRUE(rec.flag_wfs(1));
  const FrameStatus st = rec.reconstruct(frames[0]);
  EXPECT_EQ(st.flagged_wfs, 1);
  EXPECT_EQ(st.flagged_subapertures, g.wfs()[1].n_valid());
  // Garbage in the flagged WFS must not matter.
  Vec<double> garbage = frames[0];
  garbage.segment(g.wfs_slope_offset(1), g.wfs()[1].n_slopes()).setConstant(1.0);
  Reconstructor<double> rec2(g, o);
  EXPECT_TRUE(rec2.flag_wfs(1));
  rec2.reconstruct(garbage);
  EXPECT_LE((rec.layers() - rec2.layers()).norm(), 1e-12 * rec.layers().norm());
  const FrameStatus next = rec.reconstruct(frames[1]);
  EXPECT_EQ(next.flagged_wfs, 0);
}

TEST(Reconstructor, SameInputsAndThreadsGiveBitIdenticalOutputs) {
  const SystemGeometry g = test::small_geometry();
  ReconstructorOptions o;
  o.threads = 2;
  Reconstructor<float> a(g, o), b(g, o);
  const auto frames = telemetry<float>(g, 30);
  for (const auto& f : frames) {
    a.reconstruct(f);
    b.reconstruct(f);
    ASSERT_EQ(a.layers(), b.layers());
    ASSERT_EQ(a.science(0), b.science(0));
  }
}

// Every parallel loop has a fixed split of the work (beams, layers, FFT chunks, frequency
// groups, vector blocks summed in order): the thread count does not change a bit.
TEST(Reconstructor, OutputsDoNotDependOnTheThreadCount) {
  const SystemGeometry g = test::small_geometry(test::kConeCoordinates);
  const auto frames = telemetry<float>(g, 12);
  std::vector<Vec<float>> layers;
  for (int threads : {1, 2, 3}) {
    ReconstructorOptions o;
    o.threads = threads;
    Reconstructor<float> rec(g, o);
    for (const auto& f : frames) rec.reconstruct(f);
    layers.push_back(rec.layers());
  }
  EXPECT_EQ(layers[1], layers[0]);
  EXPECT_EQ(layers[2], layers[0]);
}

TEST(Reconstructor, UsesTheOffsetsItHasUntilTheHistoryIsDeepEnough) {
  const SystemGeometry g = test::small_geometry();  // offsets {0, 3}
  Reconstructor<double> rec(g, {});
  const auto frames = telemetry<double>(g, 6);
  std::vector<int> used;
  for (const auto& f : frames) used.push_back(rec.reconstruct(f).offsets_used);
  EXPECT_EQ(used, (std::vector<int>{1, 1, 1, 2, 2, 2}));
}

// With enough iterations the fixed-count frame equals the dense solution of the stacked
// system built from the same history.
TEST(Reconstructor, ConvergesToTheDenseStackedSolution) {
  const SystemGeometry g = test::small_geometry();
  ReconstructorOptions o;
  o.iterations = 400;
  o.warm_start = WarmStart::kNone;
  Reconstructor<double> rec(g, o);
  const auto frames = telemetry<double>(g, 4);
  for (const auto& f : frames) rec.reconstruct(f);
  const NormalOperator<double> a(g, 1);
  Vec<double> stacked(a.model().rows()), b(a.cols());
  stacked << frames[3], frames[0];  // offsets 0 and 3 frames
  a.rhs(stacked, b);
  const Vec<double> dense = to_dense(a).llt().solve(b);
  EXPECT_LE((rec.layers() - dense).norm(), 1e-6 * dense.norm());
}

TEST(Reconstructor, WarmStartReachesTheToleranceInFewerIterations) {
  const SystemGeometry g = load_config("raven");
  const auto frames = telemetry<double>(g, 60);
  // Error after a few iterations per frame in steady state, against the converged solution.
  auto steady_error = [&](WarmStart w) {
    ReconstructorOptions o;
    o.iterations = 3;
    o.warm_start = w;
    ReconstructorOptions conv = o;
    conv.iterations = 300;
    conv.warm_start = WarmStart::kNone;
    Reconstructor<double> rec(g, o), ref(g, conv);
    double err = 0, norm = 0;
    for (int k = 0; k < 60; ++k) {
      rec.reconstruct(frames[k]);
      ref.reconstruct(frames[k]);
      if (k >= 40) {
        err += (rec.science(0) - ref.science(0)).squaredNorm();
        norm += ref.science(0).squaredNorm();
      }
    }
    return std::sqrt(err / norm);
  };
  const double cold = steady_error(WarmStart::kNone);
  const double previous = steady_error(WarmStart::kPrevious);
  const double advected = steady_error(WarmStart::kAdvected);
  EXPECT_LT(previous, cold);
  EXPECT_LT(advected, cold);
  RecordProperty("cold", std::to_string(cold));
  RecordProperty("previous", std::to_string(previous));
  RecordProperty("advected", std::to_string(advected));
}

TEST(Reconstructor, UpdatesTakeEffectAtTheNextFrame) {
  const SystemGeometry g = test::small_geometry();
  ReconstructorOptions o;
  o.iterations = 50;
  Reconstructor<double> rec(g, o);
  const auto frames = telemetry<double>(g, 8);
  for (int k = 0; k < 4; ++k) rec.reconstruct(frames[k]);
  rec.update_wind({1.0, -2.0}, {0.5, 3.0});
  EXPECT_EQ(rec.geometry().layers()[0].wind_x_ms, g.layers()[0].wind_x_ms);  // not yet
  const FrameStatus st = rec.reconstruct(frames[4]);
  EXPECT_TRUE(st.model_updated);
  EXPECT_EQ(rec.geometry().layers()[0].wind_x_ms, 1.0);
  EXPECT_FALSE(rec.reconstruct(frames[5]).model_updated);
  rec.update_profile({0.5, 0.5});
  rec.update_noise({2e-7, 2e-7, 3e-7});
  EXPECT_TRUE(rec.reconstruct(frames[6]).model_updated);
  EXPECT_EQ(rec.geometry().layers()[1].cn2_fraction, 0.5);
  EXPECT_EQ(rec.geometry().wfs()[2].noise.sigma_rad, 3e-7);
  // A wind whose footprints leave the grids is refused and changes nothing.
  EXPECT_THROW(rec.update_wind({500.0, 0.0}, {0.0, 0.0}), std::invalid_argument);
  EXPECT_FALSE(rec.reconstruct(frames[7]).model_updated);
  EXPECT_THROW(rec.update_profile({0.5}), std::invalid_argument);
  EXPECT_THROW(rec.update_noise({-1.0, 1.0, 1.0}), std::invalid_argument);
}

}  // namespace
}  // namespace tomo
