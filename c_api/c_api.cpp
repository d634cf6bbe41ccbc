// The C interface (c_api/tomo_c.h) over tomo::Reconstructor<float>.
//
// Every entry point checks its arguments before touching the reconstructor and catches every
// exception. Error messages go to fixed buffers (per handle, guarded by a mutex so that
// tomo_rtc_last_error may be called from any thread; per thread for creates and NULL
// handles), so reporting an error allocates nothing, on the real-time path included.
#include "c_api/tomo_c.h"

#include <algorithm>
#include <cmath>
#include <cstdarg>
#include <cstddef>
#include <cstdio>
#include <cstring>
#include <exception>
#include <memory>
#include <mutex>
#include <new>
#include <stdexcept>
#include <string>
#include <vector>

#include "core/config.hpp"
#include "engine/reconstructor.hpp"
#include "estimation/online.hpp"

static_assert(int(tomo::PcgStatus::kConverged) == TOMO_SOLVER_CONVERGED);
static_assert(int(tomo::PcgStatus::kIterationLimit) == TOMO_SOLVER_ITERATION_LIMIT);
static_assert(int(tomo::PcgStatus::kBreakdown) == TOMO_SOLVER_BREAKDOWN);
static_assert(int(tomo::PcgStatus::kNonFinite) == TOMO_SOLVER_NONFINITE);
static_assert(int(tomo::PcgStatus::kImplausible) == TOMO_SOLVER_IMPLAUSIBLE);

namespace {

constexpr std::size_t kMessageBytes = 2048;

}  // namespace

struct tomo_rtc {
  tomo_rtc(const tomo::SystemGeometry& g, const tomo::ReconstructorOptions& o)
      : rec(g, o),
        slopes(tomo::Vec<float>::Zero(g.n_slopes())),
        n_slopes(std::size_t(g.n_slopes())),
        n_unknowns(std::size_t(g.n_unknowns())),
        science_size(std::size_t(rec.science_nodes().size())),
        n_science(rec.n_science()),
        n_layers(g.n_layers()),
        n_wfs(g.n_wfs()),
        science_grid(rec.science_nodes()) {
    for (int w = 0; w < g.n_wfs(); ++w) {
      n_valid.push_back(g.wfs()[w].n_valid());
      first_slope.push_back(std::size_t(g.wfs_slope_offset(w)));
    }
  }

  tomo::Reconstructor<float> rec;
  tomo::Vec<float> slopes;  // the caller's frame, copied (allocated once)
  // The estimator thread (after rec: it is stopped before rec goes). Set and reset on the
  // real-time thread under estimator_mutex, which tomo_rtc_estimates takes to read it from
  // any thread; tomo_rtc_reconstruct, on the real-time thread, reads it without.
  std::unique_ptr<tomo::OnlineEstimator<float>> estimator;
  mutable std::mutex estimator_mutex;
  // Sizes fixed at creation (read from any thread).
  const std::size_t n_slopes, n_unknowns, science_size;
  const int n_science, n_layers, n_wfs;
  std::vector<int> n_valid;              // per WFS: valid subapertures
  std::vector<std::size_t> first_slope;  // per WFS: first slope in a frame
  const tomo::Grid science_grid;
  mutable std::mutex error_mutex;  // guards error
  mutable char error[kMessageBytes] = {};
};

namespace {

thread_local char t_create_error[kMessageBytes];  // failed creates, NULL handles
thread_local char t_error_copy[kMessageBytes];    // what tomo_rtc_last_error returns

using tomo::PreconditionerKind;
using tomo::WarmStart;

__attribute__((format(printf, 2, 3))) int fail_create(int code, const char* format, ...) noexcept {
  va_list args;
  va_start(args, format);
  std::vsnprintf(t_create_error, kMessageBytes, format, args);
  va_end(args);
  return code;
}

__attribute__((format(printf, 3, 4))) int fail(const tomo_rtc* rtc, int code, const char* format,
                                               ...) noexcept {
  va_list args;
  va_start(args, format);
  try {
    std::lock_guard<std::mutex> lock(rtc->error_mutex);
    std::vsnprintf(rtc->error, kMessageBytes, format, args);
  } catch (...) {  // std::system_error from the mutex: keep the code, lose the message
  }
  va_end(args);
  return code;
}

int null_handle(const char* function) noexcept {
  return fail_create(TOMO_ERR_ARGUMENT,
                     "%s: rtc: got NULL, expected a handle from tomo_rtc_create_from_file or "
                     "tomo_rtc_create_from_string",
                     function);
}

// Runs `body`, turning every exception into a code and a message (on the handle when there
// is one). std::invalid_argument gives `invalid_code`.
template <class F>
int guarded(const tomo_rtc* rtc, const char* function, int invalid_code, F&& body) noexcept {
  auto report = [&](int code, const char* what) {
    return rtc != nullptr ? fail(rtc, code, "%s: %s", function, what)
                          : fail_create(code, "%s: %s", function, what);
  };
  try {
    return body();
  } catch (const tomo::ConfigError& e) {
    return report(TOMO_ERR_CONFIG, e.what());
  } catch (const std::bad_alloc&) {
    return report(TOMO_ERR_MEMORY, "out of memory");
  } catch (const std::invalid_argument& e) {
    return report(invalid_code, e.what());
  } catch (const std::exception& e) {
    return report(TOMO_ERR_INTERNAL, e.what());
  } catch (...) {
    return report(TOMO_ERR_INTERNAL, "unknown exception");
  }
}

// The struct sizes of TOMO_API_VERSION 1, up to the end of its last field: the smallest
// struct_size this library accepts. A version that appends fields keeps these, reads or
// writes each new field only when the caller's struct_size covers it, and gives it its
// default otherwise. Every version-1 field lies below these sizes, so a struct_size that
// passes struct_size_ok covers all of them.
constexpr std::size_t kOptionsFirstSize =
    offsetof(tomo_rtc_options, fft_wisdom) + sizeof(tomo_rtc_options::fft_wisdom);
constexpr std::size_t kStatusFirstSize =
    offsetof(tomo_frame_status, model_updated) + sizeof(tomo_frame_status::model_updated);
static_assert(sizeof(void*) != 8 || (kOptionsFirstSize == 40 && kStatusFirstSize == 44),
              "the version-1 layouts of tomo_rtc_options and tomo_frame_status moved: fields "
              "may only be appended");

// Whether a caller's struct of `size` bytes holds field [offset, offset + bytes).
constexpr bool covers(std::size_t size, std::size_t offset, std::size_t bytes) {
  return size >= offset + bytes;
}
#define TOMO_HAS_FIELD(ptr, type, field) \
  covers((ptr)->struct_size, offsetof(type, field), sizeof(type::field))

// Whether a caller's struct_size is one this library can read and write: from the first
// published layout up to its own (a larger one comes from a header newer than the library).
constexpr bool struct_size_ok(std::size_t got, std::size_t first, std::size_t own) {
  return got >= first && got <= own;
}

// What this library serves, as text: the struct sizes ("N" or "N to M") and the interface
// versions ("version 1" or "versions 1 to V").
struct Text {
  char text[48];
};
Text served(std::size_t first, std::size_t own) noexcept {
  Text r{};
  if (first == own)
    std::snprintf(r.text, sizeof r.text, "%zu", own);
  else
    std::snprintf(r.text, sizeof r.text, "%zu to %zu", first, own);
  return r;
}
Text versions() noexcept {
  Text r{};
  if (TOMO_API_VERSION == 1)
    std::snprintf(r.text, sizeof r.text, "version 1");
  else
    std::snprintf(r.text, sizeof r.text, "versions 1 to %d", TOMO_API_VERSION);
  return r;
}

int to_code(WarmStart w) {
  switch (w) {
    case WarmStart::kNone: return 0;
    case WarmStart::kPrevious: return 1;
    case WarmStart::kAdvected: return 2;
  }
  return 2;
}

// The C codes of the preconditioners are PreconditionerKind's order (preconditioner.hpp).
static_assert(int(PreconditionerKind::kFourier) == 0 && int(PreconditionerKind::kJacobi) == 1 &&
              int(PreconditionerKind::kIdentity) == 2 && int(PreconditionerKind::kTwoLevel) == 3);
constexpr int kLastPreconditionerCode = 3;
int to_code(PreconditionerKind p) { return int(p); }

// Checks and converts the C options (NULL: the defaults); a failure goes to t_create_error.
int to_options(const char* function, const tomo_rtc_options* in, tomo::ReconstructorOptions& out) {
  out = tomo::ReconstructorOptions{};
  if (in == nullptr) return TOMO_OK;
  if (!struct_size_ok(in->struct_size, kOptionsFirstSize, sizeof(tomo_rtc_options)))
    return fail_create(TOMO_ERR_ARGUMENT,
                       "%s: options->struct_size: got %zu, expected %s (a tomo_rtc_options of "
                       "interface %s; set by tomo_rtc_default_options)",
                       function, in->struct_size,
                       served(kOptionsFirstSize, sizeof(tomo_rtc_options)).text, versions().text);
  if (in->iterations < 1 || in->iterations > tomo::kMaxIterations)
    return fail_create(TOMO_ERR_ARGUMENT,
                       "%s: options->iterations: got %d, expected a PCG iteration count of 1 "
                       "to %d",
                       function, in->iterations, tomo::kMaxIterations);
  if (in->warm_start < 0 || in->warm_start > 2)
    return fail_create(TOMO_ERR_ARGUMENT,
                       "%s: options->warm_start: got %d, expected 0 (none), 1 (previous) or 2 "
                       "(advected)",
                       function, in->warm_start);
  if (in->preconditioner < 0 || in->preconditioner > kLastPreconditionerCode)
    return fail_create(TOMO_ERR_ARGUMENT,
                       "%s: options->preconditioner: got %d, expected 0 (fd), 1 (jacobi), 2 "
                       "(none) or 3 (fd-coarse)",
                       function, in->preconditioner);
  if (in->threads < 0 || in->threads > tomo::max_threads())
    return fail_create(TOMO_ERR_ARGUMENT,
                       "%s: options->threads: got %d, expected 0 (OpenMP's default) to %d (4 x "
                       "the machine's hardware threads)",
                       function, in->threads, tomo::max_threads());
  if (in->fft_measure != 0 && in->fft_measure != 1)
    return fail_create(TOMO_ERR_ARGUMENT,
                       "%s: options->fft_measure: got %d, expected 0 (FFTW_ESTIMATE) or 1 "
                       "(FFTW_MEASURE)",
                       function, in->fft_measure);
  if (in->fft_wisdom != nullptr && in->fft_wisdom[0] == '\0')
    return fail_create(TOMO_ERR_ARGUMENT,
                       "%s: options->fft_wisdom: got an empty path, expected a wisdom file's "
                       "path or NULL",
                       function);
  constexpr WarmStart kWarm[] = {WarmStart::kNone, WarmStart::kPrevious, WarmStart::kAdvected};
  out.iterations = in->iterations;
  out.warm_start = kWarm[in->warm_start];
  out.preconditioner = static_cast<PreconditionerKind>(in->preconditioner);
  out.threads = in->threads;
  out.fourier.planning.measure = in->fft_measure == 1;
  if (TOMO_HAS_FIELD(in, tomo_rtc_options, outlier_sigma)) {
    if (!(in->outlier_sigma >= 0 && std::isfinite(in->outlier_sigma)))
      return fail_create(TOMO_ERR_ARGUMENT,
                         "%s: options->outlier_sigma: got %s, expected a finite number >= 0 (0: "
                         "no outlier test)",
                         function, tomo::format_number(in->outlier_sigma).c_str());
    out.outlier_sigma = in->outlier_sigma;
  }
  if (TOMO_HAS_FIELD(in, tomo_rtc_options, max_slope_rad)) {
    if (!(in->max_slope_rad >= 0 && std::isfinite(in->max_slope_rad)))
      return fail_create(TOMO_ERR_ARGUMENT,
                         "%s: options->max_slope_rad: got %s, expected a finite angle >= 0 rad "
                         "(0: no range)",
                         function, tomo::format_number(in->max_slope_rad).c_str());
    out.max_slope_rad = in->max_slope_rad;
  }
  if (TOMO_HAS_FIELD(in, tomo_rtc_options, residual_period)) {
    if (in->residual_period < 1 || in->residual_period > tomo::kMaxResidualPeriod)
      return fail_create(TOMO_ERR_ARGUMENT,
                         "%s: options->residual_period: got %d, expected 1 to %d (1: the first "
                         "residual recomputed every frame)",
                         function, in->residual_period, tomo::kMaxResidualPeriod);
    out.residual_period = in->residual_period;
  }
  // Version 5's fields are read as one group: a caller whose struct reaches its last field
  // (start_preconditioner) has them all; a version-4 caller's struct ends before the first.
  if (TOMO_HAS_FIELD(in, tomo_rtc_options, start_preconditioner)) {
    if (in->coarse_spacing < tomo::kMinCoarseSpacing ||
        in->coarse_spacing > tomo::kMaxCoarseSpacing)
      return fail_create(TOMO_ERR_ARGUMENT,
                         "%s: options->coarse_spacing: got %d, expected %d to %d fine nodes",
                         function, in->coarse_spacing, tomo::kMinCoarseSpacing,
                         tomo::kMaxCoarseSpacing);
    // The count against the layers is checked once the geometry is read (create).
    if (in->n_coarse_layer_spacings < 0 ||
        (in->n_coarse_layer_spacings > 0) != (in->coarse_layer_spacings != nullptr))
      return fail_create(TOMO_ERR_ARGUMENT,
                         "%s: options->n_coarse_layer_spacings: got %d with coarse_layer_spacings "
                         "%s, expected 0 with NULL or the layer count with an array",
                         function, in->n_coarse_layer_spacings,
                         in->coarse_layer_spacings != nullptr ? "an array" : "NULL");
    constexpr int kMaxLayerSpacings = 100000;  // checked before the array is read
    if (in->n_coarse_layer_spacings > kMaxLayerSpacings)
      return fail_create(TOMO_ERR_ARGUMENT,
                         "%s: options->n_coarse_layer_spacings: got %d, expected the layer count "
                         "(at most %d)",
                         function, in->n_coarse_layer_spacings, kMaxLayerSpacings);
    for (int l = 0; l < in->n_coarse_layer_spacings; ++l) {
      const int s = in->coarse_layer_spacings[l];
      if (s < tomo::kMinCoarseSpacing || s > tomo::kMaxCoarseSpacing)
        return fail_create(TOMO_ERR_ARGUMENT,
                           "%s: options->coarse_layer_spacings[%d]: got %d, expected %d to %d "
                           "fine nodes",
                           function, l, s, tomo::kMinCoarseSpacing, tomo::kMaxCoarseSpacing);
    }
    if (in->start_iterations < 0 || in->start_iterations > tomo::kMaxIterations)
      return fail_create(TOMO_ERR_ARGUMENT,
                         "%s: options->start_iterations: got %d, expected 0 (the frame's "
                         "iterations) to %d",
                         function, in->start_iterations, tomo::kMaxIterations);
    if (in->start_preconditioner < -1 || in->start_preconditioner > kLastPreconditionerCode)
      return fail_create(TOMO_ERR_ARGUMENT,
                         "%s: options->start_preconditioner: got %d, expected -1 (the same as "
                         "preconditioner), 0 (fd), 1 (jacobi), 2 (none) or 3 (fd-coarse)",
                         function, in->start_preconditioner);
    out.coarse_spacing = in->coarse_spacing;
    out.coarse_layer_spacings.assign(in->coarse_layer_spacings,
                                     in->coarse_layer_spacings + in->n_coarse_layer_spacings);
    out.start_iterations = in->start_iterations;
    if (in->start_preconditioner >= 0)
      out.start_preconditioner = static_cast<PreconditionerKind>(in->start_preconditioner);
  }
  if (in->fft_wisdom != nullptr) {
    out.fourier.planning.wisdom_file = in->fft_wisdom;
    try {  // a file that is there must be float wisdom of this FFTW (read, not planned from)
      const tomo::FftwPlanningSession<float> probe({.wisdom_file = in->fft_wisdom});
    } catch (const std::exception& e) {
      return fail_create(TOMO_ERR_ARGUMENT, "%s: options->fft_wisdom: %s", function, e.what());
    }
  }
  return TOMO_OK;
}

int create(const char* function, bool from_file, const char* source, const char* const* overrides,
           int n_overrides, const tomo_rtc_options* options, tomo_rtc** out) noexcept {
  if (out == nullptr)
    return fail_create(TOMO_ERR_ARGUMENT,
                       "%s: out: got NULL, expected the address of a tomo_rtc* to receive the "
                       "handle",
                       function);
  *out = nullptr;
  if (source == nullptr)
    return fail_create(TOMO_ERR_ARGUMENT, "%s: %s: got NULL, expected %s", function,
                       from_file ? "config_path_or_preset" : "yaml",
                       from_file ? "a file path or a preset name" : "YAML text");
  constexpr int kMaxOverrides = 100000;  // checked before the array is read
  if (n_overrides < 0 || n_overrides > kMaxOverrides)
    return fail_create(TOMO_ERR_ARGUMENT, "%s: n_overrides: got %d, expected 0 to %d", function,
                       n_overrides, kMaxOverrides);
  if (n_overrides > 0 && overrides == nullptr)
    return fail_create(TOMO_ERR_ARGUMENT,
                       "%s: overrides: got NULL, expected an array of %d strings (n_overrides)",
                       function, n_overrides);
  for (int i = 0; i < n_overrides; ++i)
    if (overrides[i] == nullptr)
      return fail_create(TOMO_ERR_ARGUMENT,
                         "%s: overrides[%d]: got NULL, expected a string \"key.path=value\"",
                         function, i);
  tomo::ReconstructorOptions o;
  if (const int rc = to_options(function, options, o); rc != TOMO_OK) return rc;
  // An invalid_argument here comes from building the operators: the geometry is the problem.
  return guarded(nullptr, function, TOMO_ERR_CONFIG, [&] {
    std::vector<std::string> ov;
    for (int i = 0; i < n_overrides; ++i) ov.emplace_back(overrides[i]);
    const tomo::SystemGeometry g =
        from_file ? tomo::load_config(source, ov) : tomo::parse_config(source, ov);
    if (!o.coarse_layer_spacings.empty() && int(o.coarse_layer_spacings.size()) != g.n_layers())
      return fail_create(TOMO_ERR_ARGUMENT,
                         "%s: options->n_coarse_layer_spacings: got %zu, expected %d (one "
                         "spacing per reconstruction layer) or 0",
                         function, o.coarse_layer_spacings.size(), g.n_layers());
    *out = new tomo_rtc(g, o);
    return int(TOMO_OK);
  });
}

// Checks an array argument of `n` doubles against the handle's count `expected`.
int check_array(const tomo_rtc* rtc, const char* function, const char* name, const double* values,
                int n, const char* n_name, int expected, const char* expected_name) {
  if (n != expected)
    return fail(rtc, TOMO_ERR_SIZE, "%s: %s: got %d, expected %d (%s)", function, n_name, n,
                expected, expected_name);
  if (values == nullptr)
    return fail(rtc, TOMO_ERR_ARGUMENT, "%s: %s: got NULL, expected an array of %d doubles",
                function, name, expected);
  return TOMO_OK;
}

}  // namespace

extern "C" {

const char* tomo_error_name(int code) {
  switch (code) {
    case TOMO_OK: return "TOMO_OK";
    case TOMO_ERR_CONFIG: return "TOMO_ERR_CONFIG";
    case TOMO_ERR_ARGUMENT: return "TOMO_ERR_ARGUMENT";
    case TOMO_ERR_SIZE: return "TOMO_ERR_SIZE";
    case TOMO_ERR_SOLVER: return "TOMO_ERR_SOLVER";
    case TOMO_ERR_MEMORY: return "TOMO_ERR_MEMORY";
    case TOMO_ERR_INTERNAL: return "TOMO_ERR_INTERNAL";
    default: return "unknown";
  }
}

const char* tomo_solver_status_name(int solver) {
  switch (solver) {
    case TOMO_SOLVER_CONVERGED: return "converged";
    case TOMO_SOLVER_ITERATION_LIMIT: return "iteration_limit";
    case TOMO_SOLVER_BREAKDOWN: return "breakdown";
    case TOMO_SOLVER_NONFINITE: return "non_finite";
    case TOMO_SOLVER_IMPLAUSIBLE: return "implausible";
    default: return "unknown";
  }
}

int tomo_api_version(void) { return TOMO_API_VERSION; }

int tomo_rtc_default_options_sized(tomo_rtc_options* options, size_t struct_size) {
  if (options == nullptr) return TOMO_OK;
  if (!struct_size_ok(struct_size, kOptionsFirstSize, sizeof(tomo_rtc_options)))
    return fail_create(TOMO_ERR_ARGUMENT,
                       "tomo_rtc_default_options_sized: struct_size: got %zu, expected %s "
                       "(a tomo_rtc_options of interface %s)",
                       struct_size, served(kOptionsFirstSize, sizeof(tomo_rtc_options)).text,
                       versions().text);
  // Field by field (never the whole struct): nothing at or past struct_size is written.
  const tomo::ReconstructorOptions d;
  options->struct_size = struct_size;
  options->iterations = d.iterations;
  options->warm_start = to_code(d.warm_start);
  options->preconditioner = to_code(d.preconditioner);
  options->threads = d.threads;
  options->fft_measure = d.fourier.planning.measure ? 1 : 0;
  options->fft_wisdom = nullptr;
  if (TOMO_HAS_FIELD(options, tomo_rtc_options, outlier_sigma))
    options->outlier_sigma = d.outlier_sigma;
  if (TOMO_HAS_FIELD(options, tomo_rtc_options, max_slope_rad))
    options->max_slope_rad = d.max_slope_rad;
  if (TOMO_HAS_FIELD(options, tomo_rtc_options, residual_period))
    options->residual_period = d.residual_period;
  if (TOMO_HAS_FIELD(options, tomo_rtc_options, coarse_spacing))
    options->coarse_spacing = d.coarse_spacing;
  if (TOMO_HAS_FIELD(options, tomo_rtc_options, n_coarse_layer_spacings))
    options->n_coarse_layer_spacings = 0;
  if (TOMO_HAS_FIELD(options, tomo_rtc_options, coarse_layer_spacings))
    options->coarse_layer_spacings = nullptr;
  if (TOMO_HAS_FIELD(options, tomo_rtc_options, start_iterations))
    options->start_iterations = d.start_iterations;
  if (TOMO_HAS_FIELD(options, tomo_rtc_options, start_preconditioner))
    options->start_preconditioner = d.start_preconditioner ? to_code(*d.start_preconditioner) : -1;
  return TOMO_OK;
}

int tomo_frame_status_init_sized(tomo_frame_status* status, size_t struct_size) {
  if (status == nullptr) return TOMO_OK;
  if (!struct_size_ok(struct_size, kStatusFirstSize, sizeof(tomo_frame_status)))
    return fail_create(TOMO_ERR_ARGUMENT,
                       "tomo_frame_status_init_sized: struct_size: got %zu, expected %s "
                       "(a tomo_frame_status of interface %s)",
                       struct_size, served(kStatusFirstSize, sizeof(tomo_frame_status)).text,
                       versions().text);
  status->struct_size = struct_size;
  status->frame = 0;
  status->solver = 0;
  status->iterations = 0;
  status->offsets_used = 0;
  status->nonfinite_subapertures = 0;
  status->flagged_subapertures = 0;
  status->flagged_wfs = 0;
  status->model_updated = 0;
  if (TOMO_HAS_FIELD(status, tomo_frame_status, outlier_subapertures))
    status->outlier_subapertures = 0;
  if (TOMO_HAS_FIELD(status, tomo_frame_status, held)) status->held = 0;
  if (TOMO_HAS_FIELD(status, tomo_frame_status, start_frame)) status->start_frame = 0;
  return TOMO_OK;
}

int tomo_rtc_create_from_file(const char* config_path_or_preset, const char* const* overrides,
                              int n_overrides, const tomo_rtc_options* options, tomo_rtc** out) {
  return create("tomo_rtc_create_from_file", true, config_path_or_preset, overrides, n_overrides,
                options, out);
}

int tomo_rtc_create_from_string(const char* yaml, const char* const* overrides, int n_overrides,
                                const tomo_rtc_options* options, tomo_rtc** out) {
  return create("tomo_rtc_create_from_string", false, yaml, overrides, n_overrides, options, out);
}

void tomo_rtc_destroy(tomo_rtc* rtc) {
  try {
    delete rtc;
  } catch (...) {  // destructors do not throw; nothing may cross the C boundary regardless
  }
}

size_t tomo_rtc_n_slopes(const tomo_rtc* rtc) {
  if (rtc == nullptr) return (void)null_handle("tomo_rtc_n_slopes"), 0;
  return rtc->n_slopes;
}

size_t tomo_rtc_n_unknowns(const tomo_rtc* rtc) {
  if (rtc == nullptr) return (void)null_handle("tomo_rtc_n_unknowns"), 0;
  return rtc->n_unknowns;
}

int tomo_rtc_n_science(const tomo_rtc* rtc) {
  if (rtc == nullptr) return (void)null_handle("tomo_rtc_n_science"), 0;
  return rtc->n_science;
}

size_t tomo_rtc_science_size(const tomo_rtc* rtc) {
  if (rtc == nullptr) return (void)null_handle("tomo_rtc_science_size"), 0;
  return rtc->science_size;
}

int tomo_rtc_n_layers(const tomo_rtc* rtc) {
  if (rtc == nullptr) return (void)null_handle("tomo_rtc_n_layers"), 0;
  return rtc->n_layers;
}

int tomo_rtc_n_wfs(const tomo_rtc* rtc) {
  if (rtc == nullptr) return (void)null_handle("tomo_rtc_n_wfs"), 0;
  return rtc->n_wfs;
}

int tomo_rtc_wfs_layout(const tomo_rtc* rtc, int wfs, int* n_subapertures, size_t* first_slope) {
  constexpr const char* fn = "tomo_rtc_wfs_layout";
  if (rtc == nullptr) return null_handle(fn);
  if (wfs < 0 || wfs >= rtc->n_wfs)
    return fail(rtc, TOMO_ERR_ARGUMENT, "%s: wfs: got %d, expected 0 <= wfs < %d (tomo_rtc_n_wfs)",
                fn, wfs, rtc->n_wfs);
  if (n_subapertures != nullptr) *n_subapertures = rtc->n_valid[std::size_t(wfs)];
  if (first_slope != nullptr) *first_slope = rtc->first_slope[std::size_t(wfs)];
  return TOMO_OK;
}

int tomo_rtc_science_grid(const tomo_rtc* rtc, int* nx, int* ny, double* x0_m, double* y0_m,
                          double* dx_m) {
  if (rtc == nullptr) return null_handle("tomo_rtc_science_grid");
  const tomo::Grid& g = rtc->science_grid;
  if (nx != nullptr) *nx = g.nx;
  if (ny != nullptr) *ny = g.ny;
  if (x0_m != nullptr) *x0_m = g.x0;
  if (y0_m != nullptr) *y0_m = g.y0;
  if (dx_m != nullptr) *dx_m = g.dx;
  return TOMO_OK;
}

int tomo_rtc_reconstruct(tomo_rtc* rtc, const float* slopes, size_t n_slopes,
                         tomo_frame_status* status) {
  constexpr const char* fn = "tomo_rtc_reconstruct";
  if (rtc == nullptr) return null_handle(fn);
  if (slopes == nullptr)
    return fail(rtc, TOMO_ERR_ARGUMENT, "%s: slopes: got NULL, expected an array of %zu floats", fn,
                rtc->n_slopes);
  if (n_slopes != rtc->n_slopes)
    return fail(rtc, TOMO_ERR_SIZE, "%s: n_slopes: got %zu, expected %zu (tomo_rtc_n_slopes)", fn,
                n_slopes, rtc->n_slopes);
  if (status != nullptr &&
      !struct_size_ok(status->struct_size, kStatusFirstSize, sizeof(tomo_frame_status)))
    return fail(rtc, TOMO_ERR_ARGUMENT,
                "%s: status->struct_size: got %zu, expected %s (a tomo_frame_status of "
                "interface %s; set by tomo_frame_status_init)",
                fn, status->struct_size, served(kStatusFirstSize, sizeof(tomo_frame_status)).text,
                versions().text);
  std::copy_n(slopes, n_slopes, rtc->slopes.data());
  const tomo::FrameStatus st = rtc->rec.reconstruct(rtc->slopes);  // noexcept, no allocation
  if (rtc->estimator != nullptr && st.ok() && !st.held)
    (void)rtc->estimator->push(rtc->slopes, st.frame);  // noexcept, no allocation
  if (status != nullptr) {  // the version-1 fields, all below any struct_size accepted
    status->frame = st.frame;
    status->solver = int(st.solver);
    status->iterations = st.iterations;
    status->offsets_used = st.offsets_used;
    status->nonfinite_subapertures = st.nonfinite_subapertures;
    status->flagged_subapertures = st.flagged_subapertures;
    status->flagged_wfs = st.flagged_wfs;
    status->model_updated = st.model_updated ? 1 : 0;
    if (TOMO_HAS_FIELD(status, tomo_frame_status, outlier_subapertures))
      status->outlier_subapertures = st.outlier_subapertures;
    if (TOMO_HAS_FIELD(status, tomo_frame_status, held)) status->held = st.held ? 1 : 0;
    if (TOMO_HAS_FIELD(status, tomo_frame_status, start_frame))
      status->start_frame = st.start_frame ? 1 : 0;
  }
  if (!st.ok())
    return fail(rtc, TOMO_ERR_SOLVER,
                "%s: frame %llu: the solver ended in %s after %d iterations; the previous "
                "solution was kept",
                fn, static_cast<unsigned long long>(st.frame), tomo::to_string(st.solver),
                st.iterations);
  return TOMO_OK;
}

int tomo_rtc_science(const tomo_rtc* rtc, int k, float* out, size_t n) {
  constexpr const char* fn = "tomo_rtc_science";
  if (rtc == nullptr) return null_handle(fn);
  if (k < 0 || k >= rtc->n_science)
    return fail(rtc, TOMO_ERR_ARGUMENT, "%s: k: got %d, expected 0 <= k < %d (tomo_rtc_n_science)",
                fn, k, rtc->n_science);
  if (n != rtc->science_size)
    return fail(rtc, TOMO_ERR_SIZE, "%s: n: got %zu, expected %zu (tomo_rtc_science_size)", fn, n,
                rtc->science_size);
  if (out == nullptr)
    return fail(rtc, TOMO_ERR_ARGUMENT, "%s: out: got NULL, expected an array of %zu floats", fn,
                rtc->science_size);
  const tomo::Vec<float>& s = rtc->rec.science(k);
  std::copy_n(s.data(), n, out);
  return TOMO_OK;
}

int tomo_rtc_layers(const tomo_rtc* rtc, float* out, size_t n) {
  constexpr const char* fn = "tomo_rtc_layers";
  if (rtc == nullptr) return null_handle(fn);
  if (n != rtc->n_unknowns)
    return fail(rtc, TOMO_ERR_SIZE, "%s: n: got %zu, expected %zu (tomo_rtc_n_unknowns)", fn, n,
                rtc->n_unknowns);
  if (out == nullptr)
    return fail(rtc, TOMO_ERR_ARGUMENT, "%s: out: got NULL, expected an array of %zu floats", fn,
                rtc->n_unknowns);
  std::copy_n(rtc->rec.layers().data(), n, out);
  return TOMO_OK;
}

int tomo_rtc_flag_subaperture(tomo_rtc* rtc, int wfs, int subap) {
  constexpr const char* fn = "tomo_rtc_flag_subaperture";
  if (rtc == nullptr) return null_handle(fn);
  if (rtc->rec.flag_subaperture(wfs, subap)) return TOMO_OK;
  // Refused: say which index is out of range.
  if (wfs < 0 || wfs >= rtc->n_wfs)
    return fail(rtc, TOMO_ERR_ARGUMENT, "%s: wfs: got %d, expected 0 <= wfs < %d (tomo_rtc_n_wfs)",
                fn, wfs, rtc->n_wfs);
  return fail(rtc, TOMO_ERR_ARGUMENT,
              "%s: subap: got %d, expected 0 <= subap < %d (valid subapertures of WFS %d)", fn,
              subap, rtc->n_valid[std::size_t(wfs)], wfs);
}

int tomo_rtc_flag_wfs(tomo_rtc* rtc, int wfs) {
  constexpr const char* fn = "tomo_rtc_flag_wfs";
  if (rtc == nullptr) return null_handle(fn);
  if (rtc->rec.flag_wfs(wfs)) return TOMO_OK;
  return fail(rtc, TOMO_ERR_ARGUMENT, "%s: wfs: got %d, expected 0 <= wfs < %d (tomo_rtc_n_wfs)",
              fn, wfs, rtc->n_wfs);
}

int tomo_rtc_update_wind(tomo_rtc* rtc, const double* wind_x_ms, const double* wind_y_ms,
                         int n_layers) {
  constexpr const char* fn = "tomo_rtc_update_wind";
  if (rtc == nullptr) return null_handle(fn);
  if (int rc = check_array(rtc, fn, "wind_x_ms", wind_x_ms, n_layers, "n_layers", rtc->n_layers,
                           "tomo_rtc_n_layers");
      rc != TOMO_OK)
    return rc;
  if (wind_y_ms == nullptr)
    return fail(rtc, TOMO_ERR_ARGUMENT, "%s: wind_y_ms: got NULL, expected an array of %d doubles",
                fn, n_layers);
  // The values are checked by the reconstructor (one wording, "wind_x_ms[l]: got ...").
  return guarded(rtc, fn, TOMO_ERR_ARGUMENT, [&] {
    const std::vector<double> wx(wind_x_ms, wind_x_ms + n_layers);
    const std::vector<double> wy(wind_y_ms, wind_y_ms + n_layers);
    rtc->rec.update_wind(wx, wy);
    return int(TOMO_OK);
  });
}

int tomo_rtc_update_profile(tomo_rtc* rtc, const double* cn2_fractions, int n_layers) {
  constexpr const char* fn = "tomo_rtc_update_profile";
  if (rtc == nullptr) return null_handle(fn);
  if (int rc = check_array(rtc, fn, "cn2_fractions", cn2_fractions, n_layers, "n_layers",
                           rtc->n_layers, "tomo_rtc_n_layers");
      rc != TOMO_OK)
    return rc;
  return guarded(rtc, fn, TOMO_ERR_ARGUMENT, [&] {
    const std::vector<double> f(cn2_fractions, cn2_fractions + n_layers);
    rtc->rec.update_profile(f);
    return int(TOMO_OK);
  });
}

int tomo_rtc_update_noise(tomo_rtc* rtc, const double* sigma_rad, int n_wfs) {
  constexpr const char* fn = "tomo_rtc_update_noise";
  if (rtc == nullptr) return null_handle(fn);
  if (int rc = check_array(rtc, fn, "sigma_rad", sigma_rad, n_wfs, "n_wfs", rtc->n_wfs,
                           "tomo_rtc_n_wfs");
      rc != TOMO_OK)
    return rc;
  return guarded(rtc, fn, TOMO_ERR_ARGUMENT, [&] {
    const std::vector<double> s(sigma_rad, sigma_rad + n_wfs);
    rtc->rec.update_noise(s);
    return int(TOMO_OK);
  });
}

int tomo_rtc_wind(const tomo_rtc* rtc, double* wind_x_ms, double* wind_y_ms, int n_layers) {
  constexpr const char* fn = "tomo_rtc_wind";
  if (rtc == nullptr) return null_handle(fn);
  if (n_layers != rtc->n_layers)
    return fail(rtc, TOMO_ERR_SIZE, "%s: n_layers: got %d, expected %d (tomo_rtc_n_layers)", fn,
                n_layers, rtc->n_layers);
  if (wind_x_ms == nullptr || wind_y_ms == nullptr)
    return fail(rtc, TOMO_ERR_ARGUMENT, "%s: %s: got NULL, expected an array of %d doubles", fn,
                wind_x_ms == nullptr ? "wind_x_ms" : "wind_y_ms", n_layers);
  const std::vector<tomo::Layer>& layers = rtc->rec.geometry().layers();
  for (int l = 0; l < n_layers; ++l) {
    wind_x_ms[l] = layers[std::size_t(l)].wind_x_ms;
    wind_y_ms[l] = layers[std::size_t(l)].wind_y_ms;
  }
  return TOMO_OK;
}

const char* tomo_rtc_last_error(const tomo_rtc* rtc) {
  if (rtc == nullptr) return "tomo_rtc_last_error: rtc: got NULL, expected a handle";
  try {
    std::lock_guard<std::mutex> lock(rtc->error_mutex);
    std::copy_n(rtc->error, kMessageBytes, t_error_copy);
  } catch (...) {
    return "tomo_rtc_last_error: could not read the message";
  }
  return t_error_copy;
}

const char* tomo_last_create_error(void) { return t_create_error; }

}  // extern "C"

int tomo_estimator_default_options_sized(tomo_estimator_options* options, size_t struct_size) {
  if (options == nullptr) return TOMO_OK;
  if (!struct_size_ok(struct_size, sizeof(tomo_estimator_options), sizeof(tomo_estimator_options)))
    return fail_create(TOMO_ERR_ARGUMENT,
                       "tomo_estimator_default_options_sized: struct_size: got %zu, expected %zu "
                       "(a tomo_estimator_options of interface version 4)",
                       struct_size, sizeof(tomo_estimator_options));
  const tomo::OnlineEstimatorOptions d;
  options->struct_size = struct_size;
  options->window_s = d.window_s;
  options->delays_s = nullptr;
  options->n_delays = 0;
  options->feed_every = d.feed_every;
  options->ring_frames = d.ring_frames;
  options->profile = d.profile ? 1 : 0;
  options->profile_window_s = d.profile_window_s;
  options->apply = d.apply ? 1 : 0;
  return TOMO_OK;
}

int tomo_estimates_init_sized(tomo_estimates* estimates, size_t struct_size) {
  if (estimates == nullptr) return TOMO_OK;
  if (!struct_size_ok(struct_size, sizeof(tomo_estimates), sizeof(tomo_estimates)))
    return fail_create(TOMO_ERR_ARGUMENT,
                       "tomo_estimates_init_sized: struct_size: got %zu, expected %zu (a "
                       "tomo_estimates of interface version 4)",
                       struct_size, sizeof(tomo_estimates));
  std::memset(estimates, 0, sizeof(tomo_estimates));
  estimates->struct_size = struct_size;
  return TOMO_OK;
}

int tomo_rtc_start_estimator(tomo_rtc* rtc, const tomo_estimator_options* options) {
  constexpr const char* fn = "tomo_rtc_start_estimator";
  if (rtc == nullptr) return null_handle(fn);
  tomo::OnlineEstimatorOptions o;
  if (options != nullptr) {
    if (options->struct_size != sizeof(tomo_estimator_options))
      return fail(rtc, TOMO_ERR_ARGUMENT,
                  "%s: options->struct_size: got %zu, expected %zu (set by "
                  "tomo_estimator_default_options)",
                  fn, options->struct_size, sizeof(tomo_estimator_options));
    if (options->delays_s != nullptr && (options->n_delays < 1 || options->n_delays > 1000))
      return fail(rtc, TOMO_ERR_ARGUMENT,
                  "%s: options->n_delays: got %d, expected 1 to 1000 values in delays_s", fn,
                  options->n_delays);
    o.window_s = options->window_s;
    if (options->delays_s != nullptr)
      o.delays_s.assign(options->delays_s, options->delays_s + options->n_delays);
    o.feed_every = options->feed_every;
    o.ring_frames = options->ring_frames;
    o.profile = options->profile != 0;
    o.profile_window_s = options->profile_window_s;
    o.apply = options->apply != 0;
  }
  if (rtc->estimator != nullptr)
    return fail(rtc, TOMO_ERR_ARGUMENT,
                "%s: an estimator is running already (tomo_rtc_stop_estimator first)", fn);
  return guarded(rtc, fn, TOMO_ERR_ARGUMENT, [&] {
    auto e = std::make_unique<tomo::OnlineEstimator<float>>(rtc->rec, o);
    std::lock_guard<std::mutex> lock(rtc->estimator_mutex);
    rtc->estimator = std::move(e);
    return int(TOMO_OK);
  });
}

int tomo_rtc_stop_estimator(tomo_rtc* rtc) {
  constexpr const char* fn = "tomo_rtc_stop_estimator";
  if (rtc == nullptr) return null_handle(fn);
  return guarded(rtc, fn, TOMO_ERR_ARGUMENT, [&] {
    std::unique_ptr<tomo::OnlineEstimator<float>> e;
    {
      std::lock_guard<std::mutex> lock(rtc->estimator_mutex);
      e = std::move(rtc->estimator);
    }
    e.reset();  // joins the thread, outside the lock
    return int(TOMO_OK);
  });
}

int tomo_rtc_estimates(const tomo_rtc* rtc, tomo_estimates* out, double* wind_x_ms,
                       double* wind_y_ms, int* reliable, double* cn2_fractions, int n_layers) {
  constexpr const char* fn = "tomo_rtc_estimates";
  if (rtc == nullptr) return null_handle(fn);
  if (out == nullptr)
    return fail(rtc, TOMO_ERR_ARGUMENT, "%s: estimates: got NULL, expected a tomo_estimates", fn);
  if (out->struct_size != sizeof(tomo_estimates))
    return fail(rtc, TOMO_ERR_ARGUMENT,
                "%s: estimates->struct_size: got %zu, expected %zu (set by tomo_estimates_init)",
                fn, out->struct_size, sizeof(tomo_estimates));
  const bool arrays = wind_x_ms != nullptr || wind_y_ms != nullptr || reliable != nullptr ||
                      cn2_fractions != nullptr;
  if (arrays && n_layers != rtc->n_layers)
    return fail(rtc, TOMO_ERR_SIZE, "%s: n_layers: got %d, expected %d (tomo_rtc_n_layers)", fn,
                n_layers, rtc->n_layers);
  return guarded(rtc, fn, TOMO_ERR_ARGUMENT, [&] {
    tomo::OnlineEstimate e;
    std::uint64_t dropped = 0, consumed = 0;
    {
      std::lock_guard<std::mutex> lock(rtc->estimator_mutex);
      if (rtc->estimator == nullptr) {
        const std::size_t size = out->struct_size;
        std::memset(out, 0, sizeof(tomo_estimates));
        out->struct_size = size;
        return int(TOMO_OK);
      }
      e = rtc->estimator->latest();
      dropped = rtc->estimator->dropped();
      consumed = rtc->estimator->consumed();
    }
    out->running = 1;
    out->windows = e.windows;
    out->last_frame = e.last_frame;
    out->profiles = e.profiles;
    out->applied = e.applied;
    out->dropped_frames = dropped;
    out->consumed_frames = consumed;
    out->r0_m = e.r0_m;
    std::snprintf(out->last_refusal, sizeof out->last_refusal, "%s", e.error.c_str());
    for (int l = 0; l < rtc->n_layers; ++l) {
      const auto i = std::size_t(l);
      if (wind_x_ms != nullptr) wind_x_ms[l] = e.wind_x_ms[i];
      if (wind_y_ms != nullptr) wind_y_ms[l] = e.wind_y_ms[i];
      if (reliable != nullptr) reliable[l] = e.reliable[i] ? 1 : 0;
      if (cn2_fractions != nullptr)
        cn2_fractions[l] = e.cn2_fraction.empty() ? 0.0 : e.cn2_fraction[i];
    }
    return int(TOMO_OK);
  });
}
