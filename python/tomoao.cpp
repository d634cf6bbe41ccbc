// tomoao: the engine from Python (pybind11, numpy).
//
//   Geometry           a configuration (file, preset or YAML text, with key.path=value
//                      overrides): sizes, layer grids, WFS layouts, directions, and the
//                      simulated atmosphere
//   Reconstructor      the real-time reconstructor (float): reconstruct(slopes) on a float32
//                      array, layers and science OPD as numpy views, flags, updates
//   ForwardModel, RayTrace, ShGradient, NoiseWeight, Laplacian, NormalOperator
//                      the operators M (and its H and G per beam), C^-1, L and A (double)
//                      with matvec and rmatvec, as scipy.sparse.linalg.LinearOperator takes
//                      them, to_dense() for small cases, and NormalOperator.solve(b): the
//                      engine's FD-preconditioned CG
//   simulate           frozen-flow Shack-Hartmann telemetry and the true science OPD
//   analytic, moao, wind, slodar
//                      the paper's evaluations, returning what tomo's --json summaries hold
//                      (tools/summaries), lists of numbers as numpy arrays
//   ConfigError        a configuration error (a ValueError) naming the key, the value and
//                      what was expected (also as its key, value and expected attributes)
//
// Arrays in are checked, never converted: a float32 array of another dtype, length or layout is
// refused with a TypeError or ValueError, and nothing changes.
#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <algorithm>
#include <cstdint>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <stdexcept>
#include <string>
#include <vector>

#include "core/config.hpp"
#include "core/version.hpp"
#include "engine/pcg_solver.hpp"
#include "engine/reconstructor.hpp"
#include "io/fits.hpp"
#include "operators/forward_model.hpp"
#include "operators/laplacian.hpp"
#include "operators/linear_operator.hpp"
#include "operators/noise_weight.hpp"
#include "operators/normal_operator.hpp"
#include "operators/ray_trace.hpp"
#include "operators/sh_gradient.hpp"
#include "preconditioners/preconditioner.hpp"
#include "sim/atmosphere.hpp"
#include "sim/telemetry.hpp"
#include "tools/summaries/summaries.hpp"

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

Configuration load(const std::string& source, const std::vector<std::string>& overrides,
                   bool is_yaml) {
  // FITS valid-subaperture maps are read by the I/O layer (relative paths: from the file's
  // folder, or the current one for YAML text).
  return is_yaml ? parse_configuration(source, overrides, io::config_options())
                 : load_configuration(source, overrides, io::config_options());
}

py::dict layer_dict(const Layer& l) {
  py::dict d;
  d["altitude_m"] = l.altitude_m;
  d["cn2_fraction"] = l.cn2_fraction;
  d["wind_x_ms"] = l.wind_x_ms;
  d["wind_y_ms"] = l.wind_y_ms;
  return d;
}

// A JSON summary as Python objects: objects as dicts, arrays of numbers (or of booleans) as
// 1-D numpy arrays, arrays of equal-length arrays of numbers as 2-D ones, null as None.
py::object to_python(const nlohmann::json& j) {
  using T = nlohmann::json::value_t;
  switch (j.type()) {
    case T::null: return py::none();
    case T::boolean: return py::bool_(j.get<bool>());
    case T::number_integer: return py::int_(j.get<std::int64_t>());
    case T::number_unsigned: return py::int_(j.get<std::uint64_t>());
    case T::number_float: return py::float_(j.get<double>());
    case T::string: return py::str(j.get<std::string>());
    case T::object: {
      py::dict d;
      for (const auto& [key, value] : j.items()) d[py::str(key)] = to_python(value);
      return d;
    }
    case T::array: {
      const auto all = [&j](auto pred) {
        return !j.empty() && std::all_of(j.begin(), j.end(), pred);
      };
      const auto is_int = [](const nlohmann::json& v) { return v.is_number_integer(); };
      const auto is_number = [](const nlohmann::json& v) { return v.is_number(); };
      if (all(is_int)) {
        py::array_t<std::int64_t> a(py::ssize_t(j.size()));
        for (std::size_t i = 0; i < j.size(); ++i) a.mutable_data()[i] = j[i].get<std::int64_t>();
        return a;
      }
      if (all(is_number)) {
        py::array_t<double> a(py::ssize_t(j.size()));
        for (std::size_t i = 0; i < j.size(); ++i) a.mutable_data()[i] = j[i].get<double>();
        return a;
      }
      if (all([](const nlohmann::json& v) { return v.is_boolean(); })) {
        py::array_t<bool> a(py::ssize_t(j.size()));
        for (std::size_t i = 0; i < j.size(); ++i) a.mutable_data()[i] = j[i].get<bool>();
        return a;
      }
      const std::size_t cols = j.empty() || !j[0].is_array() ? 0 : j[0].size();
      if (cols > 0 && all([&](const nlohmann::json& row) {
            return row.is_array() && row.size() == cols &&
                   std::all_of(row.begin(), row.end(), [](const auto& v) { return v.is_number(); });
          })) {
        py::array_t<double> a({py::ssize_t(j.size()), py::ssize_t(cols)});
        for (std::size_t r = 0; r < j.size(); ++r)
          for (std::size_t c = 0; c < cols; ++c)
            a.mutable_data()[r * cols + c] = j[r][c].get<double>();
        return a;
      }
      py::list l;
      for (const auto& v : j) l.append(to_python(v));
      return l;
    }
    default: throw std::logic_error("to_python: a JSON value of an unexpected type");
  }
}

// Runs an evaluation of `c` without the GIL and returns its summary as Python objects, with
// the version, the commit and the resolved configuration as tomo's --json prints them.
template <class F>
py::object evaluate(const Configuration& c, F&& f) {
  nlohmann::json j;
  {
    py::gil_scoped_release release;
    j = f();
  }
  j["version"] = version();
  j["commit"] = commit();
  j["resolved_config"] = resolved_yaml(c);
  return to_python(j);
}

// An operator of the engine as scipy expects one: shape, dtype, matvec, rmatvec.
template <class Op>
void bind_operator(py::class_<Op>& c, const char* what) {
  c.def_property_readonly(
       "shape", [](const Op& op) { return py::make_tuple(op.rows(), op.cols()); }, "(rows, cols)")
      .def_property_readonly(
          "dtype", [](const Op&) { return py::dtype::of<double>(); }, "float64")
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
  m.attr("__version__") = version();
  m.attr("__commit__") = commit();

  static py::exception<ConfigError> config_error(m, "ConfigError", PyExc_ValueError);
  config_error.doc() =
      "A configuration error: the message names the key path, the value and what was expected, "
      "which are also its attributes key, value and expected.";
  py::register_exception_translator([](std::exception_ptr p) {
    try {
      if (p) std::rethrow_exception(p);
    } catch (const ConfigError& e) {
      py::object error = py::reinterpret_borrow<py::object>(config_error.ptr())(e.what());
      error.attr("key") = e.key();
      error.attr("value") = e.value();
      error.attr("expected") = e.expected();
      PyErr_SetObject(config_error.ptr(), error.ptr());
    }
  });
  m.def("presets", &preset_names, "the names of the embedded presets");

  py::class_<Configuration>(m, "Geometry", R"(A complete geometry of a tomographic AO system.

Geometry(source, overrides=[], yaml=False): `source` is a configuration file, the name of a
preset (tomoao.presets()) or, with yaml=True, YAML text; `overrides` are "key.path=value"
strings as tomo's --set takes them. Lengths in metres, angles in radians, times in seconds.
It holds the configuration's simulated atmosphere too (atmosphere), which simulate(), moao()
and wind() draw their telemetry from.)")
      .def(py::init(&load), py::arg("source"), py::arg("overrides") = std::vector<std::string>{},
           py::arg("yaml") = false)
      .def_property_readonly(
          "name", [](const Configuration& c) { return c.geometry.name(); },
          "the configuration's name")
      .def_property_readonly(
          "n_unknowns", [](const Configuration& c) { return c.geometry.n_unknowns(); },
          "unknowns of the stacked layers")
      .def_property_readonly(
          "n_slopes", [](const Configuration& c) { return c.geometry.n_slopes(); },
          "slopes of one frame")
      .def_property_readonly(
          "n_layers", [](const Configuration& c) { return c.geometry.n_layers(); },
          "reconstruction layers")
      .def_property_readonly(
          "n_wfs", [](const Configuration& c) { return c.geometry.n_wfs(); }, "wavefront sensors")
      .def_property_readonly(
          "frame_rate_hz", [](const Configuration& c) { return c.geometry.frame_rate_hz(); },
          "frames per second")
      .def_property_readonly(
          "time_offsets_frames", [](const Configuration& c) { return c.geometry.offsets_frames(); },
          "the time offsets, frames in the past (0 first)")
      .def_property_readonly(
          "layers",
          [](const Configuration& c) {
            const SystemGeometry& g = c.geometry;
            py::list out;
            for (int l = 0; l < g.n_layers(); ++l) {
              py::dict d = grid_dict(g.grids()[l]);
              for (auto item : layer_dict(g.layers()[l])) d[item.first] = item.second;
              d["first_unknown"] = g.layer_offset(l);
              out.append(d);
            }
            return out;
          },
          "per reconstruction layer: altitude, Cn2 fraction, wind and its grid")
      .def_property_readonly(
          "wfs",
          [](const Configuration& c) {
            const SystemGeometry& g = c.geometry;
            py::list out;
            for (int w = 0; w < g.n_wfs(); ++w) {
              const Wfs& s = g.wfs()[w];
              py::dict d;
              d["n_subapertures"] = s.n_subap;
              d["pitch_m"] = s.pitch_m;
              d["direction_rad"] = py::make_tuple(s.star.direction.x_rad, s.star.direction.y_rad);
              d["range_m"] = s.star.range_m;
              d["sigma_rad"] = s.noise.sigma_rad;
              // The noise covariance of each valid subaperture, rows (xx, xy, yy) rad^2.
              py::array_t<double> cov({py::ssize_t(s.n_valid()), py::ssize_t(3)});
              for (int v = 0; v < s.n_valid(); ++v) {
                const SlopeCovariance k = s.covariance(v);
                cov.mutable_at(v, 0) = k.xx;
                cov.mutable_at(v, 1) = k.xy;
                cov.mutable_at(v, 2) = k.yy;
              }
              d["noise_covariance"] = cov;
              d["elongated"] = s.elongated();
              py::array_t<std::uint8_t> valid({s.n_subap, s.n_subap});
              std::copy(s.valid.begin(), s.valid.end(), valid.mutable_data());
              d["valid"] = valid;
              d["valid_index"] =
                  py::array_t<int>(py::ssize_t(s.valid_index.size()), s.valid_index.data());
              d["first_slope"] = g.wfs_slope_offset(w);
              d["valid_from"] = !s.valid_map.empty()   ? "map"
                                : !s.amplitude.empty() ? "amplitude"
                                                       : "threshold";
              d["slope_order"] = to_string(s.slope_order.value_or(SlopeOrder::kXxyy));
              if (s.amplitude.empty()) {
                d["pupil_amplitude"] = py::none();
              } else {
                py::array_t<double> a({s.amplitude_side, s.amplitude_side});
                std::copy(s.amplitude.begin(), s.amplitude.end(), a.mutable_data());
                d["pupil_amplitude"] = a;
              }
              out.append(d);
            }
            return out;
          },
          "per WFS: subapertures, valid map (n x n, x fastest), guide star, first slope, pupil "
          "amplitude map (None: uniform)")
      .def_property_readonly(
          "science",
          [](const Configuration& c) {
            py::list out;
            for (const Direction& d : c.geometry.science())
              out.append(py::make_tuple(d.x_rad, d.y_rad));
            return out;
          },
          "the science directions (x, y), radians")
      .def_property_readonly(
          "resolved_yaml", [](const Configuration& c) { return resolved_yaml(c); },
          "the configuration as YAML with every override applied and every default filled in "
          "(tomo config): Geometry(g.resolved_yaml, yaml=True) is the same geometry, bit for "
          "bit")
      .def_property_readonly(
          "telescope",
          [](const Configuration& c) {
            py::dict d;
            d["diameter_m"] = c.geometry.telescope().diameter_m;
            d["obstruction_m"] = c.geometry.telescope().obstruction_m;
            return d;
          },
          "the telescope: diameter and central obstruction (metres)")
      .def_property_readonly(
          "atmosphere",
          [](const Configuration& c) {
            py::dict d;
            d["r0_m"] = c.atmosphere.r0_m;
            d["outer_scale_m"] = c.atmosphere.outer_scale_m;
            py::list layers;
            for (const Layer& l : c.atmosphere.layers) layers.append(layer_dict(l));
            d["layers"] = layers;
            return d;
          },
          "the simulated atmosphere: r0 (500 nm), outer scale and the true layers");

  py::class_<PyReconstructor>(m, "Reconstructor", R"(The real-time reconstructor (float).

Reconstructor(geometry, iterations=2, warm_start="previous", preconditioner="fd", threads=0,
fft_plan="estimate", fft_wisdom="", outlier_sigma=8, max_slope_rad=0, residual_period=64,
coarse_spacing=4, coarse_layer_spacings=[], start_iterations=0, start_preconditioner=""): a fixed
number of warm-started PCG iterations per frame,
nothing allocated per frame, outputs bit-identical to the C interface's on the same slopes and
options. warm_start: cold, previous or advected; preconditioner: fd, jacobi, none or fd-coarse; threads:
OpenMP threads (0: OpenMP's default); fft_plan: estimate or measure (FFTW's planner for the FD
preconditioner); fft_wisdom: an FFTW wisdom file the plans come from (and are added to);
outlier_sigma: a subaperture whose slope exceeds this many expected rms (noise and turbulence)
is left out of that frame (0: no such test); max_slope_rad: the same beyond this angle (0:
none); residual_period: frames between recomputations of the first residual, otherwise carried
from the last frame with the previous solution as the start (1: every frame); coarse_spacing:
fd-coarse's fine nodes between coarse nodes; coarse_layer_spacings: one such spacing per layer,
in the configuration's layer order, replacing coarse_spacing ([]: coarse_spacing on every
layer); start_iterations, start_preconditioner: the start
frames' (the cold one and the first whose history holds every offset) count (0: iterations) and
preconditioner ("": preconditioner).)")
      .def(py::init([](const Configuration& c, int iterations, const std::string& warm,
                       const std::string& preconditioner, int threads, const std::string& fft_plan,
                       const std::string& fft_wisdom, double outlier_sigma, double max_slope_rad,
                       int residual_period, int coarse_spacing,
                       const std::vector<int>& coarse_layer_spacings, int start_iterations,
                       const std::string& start_preconditioner) {
             ReconstructorOptions o;
             o.iterations = iterations;
             o.threads = threads;
             o.outlier_sigma = outlier_sigma;
             o.max_slope_rad = max_slope_rad;
             o.residual_period = residual_period;
             o.coarse_spacing = coarse_spacing;
             o.coarse_layer_spacings = coarse_layer_spacings;
             o.start_iterations = start_iterations;
             if (!start_preconditioner.empty()) {
               const auto k = parse_preconditioner(start_preconditioner);
               if (!k)
                 throw py::value_error("start_preconditioner: got '" + start_preconditioner +
                                       "', expected '' (the preconditioner) or " +
                                       kPreconditionerNames);
               o.start_preconditioner = *k;
             }
             if (fft_plan != "estimate" && fft_plan != "measure")
               throw py::value_error("fft_plan: got '" + fft_plan +
                                     "', expected estimate or "
                                     "measure");
             o.fourier.planning = {.measure = fft_plan == "measure", .wisdom_file = fft_wisdom};
             const auto start = parse_warm_start(warm);
             if (!start)
               throw py::value_error("warm_start: got '" + warm + "', expected " + kWarmStartNames);
             o.warm_start = *start;
             const auto kind = parse_preconditioner(preconditioner);
             if (!kind)
               throw py::value_error("preconditioner: got '" + preconditioner + "', expected " +
                                     kPreconditionerNames);
             o.preconditioner = *kind;
             return std::make_unique<PyReconstructor>(c.geometry, o);
           }),
           py::arg("geometry"), py::arg("iterations") = 2, py::arg("warm_start") = "previous",
           py::arg("preconditioner") = "fd", py::arg("threads") = 0,
           py::arg("fft_plan") = "estimate", py::arg("fft_wisdom") = "",
           py::arg("outlier_sigma") = ReconstructorOptions{}.outlier_sigma,
           py::arg("max_slope_rad") = 0.0,
           py::arg("residual_period") = ReconstructorOptions{}.residual_period,
           py::arg("coarse_spacing") = ReconstructorOptions{}.coarse_spacing,
           py::arg("coarse_layer_spacings") = std::vector<int>{}, py::arg("start_iterations") = 0,
           py::arg("start_preconditioner") = "")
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
            d["outlier_subapertures"] = st.outlier_subapertures;
            d["held"] = st.held;
            d["model_updated"] = st.model_updated;
            d["start_frame"] = st.start_frame;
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
          "science_grid", [](const PyReconstructor& r) { return grid_dict(r.rec.science_nodes()); },
          "the nodes of science(k): nx, ny, dx_m, x0_m, y0_m (row-major, x fastest)")
      .def_property_readonly(
          "frames", [](const PyReconstructor& r) { return r.rec.frames(); },
          "frames reconstructed since construction")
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

  py::class_<RayTrace<double>> ray(m, "RayTrace",
                                   "H of one beam: the stacked layers to the phase on its WFS's "
                                   "nodes (ForwardModel.ray_trace(beam))");
  bind_operator(ray, "H");
  py::class_<ShGradient<double>> grad(m, "ShGradient",
                                      "G of one WFS: the phase on its nodes to its slopes, x then "
                                      "y (ForwardModel.gradient(wfs))");
  bind_operator(grad, "G");
  py::class_<NoiseWeight<double>> nw(m, "NoiseWeight",
                                     "C_w^-1 of one WFS: the inverse noise covariance of its "
                                     "slopes, x then y (NoiseWeight(geometry, wfs))");
  nw.def(py::init([](const Configuration& c, int w) {
           if (w < 0 || w >= c.geometry.n_wfs())
             throw py::index_error("wfs: got " + std::to_string(w) + ", expected 0 <= wfs < " +
                                   std::to_string(c.geometry.n_wfs()));
           return std::make_unique<NoiseWeight<double>>(c.geometry.wfs()[w]);
         }),
         py::arg("geometry"), py::arg("wfs"));
  bind_operator(nw, "C^-1");

  py::class_<ForwardModel<double>> fm(m, "ForwardModel",
                                      R"(M: the stacked layers to the slopes of every WFS at every
time offset (ForwardModel(geometry, threads=0)). Beam b (a WFS at a time offset) holds rows
beam_slope_offset(b) onward: gradient(beam_wfs(b)) @ ray_trace(b).)");
  fm.def(py::init([](const Configuration& c, int threads) {
           check_threads(threads, "threads");
           return std::make_unique<ForwardModel<double>>(c.geometry, threads);
         }),
         py::arg("geometry"), py::arg("threads") = 0);
  bind_operator(fm, "M");
  const auto check_beam = [](const ForwardModel<double>& f, int b) {
    if (b < 0 || b >= f.n_beams())
      throw py::index_error("beam: got " + std::to_string(b) + ", expected 0 <= beam < " +
                            std::to_string(f.n_beams()));
  };
  fm.def_property_readonly("n_beams", &ForwardModel<double>::n_beams,
                           "beams: WFS (inner) at each time offset (outer)")
      .def(
          "beam_wfs",
          [check_beam](const ForwardModel<double>& f, int b) {
            check_beam(f, b);
            return f.beam_wfs(b);
          },
          py::arg("beam"), "the WFS of a beam")
      .def(
          "beam_offset",
          [check_beam](const ForwardModel<double>& f, int b) {
            check_beam(f, b);
            return f.beam_offset(b);
          },
          py::arg("beam"), "the time offset (its index in time_offsets_frames) of a beam")
      .def(
          "beam_slope_offset",
          [check_beam](const ForwardModel<double>& f, int b) {
            check_beam(f, b);
            return f.beam_slope_offset(b);
          },
          py::arg("beam"), "the first row of a beam's slopes in M")
      .def(
          "ray_trace",
          [check_beam](const ForwardModel<double>& f, int b) -> const RayTrace<double>& {
            check_beam(f, b);
            return f.ray(b);
          },
          py::arg("beam"), py::return_value_policy::reference_internal,
          "H of a beam (valid while the model lives)")
      .def(
          "gradient",
          [](const ForwardModel<double>& f, int w) -> const ShGradient<double>& {
            bool found = false;
            for (int b = 0; b < f.n_beams(); ++b) found = found || f.beam_wfs(b) == w;
            if (!found) throw py::index_error("wfs: got " + std::to_string(w) + ", out of range");
            return f.gradient(w);
          },
          py::arg("wfs"), py::return_value_policy::reference_internal,
          "G of a WFS (valid while the model lives)");
  py::class_<Laplacian<double>> lap(m, "Laplacian",
                                    "L: the Laplacian regulariser of every layer "
                                    "(Laplacian(geometry))");
  lap.def(py::init([](const Configuration& c) {
            return std::make_unique<Laplacian<double>>(c.geometry);
          }),
          py::arg("geometry"));
  bind_operator(lap, "L");
  py::class_<NormalOperator<double>> a(
      m, "NormalOperator",
      "A = M^T C^-1 M + L^T L + eps: the normal operator (NormalOperator(geometry, threads=0))");
  a.def(py::init([](const Configuration& c, int threads) {
          check_threads(threads, "threads");
          return std::make_unique<NormalOperator<double>>(c.geometry, threads);
        }),
        py::arg("geometry"), py::arg("threads") = 0);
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
          [](const NormalOperator<double>& op, const Configuration& c, const py::array& b,
             double rel_tolerance, int max_iterations) {
            const SystemGeometry& g = c.geometry;
            const auto in = vector_in<double>(b, op.cols(), "b");
            if (max_iterations < 1 || max_iterations > kMaxIterations)
              throw py::value_error("max_iterations: got " + std::to_string(max_iterations) +
                                    ", expected 1 to " + std::to_string(kMaxIterations));
            if (!(rel_tolerance >= 0 && rel_tolerance < 1))
              throw py::value_error("rel_tolerance: got " + format_number(rel_tolerance) +
                                    ", expected a number in [0, 1) (0: max_iterations "
                                    "iterations)");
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
          "the engine's FD-preconditioned CG on A x = b from zero, to a relative residual (0: "
          "max_iterations iterations)");

  m.def(
      "simulate",
      [](const Configuration& c, int frames, std::uint64_t seed, bool noise, int sim_oversampling,
         bool truth, const std::string& noise_draw) {
        const SystemGeometry& g = c.geometry;
        sim::NoiseDraw draw = sim::NoiseDraw::kGaussian;
        try {
          draw = sim::parse_noise_draw(noise_draw);
        } catch (const std::invalid_argument& e) {
          throw py::value_error(e.what());
        }
        if (frames < 1)
          throw py::value_error("frames: got " + std::to_string(frames) +
                                ", expected a positive count");
        if (sim_oversampling < 1 || sim_oversampling > sim::kMaxSimOversampling)
          throw py::value_error("sim_oversampling: got " + std::to_string(sim_oversampling) +
                                ", expected 1 to " + std::to_string(sim::kMaxSimOversampling));
        const Grid nodes = g.wfs()[0].nodes(g.oversampling());
        const auto n_sci = py::ssize_t(g.science().size());
        py::array_t<double> slopes({py::ssize_t(frames), py::ssize_t(g.n_slopes())});
        py::array_t<double> times(frames);
        py::array_t<double> science;
        if (truth)
          science = py::array_t<double>({py::ssize_t(frames), n_sci, py::ssize_t(nodes.size())});
        double* s = slopes.mutable_data();
        double* t = times.mutable_data();
        double* sci = truth ? science.mutable_data() : nullptr;
        {
          py::gil_scoped_release release;
          sim::ScreenOptions so;
          so.duration_s = frames / g.frame_rate_hz();
          const sim::FrozenFlowAtmosphere atm(c, seed, so);
          const sim::ShTelemetry wfs(g, atm, sim_oversampling, seed + 1, noise, draw);
          for (int k = 0; k < frames; ++k) {
            t[k] = wfs.frame_time(k);
            wfs.frame(t[k], Eigen::Map<Eigen::VectorXd>(s + Index(k) * g.n_slopes(), g.n_slopes()));
            for (py::ssize_t d = 0; truth && d < n_sci; ++d)
              wfs.science_phase(g.science()[std::size_t(d)], t[k], nodes,
                                Eigen::Map<Eigen::VectorXd>(
                                    sci + (Index(k) * n_sci + d) * nodes.size(), nodes.size()));
          }
        }
        py::dict out;
        out["slopes"] = slopes;
        out["times_s"] = times;
        if (truth) {
          out["science_opd"] = science;
          out["science_grid"] = grid_dict(nodes);
        }
        return out;
      },
      py::arg("geometry"), py::arg("frames"), py::arg("seed") = 1, py::arg("noise") = true,
      py::arg("sim_oversampling") = 2, py::arg("truth") = false,  // tomo run's
      py::arg("noise_draw") = "gaussian",
      R"(Frozen-flow Shack-Hartmann telemetry of the geometry's atmosphere, as tomo run simulates it.

noise_draw: "gaussian" draws each WFS's noise from its covariances (sigma_rad, or the 2x2 blocks
of elongated spots); "pixels" runs the centroider on Poisson spot images (every WFS needs a
detector model, noise.photons).

Returns {"slopes": (frames, n_slopes) float64 (radians, the engine's order: WFS after WFS, x
then y; .astype(numpy.float32) for Reconstructor.reconstruct), "times_s": (frames,)} and, with
truth=True, "science_opd": (frames, n_science, nodes) float64, the true OPD (metres) in each
science direction on "science_grid" (the nodes of Reconstructor.science). The same seed gives
the same telemetry; the noise uses seed + 1.)");

  const summary::AnalyticRequest analytic_defaults;
  m.def(
      "analytic",
      [](const Configuration& c, const std::string& regulariser, int threads) {
        return evaluate(c, [&] {
          return summary::analytic(c.geometry, {regulariser, threads, nullptr});
        });
      },
      py::arg("geometry"), py::arg("regulariser") = analytic_defaults.regulariser,
      py::arg("threads") = analytic_defaults.threads,
      R"(The analytic tomographic error (paper Eq. 2C-1) with dense matrices, as tomo analytic
--json: regulariser is laplacian, exact or both; small cases only (refused, naming the sizes,
beyond half the memory).)");

  const summary::MoaoRequest moao_defaults;
  m.def(
      "moao",
      [](const Configuration& c, int frames, int burn_in, int lag_frames, double wavelength_um,
         int fine_sampling, int iterations, const std::string& precision, int threads,
         double wind_error_parallel_ms, double wind_error_perpendicular_ms, std::uint64_t seed,
         int sim_oversampling, bool noise, const std::vector<double>& radii_arcsec, int azimuths,
         double angle0_deg, bool wind_from_estimate, double strehl_box_arcsec, double ee_box_arcsec,
         const std::string& noise_draw) {
        summary::MoaoRequest r;
        r.ee_box_arcsec = ee_box_arcsec;
        try {
          r.sim.noise_draw = sim::parse_noise_draw(noise_draw);
        } catch (const std::invalid_argument& e) {
          throw py::value_error(e.what());
        }
        r.strehl_box_arcsec = strehl_box_arcsec;
        r.sim.frames = frames;
        r.sim.burn_in = burn_in;
        r.sim.lag_frames = lag_frames;
        r.sim.fine_sampling = fine_sampling;
        r.sim.iterations = iterations;
        r.sim.threads = threads;
        r.sim.wind_error_parallel_ms = wind_error_parallel_ms;
        r.sim.wind_error_perpendicular_ms = wind_error_perpendicular_ms;
        r.sim.seed = seed;
        r.sim.sim_oversampling = sim_oversampling;
        r.sim.noise = noise;
        r.wavelength_um = wavelength_um;
        r.precision = precision;
        r.radii_arcsec = radii_arcsec;
        r.azimuths = azimuths;
        r.angle0_deg = angle0_deg;
        r.wind_from_estimate = wind_from_estimate;
        return evaluate(c, [&] { return summary::moao(c, r); });
      },
      py::arg("geometry"), py::arg("frames") = moao_defaults.sim.frames,
      py::arg("burn_in") = moao_defaults.sim.burn_in,
      py::arg("lag_frames") = moao_defaults.sim.lag_frames,
      py::arg("wavelength_um") = moao_defaults.wavelength_um,
      py::arg("fine_sampling") = moao_defaults.sim.fine_sampling,
      py::arg("iterations") = moao_defaults.sim.iterations,
      py::arg("precision") = moao_defaults.precision,
      py::arg("threads") = moao_defaults.sim.threads,
      py::arg("wind_error_parallel_ms") = moao_defaults.sim.wind_error_parallel_ms,
      py::arg("wind_error_perpendicular_ms") = moao_defaults.sim.wind_error_perpendicular_ms,
      py::arg("seed") = moao_defaults.sim.seed,
      py::arg("sim_oversampling") = moao_defaults.sim.sim_oversampling,
      py::arg("noise") = moao_defaults.sim.noise,
      py::arg("radii_arcsec") = moao_defaults.radii_arcsec,
      py::arg("azimuths") = moao_defaults.azimuths,
      py::arg("angle0_deg") = moao_defaults.angle0_deg,
      py::arg("wind_from_estimate") = moao_defaults.wind_from_estimate,
      py::arg("strehl_box_arcsec") = moao_defaults.strehl_box_arcsec,
      py::arg("ee_box_arcsec") = moao_defaults.ee_box_arcsec, py::arg("noise_draw") = "gaussian",
      R"(End-to-end MOAO: the Strehl ratio over the field of the single and the multi time-step
reconstructors on the same telemetry, as tomo moao --json (the same options, named as its
flags). threads bounds the reconstructors; the telemetry uses OpenMP's default.)");

  const summary::WindRequest wind_defaults;
  m.def(
      "wind",
      [](const Configuration& c, int frames, int burn_in, const std::vector<double>& delays_ms,
         int iterations, int threads, std::uint64_t seed, int sim_oversampling, bool noise) {
        summary::WindRequest r;
        r.est.frames = frames;
        r.est.burn_in = burn_in;
        r.est.iterations = iterations;
        r.est.threads = threads;
        r.est.seed = seed;
        r.est.sim_oversampling = sim_oversampling;
        r.est.noise = noise;
        r.delays_ms = delays_ms;
        return evaluate(c, [&] { return summary::wind(c, r); });
      },
      py::arg("geometry"), py::arg("frames") = wind_defaults.est.frames,
      py::arg("burn_in") = wind_defaults.est.burn_in,
      py::arg("delays_ms") = wind_defaults.delays_ms,
      py::arg("iterations") = wind_defaults.est.iterations,
      py::arg("threads") = wind_defaults.est.threads, py::arg("seed") = wind_defaults.est.seed,
      py::arg("sim_oversampling") = wind_defaults.est.sim_oversampling,
      py::arg("noise") = wind_defaults.est.noise,
      R"(Each reconstruction layer's wind from the temporal correlation of the reconstructed
layers, against the simulated wind, as tomo wind --json (the same options, named as its
flags).)");

  const summary::SlodarRequest slodar_defaults;
  m.def(
      "slodar",
      [](const Configuration& c, int frames, int realisations,
         const std::vector<double>& altitudes_km, double max_altitude_km, double band,
         bool auto_covariances, std::uint64_t seed, int sim_oversampling, bool noise) {
        summary::SlodarRequest r;
        r.sim.frames = frames;
        r.sim.realisations = realisations;
        r.sim.seed = seed;
        r.sim.sim_oversampling = sim_oversampling;
        r.sim.noise = noise;
        for (double km : altitudes_km) r.fit.altitudes_m.push_back(km * 1e3);
        r.fit.max_altitude_m = max_altitude_km * 1e3;
        r.fit.band_subapertures = band;
        r.fit.auto_covariances = auto_covariances;
        return evaluate(c, [&] { return summary::slodar(c, r); });
      },
      py::arg("geometry"), py::arg("frames") = slodar_defaults.sim.frames,
      py::arg("realisations") = slodar_defaults.sim.realisations,
      py::arg("altitudes_km") = std::vector<double>{},
      py::arg("max_altitude_km") = slodar_defaults.fit.max_altitude_m / 1e3,
      py::arg("band") = slodar_defaults.fit.band_subapertures,
      py::arg("auto_covariances") = slodar_defaults.fit.auto_covariances,
      py::arg("seed") = slodar_defaults.sim.seed,
      py::arg("sim_oversampling") = slodar_defaults.sim.sim_oversampling,
      py::arg("noise") = slodar_defaults.sim.noise,
      R"(The turbulence profile from the cross-covariances of the WFS slopes (SLODAR) on
simulated telemetry, on the fit's altitudes and fitted at the reconstruction layers, against
the simulated profile, as tomo slodar --json (the same options, named as its flags).)");
}
