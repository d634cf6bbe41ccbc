// The slope history: the ring of the last frames, the sanitising of non-finite and flagged
// subapertures, flags that hold for one frame, refused flag indices and the reset.
#include "engine/slope_history.hpp"

#include <gtest/gtest.h>

#include <climits>
#include <cmath>
#include <limits>

#include "tests/support/test_geometry.hpp"

namespace tomo {
namespace {

// A frame whose every slope is `value` plus its index / 1000 (to tell slopes apart).
std::vector<float> frame_of(const SlopeHistory<float>& h, float value) {
  std::vector<float> s(std::size_t(h.frame_slopes()));
  for (std::size_t i = 0; i < s.size(); ++i) s[i] = value + float(i) / 1000.0f;
  return s;
}

TEST(SlopeHistory, KeepsTheLastDepthFramesInOrder) {
  const SystemGeometry g = test::small_geometry({"time_offsets.dt_s=[0.02, 0.04]"});
  SlopeHistory<float> h(g);
  ASSERT_EQ(h.depth(), g.offsets_frames().back() + 1);
  ASSERT_EQ(h.depth(), 5);  // offsets 0, 2 and 4 frames at 100 Hz
  EXPECT_FALSE(h.has(0));
  for (int k = 0; k < 12; ++k) {  // more than twice round the ring
    const auto s = frame_of(h, float(k));
    (void)h.push(s.data());
    for (int back = 0; back < h.depth(); ++back) {
      EXPECT_EQ(h.has(back), back <= k) << "frame " << k << ", back " << back;
      if (back > k) continue;
      EXPECT_EQ(h.frame(back)[0], float(k - back));
      EXPECT_EQ(h.frame(back)[h.frame_slopes() - 1],
                float(k - back) + float(h.frame_slopes() - 1) / 1000.0f);
      for (Index v = 0; v < h.n_valid(); ++v) EXPECT_EQ(h.keep(back)[v], 1);
      for (int w = 0; w < g.n_wfs(); ++w) EXPECT_TRUE(h.all_kept(back, w));
    }
  }
}

TEST(SlopeHistory, DropsNonFiniteAndFlaggedSubaperturesOfThatFrameOnly) {
  const SystemGeometry g = test::small_geometry();
  SlopeHistory<float> h(g);
  const int w = 1;
  const Index nv = g.wfs()[w].n_valid();
  const Index first = h.wfs_slope_offset(w);
  auto s = frame_of(h, 1.0f);
  s[std::size_t(first + 2)] = std::numeric_limits<float>::quiet_NaN();      // x slope of subap 2
  s[std::size_t(first + nv + 3)] = std::numeric_limits<float>::infinity();  // y slope of 3
  ASSERT_TRUE(h.flag_subaperture(w, 0));
  ASSERT_TRUE(h.flag_wfs(2));
  const auto counts = h.push(s.data());
  EXPECT_EQ(counts.nonfinite_subapertures, 2);
  EXPECT_EQ(counts.flagged_subapertures, 1 + g.wfs()[2].n_valid());
  EXPECT_EQ(counts.flagged_wfs, 1);
  const float* f = h.frame(0);
  const unsigned char* keep = h.keep(0);
  for (Index v = 0; v < nv; ++v) {
    const bool dropped = v == 0 || v == 2 || v == 3;
    EXPECT_EQ(keep[h.wfs_valid_offset(w) + v], dropped ? 0 : 1) << v;
    // A dropped subaperture's two slopes are stored as zeros, the others as given.
    EXPECT_EQ(f[first + v], dropped ? 0.0f : s[std::size_t(first + v)]);
    EXPECT_EQ(f[first + nv + v], dropped ? 0.0f : s[std::size_t(first + nv + v)]);
  }
  for (Index v = 0; v < g.wfs()[2].n_valid(); ++v) EXPECT_EQ(keep[h.wfs_valid_offset(2) + v], 0);
  // all_kept: per WFS, whether no subaperture of the frame was dropped.
  for (int v = 0; v < g.n_wfs(); ++v) EXPECT_EQ(h.all_kept(0, v), v != w && v != 2) << v;
  // The flags held for that frame only; the first frame keeps its drops.
  const auto clean = frame_of(h, 2.0f);
  const auto next = h.push(clean.data());
  EXPECT_EQ(next.flagged_subapertures + next.nonfinite_subapertures + next.flagged_wfs, 0);
  for (Index v = 0; v < h.n_valid(); ++v) EXPECT_EQ(h.keep(0)[v], 1);
  EXPECT_EQ(h.keep(1)[h.wfs_valid_offset(w)], 0);
  for (int v = 0; v < g.n_wfs(); ++v) {
    EXPECT_TRUE(h.all_kept(0, v)) << v;
    EXPECT_EQ(h.all_kept(1, v), v != w && v != 2) << v;
  }
  // A dropped frame keeps nothing.
  h.drop_newest();
  for (int v = 0; v < g.n_wfs(); ++v) EXPECT_FALSE(h.all_kept(0, v)) << v;
}

// push splits the WFS over its threads: the counts, slopes and flags it stores do not depend
// on how many (one per WFS, more than the WFS, one).
TEST(SlopeHistory, PushOnSeveralThreadsStoresWhatOneThreadDoes) {
  const SystemGeometry g = test::small_geometry();
  ASSERT_GE(g.n_wfs(), 3);
  const std::vector<float> limits(std::size_t(g.n_wfs()), 1.5f);
  auto run = [&](int threads) {
    SlopeHistory<float> h(g);
    std::vector<SlopeHistory<float>::Counts> counts;
    for (int k = 0; k < 3; ++k) {
      auto s = frame_of(h, 1.0f);
      for (int w = 0; w < g.n_wfs(); ++w) {
        const Index first = h.wfs_slope_offset(w), nv = g.wfs()[w].n_valid();
        s[std::size_t(first + (k + w) % nv)] = std::numeric_limits<float>::quiet_NaN();
        s[std::size_t(first + nv + (2 * w + 1) % nv)] = 9.0f;  // an outlier
      }
      EXPECT_TRUE(h.flag_subaperture(k % g.n_wfs(), 1));
      if (k == 2) {
        EXPECT_TRUE(h.flag_wfs(1));
      }
      counts.push_back(h.push(s.data(), limits.data(), threads));
    }
    return std::pair{std::move(h), counts};
  };
  const auto [one, one_counts] = run(1);
  EXPECT_GT(one_counts[0].nonfinite_subapertures, 0);
  EXPECT_GT(one_counts[0].outlier_subapertures, 0);
  EXPECT_EQ(one_counts[2].flagged_wfs, 1);
  for (const int threads : {2, g.n_wfs(), 2 * g.n_wfs() + 1}) {
    const auto [h, counts] = run(threads);
    for (int k = 0; k < 3; ++k) {
      EXPECT_EQ(counts[k].nonfinite_subapertures, one_counts[k].nonfinite_subapertures);
      EXPECT_EQ(counts[k].flagged_subapertures, one_counts[k].flagged_subapertures);
      EXPECT_EQ(counts[k].flagged_wfs, one_counts[k].flagged_wfs);
      EXPECT_EQ(counts[k].outlier_subapertures, one_counts[k].outlier_subapertures);
      EXPECT_EQ(counts[k].kept, one_counts[k].kept);
    }
    for (int back = 0; back < 3 && back < h.depth(); ++back) {
      for (Index i = 0; i < h.frame_slopes(); ++i)
        ASSERT_EQ(h.frame(back)[i], one.frame(back)[i]) << threads << " threads, " << i;
      for (Index v = 0; v < h.n_valid(); ++v) ASSERT_EQ(h.keep(back)[v], one.keep(back)[v]);
      for (int w = 0; w < g.n_wfs(); ++w) EXPECT_EQ(h.all_kept(back, w), one.all_kept(back, w));
    }
  }
}

TEST(SlopeHistory, RefusesOutOfRangeFlagsAndFlagsNothing) {
  const SystemGeometry g = test::small_geometry();
  SlopeHistory<double> h(g);
  const int nv = g.wfs()[0].n_valid();
  for (auto [w, s] : {std::pair{-1, 0},
                      {g.n_wfs(), 0},
                      {0, -1},
                      {0, nv},
                      {INT_MAX, 0},
                      {0, INT_MAX},
                      {INT_MIN, INT_MIN},
                      {g.n_wfs() - 1, INT_MAX}})
    EXPECT_FALSE(h.flag_subaperture(w, s)) << w << ", " << s;
  EXPECT_FALSE(h.flag_wfs(-1));
  EXPECT_FALSE(h.flag_wfs(g.n_wfs()));
  EXPECT_FALSE(h.flag_wfs(INT_MAX));
  std::vector<double> s(std::size_t(h.frame_slopes()), 0.5);
  const auto counts = h.push(s.data());
  EXPECT_EQ(counts.flagged_subapertures, 0);
  EXPECT_EQ(counts.flagged_wfs, 0);
}

TEST(SlopeHistory, ResetForgetsEveryFrameButNotTheNextFlags) {
  const SystemGeometry g = test::small_geometry();
  SlopeHistory<float> h(g);
  const auto s = frame_of(h, 3.0f);
  for (int k = 0; k < 5; ++k) (void)h.push(s.data());
  ASSERT_TRUE(h.has(h.depth() - 1));
  ASSERT_TRUE(h.flag_subaperture(0, 1));
  h.reset();
  for (int back = 0; back < h.depth(); ++back) EXPECT_FALSE(h.has(back));
  const auto counts = h.push(s.data());
  EXPECT_TRUE(h.has(0));
  EXPECT_FALSE(h.has(1));
  EXPECT_EQ(counts.flagged_subapertures, 1);
  for (int back = 1; back < h.depth(); ++back) {  // the older slots were cleared
    for (Index i = 0; i < h.frame_slopes(); ++i) ASSERT_EQ(h.frame(back)[i], 0.0f);
    for (Index v = 0; v < h.n_valid(); ++v) ASSERT_EQ(h.keep(back)[v], 0);
    for (int w = 0; w < g.n_wfs(); ++w) ASSERT_FALSE(h.all_kept(back, w));
  }
}

}  // namespace
}  // namespace tomo
