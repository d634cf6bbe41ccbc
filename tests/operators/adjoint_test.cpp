// Dot-product tests for every operator, in float and double, on NGS and LGS geometries with
// non-integer footprint positions and wind shifts, at one and two grid points per subaperture.
#include <gtest/gtest.h>

#include "operators/forward_model.hpp"
#include "operators/laplacian.hpp"
#include "operators/noise_weight.hpp"
#include "operators/normal_operator.hpp"
#include "operators/ray_trace.hpp"
#include "operators/sh_gradient.hpp"
#include "tests/support/dot_test.hpp"
#include "tests/support/test_geometry.hpp"

namespace tomo {
namespace {

template <class T>
class AdjointTest : public ::testing::Test {};
using Scalars = ::testing::Types<float, double>;
TYPED_TEST_SUITE(AdjointTest, Scalars);

// The small case three ways, and with elongated spots on its LGS (full 2x2 noise blocks).
std::vector<SystemGeometry> geometries() {
  return {test::small_geometry(), test::small_geometry({"reconstruction.oversampling=2"}),
          test::small_geometry(test::kConeCoordinates),
          test::small_geometry({"wfs.2.noise={photons: 700, read_noise_e: 3, window_pixels: 8, "
                                "elongation: {sodium_altitude_km: 20, sodium_half_width_km: 1, "
                                "launch_x_m: 1.5}}"})};
}

TYPED_TEST(AdjointTest, RayTraceEveryBeam) {
  using T = TypeParam;
  for (const SystemGeometry& g : geometries()) {
    for (int w = 0; w < g.n_wfs(); ++w) {
      for (int k = 0; k < g.n_offsets(); ++k) {
        const RayTrace<T> h(g, g.wfs()[w].nodes(g.oversampling()), g.wfs()[w].star, g.offset_s(k));
        EXPECT_LE(test::dot_test_mismatch(h, 10 * w + k), test::dot_tolerance<T>())
            << "wfs " << w << " offset " << k << " os " << g.oversampling();
      }
    }
    // Science direction (NGS geometry, tau = 0).
    const RayTrace<T> hs(g, g.wfs()[0].nodes(g.oversampling()), GuideStar{g.science()[0]}, 0.0);
    EXPECT_LE(test::dot_test_mismatch(hs), test::dot_tolerance<T>());
  }
}

TYPED_TEST(AdjointTest, Gradient) {
  using T = TypeParam;
  for (const SystemGeometry& g : geometries()) {
    const ShGradient<T> grad(g.wfs()[0], g.oversampling());
    EXPECT_LE(test::dot_test_mismatch(grad, 3), test::dot_tolerance<T>());
  }
  for (int os : {2, 3}) {  // amplitude-weighted cells
    const SystemGeometry g =
        test::small_geometry({"reconstruction.oversampling=" + std::to_string(os),
                              test::amplitude_override("wfs.0.pupil_amplitude", 4, 2)});
    const ShGradient<T> grad(g.wfs()[0], os);
    EXPECT_LE(test::dot_test_mismatch(grad, 3), test::dot_tolerance<T>());
  }
}

TYPED_TEST(AdjointTest, NoiseWeightWithElongatedBlocks) {
  using T = TypeParam;
  const SystemGeometry g = test::small_geometry();
  NoiseWeight<T> wgt(g.wfs()[2]);
  for (Index s = 0; s < wgt.n_valid(); ++s)
    wgt.set_elongated(s, 2e-7 * double(1 + s), 1e-7, 0.3 * double(s));
  const double m = test::dot_test_mismatch(wgt, 4);
  EXPECT_LE(m, test::dot_tolerance<T>());
  // The blocks the geometry gives an elongated LGS.
  const SystemGeometry e = geometries().back();
  ASSERT_TRUE(e.wfs()[2].elongated());
  EXPECT_LE(test::dot_test_mismatch(NoiseWeight<T>(e.wfs()[2]), 5), test::dot_tolerance<T>());
}

TYPED_TEST(AdjointTest, Laplacian) {
  using T = TypeParam;
  for (const SystemGeometry& g : geometries()) {
    const Laplacian<T> lap(g);
    EXPECT_LE(test::dot_test_mismatch(lap, 5), test::dot_tolerance<T>());
  }
}

TYPED_TEST(AdjointTest, ForwardModelStacked) {
  using T = TypeParam;
  for (const SystemGeometry& g : geometries()) {
    const ForwardModel<T> m(g, 2);
    EXPECT_LE(test::dot_test_mismatch(m, 6), test::dot_tolerance<T>());
  }
}

TYPED_TEST(AdjointTest, NormalOperatorIsSelfAdjoint) {
  using T = TypeParam;
  for (const SystemGeometry& g : geometries()) {
    const NormalOperator<T> a(g, 2);
    // The relative mismatch of a symmetric operator with entries spanning many decades is
    // limited by the accumulation of its terms: allow the precision's tolerance.
    EXPECT_LE(test::dot_test_mismatch(a, 7), test::dot_tolerance<T>());
  }
}

}  // namespace
}  // namespace tomo
