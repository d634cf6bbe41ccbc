// The real-time reconstructor: no allocation per frame, bad input never poisons the state,
// determinism, the slope history, updates at frame boundaries, and convergence to the
// tolerance-mode solution.
#include "engine/reconstructor.hpp"

#include <gtest/gtest.h>

#include <Eigen/Cholesky>
#include <cmath>
#include <cstdio>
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
  for (PreconditionerKind p : kPreconditionerKinds) {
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

// A finite outlier (one slope of 1 rad) is rejected as a flagged
// subaperture would be: counted, and the solution bit-identical to flagging it; the
// threshold is outlier_sigma times the expected rms, and the WFS's range rejects too.
TEST(Reconstructor, FiniteOutliersAreRejectedLikeFlags) {
  const SystemGeometry g = test::small_geometry();
  Reconstructor<float> rec(g, {}), clean(g, {});
  const auto frames = telemetry<float>(g, 12);
  const double limit = ReconstructorOptions{}.outlier_sigma * expected_slope_rms(g, 1);
  for (int k = 0; k < 12; ++k) {
    Vec<float> bad = frames[k];
    const Index first = g.wfs_slope_offset(1), nv = g.wfs()[1].n_valid();
    if (k == 3) bad[first + 4] = 1.0f;                                   // the x slope of 4
    if (k == 5) bad[first + nv + 2] = static_cast<float>(-1.5 * limit);  // the y slope of 2
    if (k == 6) bad[first + 1] = static_cast<float>(0.9 * limit);        // inside: kept
    const FrameStatus st = rec.reconstruct(bad);
    if (k == 3) {
      EXPECT_TRUE(clean.flag_subaperture(1, 4));
    }
    if (k == 5) {
      EXPECT_TRUE(clean.flag_subaperture(1, 2));
    }
    const FrameStatus cs = clean.reconstruct(k == 6 ? bad : frames[k]);
    EXPECT_EQ(st.outlier_subapertures, k == 3 || k == 5 ? 1 : 0) << "frame " << k;
    EXPECT_EQ(cs.outlier_subapertures, 0);
    EXPECT_TRUE(st.ok());
    ASSERT_EQ(rec.layers(), clean.layers()) << "frame " << k;
  }
  // The range: a slope inside outlier_sigma rms but beyond max_slope_rad is rejected.
  ReconstructorOptions ranged;
  ranged.outlier_sigma = 0;  // the rms test off
  ranged.max_slope_rad = 5e-6;
  Reconstructor<float> r2(g, ranged);
  Vec<float> f = frames[0];
  f[0] = 6e-6f;
  f[1] = -4e-6f;
  EXPECT_EQ(r2.reconstruct(f).outlier_subapertures, 1);
  // Bad options are refused before anything is built.
  for (double bad :
       {-1.0, std::numeric_limits<double>::infinity(), std::numeric_limits<double>::quiet_NaN()}) {
    ReconstructorOptions o;
    o.outlier_sigma = bad;
    EXPECT_THROW(Reconstructor<float>(g, o), std::invalid_argument);
    o = {};
    o.max_slope_rad = bad;
    EXPECT_THROW(Reconstructor<float>(g, o), std::invalid_argument);
  }
}

// The expected slope rms of a WFS: the G-tilt of the model turbulence over a subaperture
// (Kolmogorov, an upper estimate under a finite outer scale) and the noise; the simulated
// slopes (von Karman, L0 = 30 m, 4 samples per subaperture side) stay below it and near it.
TEST(Reconstructor, ExpectedSlopeRmsBoundsTheSimulatedSlopes) {
  const SystemGeometry g = test::small_geometry({"wfs_defaults.noise.sigma_rad=1e-10"});
  sim::ScreenOptions so;
  so.duration_s = 200 / g.frame_rate_hz();
  double sum = 0, count = 0;
  for (std::uint64_t seed = 1; seed <= 6; ++seed) {
    const sim::FrozenFlowAtmosphere atm(test::atmosphere_of(g), g, seed, so);
    const sim::ShTelemetry wfs(g, atm, 4, seed, false);
    Eigen::VectorXd s(g.n_slopes());
    for (int k = 0; k < 200; k += 10) {
      wfs.frame(wfs.frame_time(k), s);
      const Eigen::VectorXd ngs = s.segment(0, g.wfs()[0].n_slopes());
      sum += ngs.squaredNorm();
      count += double(ngs.size());
    }
  }
  const double measured = std::sqrt(sum / count), expected = expected_slope_rms(g, 0);
  std::printf("slope rms: simulated %.3g rad, expected (Kolmogorov G-tilt) %.3g rad\n", measured,
              expected);
  EXPECT_LT(measured, expected);
  EXPECT_GT(measured, 0.5 * expected);
  // The LGS (cone factor < 1 on the upper layer) expects less than the NGS.
  EXPECT_LT(expected_slope_rms(g, 2), expected_slope_rms(g, 0));
}

// A burst of finite garbage (20 frames of 0.01 rad slopes) is rejected whole: those frames
// are held (no solve; the solution stays), and they never enter the multi time-step history
// as data: every later frame is bit for bit that of a run in which the 20 frames were missing
// (not finite). Against a run that never lost the frames, the relative rms difference of the
// science output over windows of 20 frames stays bounded (3-32% on this case with 2 iterations
// per frame, the build's rounding deciding where): it is the warm-started solver's memory in
// the modes it barely corrects, which does not fade (docs/robustness.md), so no frame count of
// recovery is asserted.
TEST(Reconstructor, ABurstOfGarbageIsHeldAndLeavesWhatMissingFramesLeave) {
  const SystemGeometry g = test::small_geometry();
  Reconstructor<float> rec(g, {}), missing(g, {}), clean(g, {});
  const int burst_start = 200, burst = 20, total = 400, window = 20;
  const auto frames = telemetry<float>(g, total);
  const Vec<float> nan =
      Vec<float>::Constant(g.n_slopes(), std::numeric_limits<float>::quiet_NaN());
  std::vector<double> windows;  // relative rms difference to the clean run, per window
  double diff2 = 0, clean2 = 0;
  for (int k = 0; k < total; ++k) {
    const bool garbage = k >= burst_start && k < burst_start + burst;
    Vec<float> in = frames[k];
    if (garbage)
      for (Index i = 0; i < in.size(); ++i) in[i] = (i % 3 == 0 ? -0.01f : 0.01f);
    const Vec<float> before = rec.layers();
    const FrameStatus st = rec.reconstruct(in);
    const FrameStatus sm = missing.reconstruct(garbage ? nan : frames[k]);
    clean.reconstruct(frames[k]);
    if (garbage) {
      EXPECT_TRUE(st.held) << k;
      EXPECT_TRUE(sm.held) << k;
      EXPECT_EQ(st.iterations, 0);
      EXPECT_EQ(st.outlier_subapertures, g.n_slopes() / 2);
      ASSERT_EQ(rec.layers(), before);
    } else {
      EXPECT_FALSE(st.held) << k;
      EXPECT_EQ(st.outlier_subapertures, 0) << k;
    }
    ASSERT_EQ(rec.layers(), missing.layers()) << "frame " << k;
    ASSERT_EQ(rec.science(0), missing.science(0)) << "frame " << k;
    if (k >= burst_start + burst) {
      diff2 += (rec.science(0) - clean.science(0)).squaredNorm();
      clean2 += clean.science(0).squaredNorm();
      if ((k + 1 - burst_start - burst) % window == 0) {
        windows.push_back(std::sqrt(diff2 / clean2));
        diff2 = clean2 = 0;
      }
    }
  }
  std::printf("relative rms difference to the clean run, windows of %d frames after the burst:",
              window);
  for (double w : windows) std::printf(" %.3f", w);
  std::printf("\n");
  ASSERT_EQ(windows.size(), std::size_t((total - burst_start - burst) / window));
  for (double w : windows) EXPECT_LT(w, 0.5);  // bounded: the difference does not grow
}

// A solution beyond the plausible rms (outlier test off, so 1e-2 rad slopes reach the
// solver) is refused: the previous one stays, the status says why, and the frame leaves the
// history, so the later frames are those of a run in which it held nothing.
TEST(Reconstructor, AnImplausibleSolutionIsRefusedAndNotReplayed) {
  const SystemGeometry g = test::small_geometry();  // one previous step, 3 frames back
  ReconstructorOptions o;
  o.outlier_sigma = 0;
  Reconstructor<float> rec(g, o), ref(g, o);
  const auto frames = telemetry<float>(g, 12);
  const Vec<float> huge = Vec<float>::Constant(g.n_slopes(), 1e-2f);
  const Vec<float> nan =
      Vec<float>::Constant(g.n_slopes(), std::numeric_limits<float>::quiet_NaN());
  for (int k = 0; k < 12; ++k) {
    const Vec<float> before = rec.layers();
    const FrameStatus st = rec.reconstruct(k == 5 ? huge : frames[k]);
    const FrameStatus rs = ref.reconstruct(k == 5 ? nan : frames[k]);
    if (k == 5) {
      EXPECT_EQ(st.solver, PcgStatus::kImplausible);
      EXPECT_FALSE(st.ok());
      EXPECT_EQ(rec.layers(), before);
      EXPECT_TRUE(rs.held);
    } else {
      EXPECT_TRUE(st.ok()) << k;
    }
    ASSERT_EQ(rec.layers(), ref.layers()) << "frame " << k;  // frame 8 would replay frame 5
  }
}

// Float refuses a slope noise below kMinFloatSigmaRad (the weights would exceed what its
// normal equations resolve: a silent wrong answer), naming the WFS; double takes it; an
// update below the configuration's bound is refused for both.
TEST(Reconstructor, FloatRefusesANoiseItCannotResolve) {
  GeometryConfig c = test::small_geometry().config();
  c.wfs[1].noise.sigma_rad = 1e-12;
  const SystemGeometry g(c);
  try {
    Reconstructor<float> rec(g, {});
    ADD_FAILURE() << "accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("wfs[1].noise.sigma_rad: got 1e-12"), std::string::npos)
        << e.what();
  }
  EXPECT_NO_THROW(Reconstructor<double>(g, {}));
  Reconstructor<float> rec(test::small_geometry(), {});
  EXPECT_THROW(rec.update_noise({1e-7, 1e-12, 1e-7}), std::invalid_argument);
  EXPECT_THROW(rec.update_noise({1e-7, 1e-2, 1e-7}), std::invalid_argument);
  EXPECT_NO_THROW(rec.update_noise({1e-7, 1e-10, 1e-7}));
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

// Start frames (ReconstructorOptions::start_iterations, start_preconditioner): the cold first
// frame and the first whose history holds every offset run their own count with their own
// preconditioner, and so does the first frame after a reset; the others the frame's count.
TEST(Reconstructor, StartFramesRunTheirOwnIterationsAndPreconditioner) {
  const SystemGeometry g = test::small_geometry();
  ASSERT_EQ(g.n_offsets(), 2);
  ReconstructorOptions o;
  o.threads = 2;
  o.iterations = 2;
  o.start_iterations = 7;
  o.start_preconditioner = PreconditionerKind::kTwoLevel;
  Reconstructor<double> rec(g, o);
  ReconstructorOptions first_only = o;
  first_only.iterations = 7;
  first_only.start_iterations = 0;
  first_only.preconditioner = PreconditionerKind::kTwoLevel;
  first_only.start_preconditioner.reset();
  Reconstructor<double> same(g, first_only);
  const int depth = g.offsets_frames().back();
  const auto frames = telemetry<double>(g, 2 * depth + 6);
  for (int round = 0; round < 2; ++round) {
    bool filled = false;
    for (int k = 0; k < int(frames.size()); ++k) {
      const FrameStatus s = rec.reconstruct(frames[k]);
      ASSERT_TRUE(s.ok());
      const bool expected = k == 0 || (!filled && s.offsets_used == g.n_offsets());
      filled = filled || s.offsets_used == g.n_offsets();
      EXPECT_EQ(s.start_frame, expected) << "round " << round << " frame " << k;
      EXPECT_EQ(s.iterations, expected ? 7 : 2) << "round " << round << " frame " << k;
      if (round == 0 && k == 0) {
        // The start frame is the fd-coarse solve of 7 iterations, bit for bit.
        ASSERT_TRUE(same.reconstruct(frames[0]).ok());
        EXPECT_EQ((rec.layers() - same.layers()).cwiseAbs().maxCoeff(), 0.0);
      }
    }
    EXPECT_TRUE(filled);
    rec.reset();
  }
  for (int bad : {-1, kMaxIterations + 1}) {
    ReconstructorOptions b = o;
    b.start_iterations = bad;
    try {
      Reconstructor<double> r(g, b);
      ADD_FAILURE() << bad << " accepted";
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find("start_iterations: got " + std::to_string(bad)),
                std::string::npos)
          << e.what();
    }
  }
}

// Per-layer coarse spacings reach fd-coarse: the same spacing on every layer is coarse_spacing
// bit for bit, another list another solution; a bad value or count is refused.
TEST(Reconstructor, CoarseLayerSpacingsReachTheTwoLevelPreconditioner) {
  const SystemGeometry g = test::small_geometry();
  ReconstructorOptions o;
  o.threads = 2;
  o.preconditioner = PreconditionerKind::kTwoLevel;
  o.coarse_spacing = 3;
  ReconstructorOptions listed = o;
  listed.coarse_spacing = 4;
  listed.coarse_layer_spacings.assign(std::size_t(g.n_layers()), 3);
  ReconstructorOptions mixed = listed;
  mixed.coarse_layer_spacings[0] = 2;
  Reconstructor<double> uniform(g, o), same(g, listed), other(g, mixed);
  const auto frames = telemetry<double>(g, 3);
  for (const auto& f : frames) {
    ASSERT_TRUE(uniform.reconstruct(f).ok());
    ASSERT_TRUE(same.reconstruct(f).ok());
    ASSERT_TRUE(other.reconstruct(f).ok());
  }
  EXPECT_EQ((uniform.layers() - same.layers()).cwiseAbs().maxCoeff(), 0.0);
  EXPECT_GT((uniform.layers() - other.layers()).cwiseAbs().maxCoeff(), 0.0);
  ReconstructorOptions bad = listed;
  bad.coarse_layer_spacings[1] = kMaxCoarseSpacing + 1;
  try {
    Reconstructor<double> r(g, bad);
    ADD_FAILURE() << "accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("ReconstructorOptions::coarse_layer_spacings[1]: got " +
                                         std::to_string(kMaxCoarseSpacing + 1)),
              std::string::npos)
        << e.what();
  }
  bad.coarse_layer_spacings.assign(std::size_t(g.n_layers()) + 1, 3);
  EXPECT_THROW(Reconstructor<double>(g, bad), std::invalid_argument);
}

// With the previous solution as the start, the first residual b - A x0 is carried from the
// last frame's recurrence. In double it stays the true residual to rounding, and it is dropped
// whenever A changes: the first frames (beams joining as the history deepens), a flagged
// subaperture, a NaN, the frame after them (the flags end), a held frame of garbage, an update
// and a reset. A carried
// A x of the old weights would be off by the changed blocks' share of A x, far above 1e-9.
TEST(Reconstructor, TheCarriedResidualIsTheTrueOneAndEndsWhenAChanges) {
  const SystemGeometry g = test::small_geometry();  // offsets {0, 3}
  ReconstructorOptions recompute, carried;
  recompute.residual_period = 1;
  carried.residual_period = kMaxResidualPeriod;
  Reconstructor<double> a(g, recompute), b(g, carried);
  const auto frames = telemetry<double>(g, 60);
  for (int k = 0; k < int(frames.size()); ++k) {
    Vec<double> f = frames[std::size_t(k)];
    if (k == 20 || k == 21) {
      ASSERT_TRUE(a.flag_subaperture(1, 7));
      ASSERT_TRUE(b.flag_subaperture(1, 7));
    }
    if (k == 30) f[g.wfs_slope_offset(2) + 5] = std::numeric_limits<double>::quiet_NaN();
    if (k == 35) f.setConstant(0.01);  // every subaperture an outlier: held
    if (k == 40) {
      a.update_wind({3.0, -2.0}, {1.0, 4.0});
      b.update_wind({3.0, -2.0}, {1.0, 4.0});
    }
    if (k == 50) {
      a.reset();
      b.reset();
    }
    const FrameStatus sa = a.reconstruct(f), sb = b.reconstruct(f);
    ASSERT_TRUE(sa.ok() && sb.ok()) << "frame " << k;
    ASSERT_EQ(sa.held, k == 35) << "frame " << k;
    ASSERT_EQ(sb.held, k == 35) << "frame " << k;
    ASSERT_LE((a.layers() - b.layers()).norm(), 1e-9 * a.layers().norm()) << "frame " << k;
  }
  ReconstructorOptions bad;
  for (int period : {0, -1, kMaxResidualPeriod + 1}) {
    bad.residual_period = period;
    EXPECT_THROW(Reconstructor<double>(g, bad), std::invalid_argument) << period;
  }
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
  // A wind whose footprints leave the grids is refused and changes nothing, as is one beyond
  // the configuration's bound (200 m/s), before any footprint is computed from it.
  EXPECT_THROW(rec.update_wind({199.0, 0.0}, {0.0, 0.0}), std::invalid_argument);
  EXPECT_THROW(rec.update_wind({1e300, 0.0}, {0.0, 0.0}), std::invalid_argument);
  EXPECT_FALSE(rec.reconstruct(frames[7]).model_updated);
  EXPECT_THROW(rec.update_profile({0.5}), std::invalid_argument);
  EXPECT_THROW(rec.update_noise({-1.0, 1.0, 1.0}), std::invalid_argument);
}

TEST(Reconstructor, ElongatedSpotsTakeNoRmsUpdate) {
  // An LGS with elongated spots has a 2x2 covariance per subaperture from its detector
  // model: one rms cannot replace it, so an update may only give its own rms back.
  const SystemGeometry g = test::small_geometry(
      {"wfs.2.noise={photons: 700, read_noise_e: 3, window_pixels: 8, elongation: "
       "{sodium_altitude_km: 20, sodium_half_width_km: 1, launch_x_m: 1.5}}"});
  ASSERT_TRUE(g.wfs()[2].elongated());
  Reconstructor<float> rec(g, {});
  const double own = g.wfs()[2].noise.sigma_rad;
  try {
    rec.update_noise({2e-7, 2e-7, 2.0 * own});
    ADD_FAILURE() << "accepted a new rms for elongated spots";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("sigma_rad[2]: got "), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("its spots are elongated"), std::string::npos) << e.what();
  }
  const auto frames = telemetry<float>(g, 2);
  EXPECT_FALSE(rec.reconstruct(frames[0]).model_updated);  // the refusal changed nothing
  rec.update_noise({2e-7, 2e-7, own});
  EXPECT_TRUE(rec.reconstruct(frames[1]).model_updated);
  EXPECT_EQ(rec.geometry().wfs()[0].noise.sigma_rad, 2e-7);
  ASSERT_TRUE(rec.geometry().wfs()[2].elongated());
  EXPECT_EQ(rec.geometry().wfs()[2].noise_covariance[0].xx, g.wfs()[2].noise_covariance[0].xx);
}

}  // namespace
}  // namespace tomo
