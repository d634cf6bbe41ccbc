// A user of the installed C++ engine: a geometry from a preset, the real-time reconstructor on
// a few frames of made-up slopes, and its outputs checked for size and finiteness.
#include <cmath>
#include <cstdio>

#include "core/config.hpp"
#include "engine/reconstructor.hpp"

int main() {
  const tomo::SystemGeometry g = tomo::load_config("small");
  tomo::Reconstructor<float> rec(g, {.iterations = 3, .threads = 1});
  tomo::Vec<float> slopes(g.n_slopes());
  for (int k = 0; k < 5; ++k) {
    for (tomo::Index i = 0; i < slopes.size(); ++i)
      slopes[i] = 1e-6f * std::sin(0.37f * float(i) + 0.9f * float(k));
    const tomo::FrameStatus s = rec.reconstruct(slopes);
    if (!s.ok()) {
      std::printf("frame %d: %s\n", k, tomo::to_string(s.solver));
      return 1;
    }
  }
  if (rec.layers().size() != g.n_unknowns() || !rec.layers().allFinite() ||
      rec.layers().norm() == 0.0f) {
    std::printf("unexpected layers\n");
    return 1;
  }
  std::printf("reconstructed %td unknowns of '%s' from %td slopes\n", g.n_unknowns(),
              g.name().c_str(), g.n_slopes());
  return 0;
}
