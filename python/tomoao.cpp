// tomoao: the engine from Python (pybind11, numpy).
//
//   Geometry           a configuration (file, preset or YAML text, with key.path=value
//                      overrides): sizes, layer grids, WFS layouts, directions
//   Reconstructor      the real-time reconstructor (float): reconstruct(slopes) on a float32
//                      array, layers and science OPD as numpy views, flags, updates
//   ForwardModel, Laplacian, NormalOperator
//                      the operators M, L and A (double) with matvec and rmatvec, as
//                      scipy.sparse.linalg.LinearOperator takes them, to_dense() for small
//                      cases, and NormalOperator.solve(b): the engine's FD-preconditioned CG
//   ConfigError        a configuration error (a ValueError) naming the key, the value and
//                      what was expected
//
// Arrays in are checked, never converted: a float32 array of another dtype, length or layout is
// refused with a TypeError or ValueError, and nothing changes.
#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <memory>
#include <mutex>
#include <stdexcept>
#include <string>
#include <vector>

#include "core/config.hpp"
#include "engine/pcg_solver.hpp"
#include "engine/reconstructor.hpp"
#include "operators/forward_model.hpp"
#include "operators/laplacian.hpp"
#include "operators/linear_operator.hpp"
#include "operators/normal_operator.hpp"
#include "preconditioners/preconditioner.hpp"

namespace py = pybind11;
using namespace tomo;

namespace {

// A 1-D C-contiguous array of `n` values of T, or a clear error naming `what`.
template <class T>
Eigen::Map<const Vec<T>> vector_in(const py::array& a, Index n, const char* what) {
  if (!a.dtype().is(py::dtype::of<T>()))
    throw py::type_error(std::string(what) + ": got an array of dtype " +
                         std::string(py::str(a.dtype())) + ", expected " +
                         std::string(py::str(py::dtype::of<T>())));
  if (a.ndim() != 1 || a.shape(0) != n)
    throw py::value_error(std::string(what) + ": got shape " +
                          std::string(py::str(py::tuple(py::cast(
                              std::vector<py::ssize_t>(a.shape(), a.shape() + a.ndim()))))) +
                          ", expected (" + std::to_string(n) + ",)");
  if (!(a.flags() & py::array::c_style))
    throw py::value_error(std::string(what) + ": the array is not contiguous (pass "
                                              "numpy.ascontiguousarray of it)");
  return {static_cast<const T*>(a.data()), n};
}

// A read-only numpy view of `v`, kept alive by `owner`.
template <class T>
py::array view_of(const Vec<T>& v, py::handle owner) {
  py::array a(py::dtype::of<T>(), {py::ssize_t(v.size())}, {py::ssize_t(sizeof(T))}, v.data(),
              owner);
  a.attr("setflags")(py::arg("write") = false);
  return a;
}

template <class T>
py::array_t<T> copy_of(const Vec<T>& v) {
  py::array_t<T> a(v.size());
  std::copy(v.data(), v.data() + v.size(), a.mutable_data());
  return a;
}

py::dict grid_dict(const Grid& g) {
  py::dict d;
  d["nx"] = g.nx;
  d["ny"] = g.ny;
  d["dx_m"] = g.dx;
  d["x0_m"] = g.x0;
  d["y0_m"] = g.y0;
  return d;
}

SystemGeometry load(const std::string& source, const std::vector<std::string>& overrides,
                    bool is_yaml) {
  return is_yaml ? parse_config(source, overrides) : load_config(source, overrides);
}

// An operator of the engine as scipy expects one: shape, dtype, matvec, rmatvec.
template <class Op>
void bind_operator(py::class_<Op>& c, const char* what) {
  c.def_property_readonly(
       "shape", [](const Op& op) { return py::make_tuple(op.rows(), op.cols()); }, "(rows, cols)")
      .def_property_readonly("dtype", [](const Op&) { return py::dtype::of<double>(); })
      .def(
          "matvec",
          [what](const Op& op, const py::array& x) {
            const auto in = vector_in<double>(x, op.cols(), "x");
            Vec<double> out(op.rows());
            op.apply(in, out);  // with the GIL held: an operator's scratch serves one caller
            return copy_of(out);
          },
          py::arg("x"), (std::string(what) + " x (float64 arrays)").c_str())
      .def(
          "rmatvec",
          [what](const Op& op, const py::array& y) {
            const auto in = vector_in<double>(y, op.rows(), "y");
            Vec<double> out(op.cols());
            op.apply_adjoint(in, out);
            return copy_of(out);
          },
          py::arg("y"), (std::string("the adjoint of ") + what + " applied to y").c_str())
      .def(
          "to_dense", [](const Op& op) { return py::cast(Mat<double>(to_dense(op))); },
          "the operator as a dense matrix (small cases only)");
}

// The reconstructor of a Python object: its frames, flags and resets are serialised (the GIL
// is released while a frame runs, so two Python threads could otherwise enter it at once);
// updates are thread-safe in the engine itself. A view of the layers or the science OPD read
// on one thread while a frame runs on another may show a frame half written.
struct PyReconstructor {
  PyReconstructor(const SystemGeometry& g, const ReconstructorOptions& o) : rec(g, o) {}
  Reconstructor<float> rec;
  std::mutex mutex;
};

}  // namespace

PYBIND11_MODULE(tomoao, m) {
  m.doc() = "tomo: matrix-free multi time-step tomographic reconstruction for adaptive optics";
  m.attr("__version__") = TOMO_VERSION;

  static py::exception<ConfigError> config_error(m, "ConfigError", PyExc_ValueError);
  py::register_exception_translator([](std::exception_ptr p) {
    try {
      if (p) std::rethrow_exception(p);
    } catch (const ConfigError& e) {
      PyErr_SetString(config_error.ptr(), e.what());
    }
  });
  m.def("presets", &preset_names, "the names of the embedded presets");

  py::class_<SystemGeometry>(m, "Geometry", R"(A complete geometry of a tomographic AO system.

Geometry(source, overrides=[], yaml=False): `source` is a configuration file, the name of a
preset (tomoao.presets()) or, with yaml=True, YAML text; `overrides` are "key.path=value"
strings as tomo's --set takes them. Lengths in metres, angles in radians, times in seconds.)")
      .def(py::init(&load), py::arg("source"), py::arg("overrides") = std::vector<std::string>{},
           py::arg("yaml") = false)
      .def_property_readonly("name", &SystemGeometry::name)
      .def_property_readonly("n_unknowns", &SystemGeometry::n_unknowns,
                             "unknowns of the stacked layers")
      .def_property_readonly("n_slopes", &SystemGeometry::n_slopes, "slopes of one frame")
      .def_property_readonly("n_layers", &SystemGeometry::n_layers)
      .def_property_readonly("n_wfs", &SystemGeometry::n_wfs)
      .def_property_readonly("frame_rate_hz", &SystemGeometry::frame_rate_hz)
      .def_property_readonly("time_offsets_frames", &SystemGeometry::offsets_frames,
                             "the time offsets, frames in the past (0 first)")
      .def_property_readonly(
          "layers",
          [](const SystemGeometry& g) {
            py::list out;
            for (int l = 0; l < g.n_layers(); ++l) {
              py::dict d = grid_dict(g.grids()[l]);
              d["altitude_m"] = g.layers()[l].altitude_m;
              d["cn2_fraction"] = g.layers()[l].cn2_fraction;
              d["wind_x_ms"] = g.layers()[l].wind_x_ms;
              d["wind_y_ms"] = g.layers()[l].wind_y_ms;
              d["first_unknown"] = g.layer_offset(l);
              out.append(d);
            }
            return out;
          },
          "per reconstruction layer: altitude, Cn2 fraction, wind and its grid")
      .def_property_readonly(
          "wfs",
          [](const SystemGeometry& g) {
            py::list out;
            for (int w = 0; w < g.n_wfs(); ++w) {
              const Wfs& s = g.wfs()[w];
              py::dict d;
              d["n_subapertures"] = s.n_subap;
              d["pitch_m"] = s.pitch_m;
              d["direction_rad"] = py::make_tuple(s.star.direction.x_rad, s.star.direction.y_rad);
              d["range_m"] = s.star.range_m;
              d["sigma_rad"] = s.noise.sigma_rad;
              py::array_t<std::uint8_t> valid({s.n_subap, s.n_subap});
              std::copy(s.valid.begin(), s.valid.end(), valid.mutable_data());
              d["valid"] = valid;
              d["valid_index"] =
                  py::array_t<int>(py::ssize_t(s.valid_index.size()), s.valid_index.data());
              d["first_slope"] = g.wfs_slope_offset(w);
              out.append(d);
            }
            return out;
          },
          "per WFS: subapertures, valid map (n x n, x fastest), guide star, first slope")
      .def_property_readonly(
          "science",
          [](const SystemGeometry& g) {
            py::list out;
            for (const Direction& d : g.science()) out.append(py::make_tuple(d.x_rad, d.y_rad));
            return out;
          },
          "the science directions (x, y), radians");

  py::class_<PyReconstructor>(m, "Reconstructor", R"(The real-time reconstructor (float).

Reconstructor(geometry, iterations=2, warm_start="previous", preconditioner="fd", threads=0):
a fixed number of warm-started PCG iterations per frame, nothing allocated per frame, outputs
bit-identical to the C interface's on the same slopes and options.)")
      .def(py::init([](const SystemGeometry& g, int iterations, const std::string& warm,
                       const std::string& preconditioner, int threads) {
             ReconstructorOptions o;
             o.iterations = iterations;
             o.threads = threads;
             const auto start = parse_warm_start(warm);
             if (!start)
               throw py::value_error("warm_start: got '" + warm + "', expected " + kWarmStartNames);
             o.warm_start = *start;
             const auto kind = parse_preconditioner(preconditioner);
             if (!kind)
               throw py::value_error("preconditioner: got '" + preconditioner + "', expected " +
                                     kPreconditionerNames);
             o.preconditioner = *kind;
             return std::make_unique<PyReconstructor>(g, o);
           }),
           py::arg("geometry"), py::arg("iterations") = 2, py::arg("warm_start") = "previous",
           py::arg("preconditioner") = "fd", py::arg("threads") = 0)
      .def(
          "reconstruct",
          [](PyReconstructor& r, const py::array& slopes) {
            const auto s = vector_in<float>(slopes, r.rec.geometry().n_slopes(), "slopes");
            FrameStatus st;
            {
              py::gil_scoped_release release;
              const std::lock_guard<std::mutex> lock(r.mutex);
              st = r.rec.reconstruct(s);
            }
            py::dict d;
            d["frame"] = st.frame;
            d["ok"] = st.ok();
            d["solver"] = to_string(st.solver);
            d["iterations"] = st.iterations;
            d["offsets_used"] = st.offsets_used;
            d["nonfinite_subapertures"] = st.nonfinite_subapertures;
            d["flagged_subapertures"] = st.flagged_subapertures;
            d["flagged_wfs"] = st.flagged_wfs;
            d["model_updated"] = st.model_updated;
            return d;
          },
          py::arg("slopes"),
          "one frame: a float32 array of geometry.n_slopes slopes (radians, WFS after WFS, x "
          "then y); returns the frame status as a dict")
      .def_property_readonly(
          "layers",
          [](py::object self) {
            return view_of(self.cast<const PyReconstructor&>().rec.layers(), self);
          },
          "the reconstructed layers (float32, read-only view, valid until the next frame)")
      .def(
          "science",
          [](py::object self, int k) {
            const auto& rec = self.cast<const PyReconstructor&>().rec;
            if (k < 0 || k >= rec.n_science())
              throw py::index_error("science: got " + std::to_string(k) + ", expected 0 <= k < " +
                                    std::to_string(rec.n_science()));
            return view_of(rec.science(k), self);
          },
          py::arg("k"),
          "science direction k's OPD on the pupil nodes (float32 view, metres; science_grid)")
      .def_property_readonly(
          "science_grid", [](const PyReconstructor& r) { return grid_dict(r.rec.science_nodes()); })
      .def_property_readonly("frames", [](const PyReconstructor& r) { return r.rec.frames(); })
      .def(
          "flag_subaperture",
          [](PyReconstructor& r, int w, int s) {
            const std::lock_guard<std::mutex> lock(r.mutex);
            if (!r.rec.flag_subaperture(w, s))
              throw py::index_error("flag_subaperture: (wfs " + std::to_string(w) +
                                    ", subaperture " + std::to_string(s) + ") out of range");
          },
          py::arg("wfs"), py::arg("subaperture"), "drop a valid subaperture from the next frame")
      .def(
          "flag_wfs",
          [](PyReconstructor& r, int w) {
            const std::lock_guard<std::mutex> lock(r.mutex);
            if (!r.rec.flag_wfs(w))
              throw py::index_error("flag_wfs: " + std::to_string(w) + " out of range");
          },
          py::arg("wfs"), "drop a whole WFS from the next frame")
      .def(
          "reset",
          [](PyReconstructor& r) {
            const std::lock_guard<std::mutex> lock(r.mutex);
            r.rec.reset();
          },
          "forget the history and the solution")
      .def(
          "update_wind",
          [](PyReconstructor& r, const std::vector<double>& x, const std::vector<double>& y) {
            r.rec.update_wind(x, y);
          },
          py::arg("wind_x_ms"), py::arg("wind_y_ms"), "new layer winds, from the next frame")
      .def(
          "update_profile",
          [](PyReconstructor& r, const std::vector<double>& f) { r.rec.update_profile(f); },
          py::arg("cn2_fractions"), "new Cn2 fractions, from the next frame")
      .def(
          "update_noise",
          [](PyReconstructor& r, const std::vector<double>& s) { r.rec.update_noise(s); },
          py::arg("sigma_rad"), "new slope noise per WFS, from the next frame");

  py::class_<ForwardModel<double>> fm(m, "ForwardModel",
                                      "M: the stacked layers to the slopes of every WFS at every "
                                      "time offset (ForwardModel(geometry, threads=0))");
  fm.def(py::init<const SystemGeometry&, int>(), py::arg("geometry"), py::arg("threads") = 0);
  bind_operator(fm, "M");
  py::class_<Laplacian<double>> lap(m, "Laplacian",
                                    "L: the Laplacian regulariser of every layer "
                                    "(Laplacian(geometry))");
  lap.def(py::init<const SystemGeometry&>(), py::arg("geometry"));
  bind_operator(lap, "L");
  py::class_<NormalOperator<double>> a(
      m, "NormalOperator",
      "A = M^T C^-1 M + L^T L + eps: the normal operator (NormalOperator(geometry, threads=0))");
  a.def(py::init<const SystemGeometry&, int>(), py::arg("geometry"), py::arg("threads") = 0);
  bind_operator(a, "A");
  a.def(
       "rhs",
       [](const NormalOperator<double>& op, const py::array& s) {
         const auto in = vector_in<double>(s, op.model().rows(), "slopes");
         Vec<double> b(op.cols());
         op.rhs(in, b);
         return copy_of(b);
       },
       py::arg("slopes"), "b = M^T C^-1 s for the stacked slopes of all time offsets")
      .def(
          "solve",
          [](const NormalOperator<double>& op, const SystemGeometry& g, const py::array& b,
             double rel_tolerance, int max_iterations) {
            const auto in = vector_in<double>(b, op.cols(), "b");
            if (g.n_unknowns() != op.cols())
              throw py::value_error("geometry: " + std::to_string(g.n_unknowns()) +
                                    " unknowns, expected the operator's geometry (" +
                                    std::to_string(op.cols()) + ")");
            const Preconditioner<double> fd(g, op);
            Vec<double> x = Vec<double>::Zero(op.cols());
            PcgWorkspace<double> ws(op.cols());
            const PcgSummary sum =
                solve_pcg(op, fd, in, x, ws,
                          {.max_iterations = max_iterations, .rel_tolerance = rel_tolerance});
            py::dict d;
            d["x"] = copy_of(x);
            d["iterations"] = sum.iterations;
            d["rel_residual"] = sum.rel_residual;
            d["status"] = to_string(sum.status);
            return d;
          },
          py::arg("geometry"), py::arg("b"), py::arg("rel_tolerance") = 1e-10,
          py::arg("max_iterations") = 2000,
          "the engine's FD-preconditioned CG on A x = b from zero, to a relative residual");
}
