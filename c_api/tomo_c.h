/* C interface to the real-time reconstructor (tomo::Reconstructor<float>), for RTCs written
 * in C. Plain C99; also valid C++ (extern "C").
 *
 * Lifecycle:
 *   tomo_rtc_options o;  tomo_rtc_default_options(&o);   (or pass NULL for the defaults)
 *   tomo_rtc* rtc;
 *   if (tomo_rtc_create_from_file("small", NULL, 0, &o, &rtc) != TOMO_OK)
 *     fprintf(stderr, "%s\n", tomo_last_create_error());
 *   tomo_frame_status st;  tomo_frame_status_init(&st);   (once)
 *   per frame: tomo_rtc_flag_*() (optional), tomo_rtc_reconstruct(..., &st), tomo_rtc_science();
 *   from an estimator thread: tomo_rtc_update_wind / _profile / _noise; or the engine's own
 *   (version 4): tomo_rtc_start_estimator, tomo_rtc_estimates, tomo_rtc_stop_estimator;
 *   tomo_rtc_destroy(rtc);
 *
 * Errors: every function that returns int returns TOMO_OK (0) or a tomo_error code, and
 * checks every argument (NULL pointers, sizes, indices, values) before doing anything; a
 * failing call changes nothing, except where said. The message of the last failing call on
 * a handle (naming the function, the argument, its value and what was expected) is
 * tomo_rtc_last_error(rtc); failed creates, and calls given a NULL handle, leave theirs in
 * tomo_last_create_error() (per thread). No C++ exception crosses this interface.
 *
 * Threads: one real-time thread calls tomo_rtc_reconstruct, tomo_rtc_flag_*,
 * tomo_rtc_science, tomo_rtc_layers, tomo_rtc_wind and tomo_rtc_start/stop_estimator (between
 * frames, never concurrently with each other); tomo_rtc_estimates, from any thread. tomo_rtc_update_* may be called from any thread, also while a frame is
 * being reconstructed; they build the new model on the calling thread (allocating, taking
 * milliseconds to seconds) and it takes effect at the start of the next frame
 * (tomo_frame_status.model_updated). Size queries and tomo_rtc_last_error are safe from any
 * thread. tomo_rtc_destroy must not race with any other call on the handle.
 *
 * Units are SI: slopes in radians of angle of arrival (dimensionless OPD difference / pitch),
 * outputs in metres of optical path difference, winds in m/s, noise in radians rms.
 * Layouts (docs/physics.md): one frame of slopes is WFS after WFS, within a WFS all x slopes
 * of its valid subapertures (row-major subaperture order), then all y slopes; the layers
 * vector is layer after layer, each grid row-major with x fastest; a science output is the
 * aperture-plane OPD on the science grid (tomo_rtc_science_grid), row-major, x fastest.
 *
 * Versions: TOMO_API_VERSION is the version of this header, tomo_api_version() that of the
 * library linked. Later versions only add: functions, enum values, and fields at the end of
 * the structs, never removing or reordering any. The two structs passed in and out
 * (tomo_rtc_options, tomo_frame_status) begin with struct_size, the caller's sizeof, which
 * the inline init functions below set from the header the caller was compiled with: a
 * library reads and writes only the bytes below it, gives the fields a smaller (older)
 * struct lacks their defaults, and refuses (TOMO_ERR_ARGUMENT) a struct larger than its own,
 * i.e. one from a newer header than the library, or smaller than the first version's.
 */
#ifndef TOMO_ENGINE_TOMO_C_H
#define TOMO_ENGINE_TOMO_C_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/* Version of this header (see "Versions" above). */
#define TOMO_API_VERSION 5

/* Version of the library linked: a program built against header version V runs with any
 * library whose tomo_api_version() >= V. */
int tomo_api_version(void);

/* The reconstructor, its buffers and its last error message. */
typedef struct tomo_rtc tomo_rtc;

/* Return codes. */
typedef enum tomo_error {
  TOMO_OK = 0,
  TOMO_ERR_CONFIG = 1,   /* configuration (file, preset, YAML, override) is invalid */
  TOMO_ERR_ARGUMENT = 2, /* NULL pointer, index out of range or value out of range */
  TOMO_ERR_SIZE = 3,     /* a buffer length differs from the size the handle expects */
  TOMO_ERR_SOLVER = 4,   /* the frame's solve broke down: the previous solution was kept */
  TOMO_ERR_MEMORY = 5,   /* out of memory (creation or update) */
  TOMO_ERR_INTERNAL = 6  /* any other failure inside the engine */
} tomo_error;

/* Name of a return code ("TOMO_OK", "TOMO_ERR_SIZE", ...; "unknown" otherwise). */
const char* tomo_error_name(int code);

/* How the frame's PCG solve ended (tomo_frame_status.solver); mirrors tomo::PcgStatus. */
typedef enum tomo_solver_status {
  TOMO_SOLVER_CONVERGED = 0,       /* tolerance reached, or b = 0 */
  TOMO_SOLVER_ITERATION_LIMIT = 1, /* ran the fixed iteration count: the normal end */
  TOMO_SOLVER_BREAKDOWN = 2,       /* p.Ap <= 0: previous solution kept */
  TOMO_SOLVER_NONFINITE = 3,       /* NaN or Inf in the solve: previous solution kept */
  TOMO_SOLVER_IMPLAUSIBLE = 4      /* version 2: a solution of rms beyond 100 x the model
                                      turbulence's OPD rms: previous solution kept */
} tomo_solver_status;

/* Name of a solver status ("converged", "iteration_limit", "breakdown", "non_finite",
 * "implausible"). */
const char* tomo_solver_status_name(int solver);

/* Reconstructor options (tomo::ReconstructorOptions). */
typedef struct tomo_rtc_options {
  size_t struct_size; /* the caller's sizeof(tomo_rtc_options) (tomo_rtc_default_options) */
  int iterations;     /* PCG iterations per frame, fixed count, 1 to 100000 (default 2) */
  int warm_start;     /* 0 none, 1 previous solution (default), 2 previous advected by the wind */
  int preconditioner; /* 0 Fourier-domain (default), 1 Jacobi, 2 none; version 5: 3
                         fd-coarse (below) */
  int threads;        /* OpenMP threads, 0 (OpenMP's default; default) to 4 x the
                         machine's hardware threads */
  int fft_measure;    /* 1: FFTW_MEASURE plans for the preconditioner (faster; bit-reproducible
                          within one process only), 0: FFTW_ESTIMATE (default) */
  const char* fft_wisdom; /* an FFTW wisdom file (float) for the preconditioner's plans: those
                             it lacks are measured and added to it; every instance planning
                             from it, in any process, gets the same plans (FFTW_MEASURE speed,
                             reproducible bits). NULL: none (default). The path is copied at
                             creation; the updates' rebuilds plan from the file again. */
  /* Version 2: outlier rejection. A subaperture whose x or y slope exceeds outlier_sigma times
   * its WFS's expected slope rms (the noise and the model turbulence's G-tilt over the
   * subaperture, docs/physics.md), or max_slope_rad (the WFS's range), is left out of that
   * frame and counted (tomo_frame_status.outlier_subapertures). 0 turns a test off. Defaults
   * 8 and 0. */
  double outlier_sigma;
  double max_slope_rad;
  /* Version 3: with warm_start 1, the frames between recomputations of the first residual
   * b - A x0, which is otherwise carried from the last frame while the weights stay the same
   * (one application of A fewer per frame; docs/solver.md). 1 to 1000000, 1: every frame
   * (default 64). */
  int residual_period;
  /* Version 5: the two-level preconditioner and the start frames (docs/solver.md, "A
   * preconditioner that knows the footprints"). preconditioner 3 is fd-coarse: the
   * Fourier-domain preconditioner plus an exact coarse-space correction that sees the beams'
   * footprints, for fewer iterations from a cold start, at several times FD's cost per
   * iteration and a set-up of seconds on the ELT cases (at creation and at every model
   * update, on the updating thread). coarse_spacing: its fine nodes between coarse nodes,
   * 2 to 1024 (default 4). coarse_layer_spacings: NULL (default), or n_coarse_layer_spacings
   * spacings (the layer count), one per reconstruction layer in configuration order, each 2 to
   * 1024, replacing coarse_spacing (copied at creation); n_coarse_layer_spacings 0 with NULL.
   * Start frames: the first frame, which starts cold, and the first whose history holds
   * every time offset (tomo_frame_status.start_frame) run start_iterations iterations (0:
   * iterations; 0 to 100000, default 0), preconditioned by start_preconditioner (-1: the
   * same as preconditioner, the default; or a preconditioner code, 3 for fd-coarse, built
   * beside the first). */
  int coarse_spacing;
  int n_coarse_layer_spacings;
  const int* coarse_layer_spacings;
  int start_iterations;
  int start_preconditioner;
} tomo_rtc_options;

/* Sets options->struct_size to `struct_size` and fills the fields that fit in it with the
 * defaults (those of tomo::ReconstructorOptions), writing nothing at or past that size.
 * Returns TOMO_ERR_ARGUMENT, writing nothing, for a size this library cannot serve (smaller
 * than the first version's struct, or larger than its own; the message is in
 * tomo_last_create_error()). NULL: no-op, TOMO_OK. */
int tomo_rtc_default_options_sized(tomo_rtc_options* options, size_t struct_size);
/* The same with the caller's own sizeof (inline, so compiled with the caller's header). */
static inline int tomo_rtc_default_options(tomo_rtc_options* options) {
  return tomo_rtc_default_options_sized(options, sizeof *options);
}

/* What happened in one frame (tomo::FrameStatus). */
typedef struct tomo_frame_status {
  size_t struct_size;         /* the caller's sizeof(tomo_frame_status); set it with
                                  tomo_frame_status_init (reconstruct keeps it) */
  uint64_t frame;             /* index of the frame since creation, from 0 */
  int solver;                 /* tomo_solver_status */
  int iterations;             /* PCG iterations run */
  int offsets_used;           /* time offsets whose frame was in the history */
  int nonfinite_subapertures; /* rejected for a NaN or Inf slope (x or y) */
  int flagged_subapertures;   /* flagged by the caller, whole WFS included */
  int flagged_wfs;            /* WFS with every valid subaperture flagged */
  int model_updated;          /* 1: a pending update took effect at this frame */
  /* Version 2. */
  int outlier_subapertures; /* rejected as outliers (tomo_rtc_options.outlier_sigma) */
  int held;                 /* 1: no subaperture of this frame kept (all rejected or
                               flagged): not solved, the previous solution held (TOMO_OK) */
  /* Version 5. */
  int start_frame; /* 1: a start frame (tomo_rtc_options.start_iterations) */
} tomo_frame_status;

/* Sets status->struct_size to `struct_size` and zeroes the fields that fit in it, as
 * tomo_rtc_default_options_sized does. */
int tomo_frame_status_init_sized(tomo_frame_status* status, size_t struct_size);
static inline int tomo_frame_status_init(tomo_frame_status* status) {
  return tomo_frame_status_init_sized(status, sizeof *status);
}

/* Creation. `config_path_or_preset`: a YAML file, or the name of an embedded preset
 * (configs/NAME.yaml, e.g. "small", "raven"); `yaml`: the YAML text itself. `overrides`:
 * n_overrides strings "key.path=value" (docs/configuration.md; may be NULL when n_overrides
 * is 0). `options`: NULL for the defaults. On success *out is the new handle; on failure
 * *out is NULL and tomo_last_create_error() says why (a configuration error names the key,
 * the value and what was expected). Allocates; may take seconds for large systems. */
int tomo_rtc_create_from_file(const char* config_path_or_preset, const char* const* overrides,
                              int n_overrides, const tomo_rtc_options* options, tomo_rtc** out);
int tomo_rtc_create_from_string(const char* yaml, const char* const* overrides, int n_overrides,
                                const tomo_rtc_options* options, tomo_rtc** out);

/* Frees the handle and everything it owns. NULL: no-op. */
void tomo_rtc_destroy(tomo_rtc* rtc);

/* Sizes, fixed at creation (updates never change them). 0 when rtc is NULL. */
size_t tomo_rtc_n_slopes(const tomo_rtc* rtc);     /* slopes per frame, all WFS */
size_t tomo_rtc_n_unknowns(const tomo_rtc* rtc);   /* length of the layers vector */
int tomo_rtc_n_science(const tomo_rtc* rtc);       /* science directions (outputs) */
size_t tomo_rtc_science_size(const tomo_rtc* rtc); /* nodes per science output */
int tomo_rtc_n_layers(const tomo_rtc* rtc);        /* reconstruction layers */
int tomo_rtc_n_wfs(const tomo_rtc* rtc);           /* wavefront sensors */

/* Layout of WFS `wfs` in a frame: its number of valid subapertures (the range of `subap` in
 * tomo_rtc_flag_subaperture) and the index of its first slope; its x slopes are
 * [first, first + n), its y slopes [first + n, first + 2n). Either output may be NULL. */
int tomo_rtc_wfs_layout(const tomo_rtc* rtc, int wfs, int* n_subapertures, size_t* first_slope);

/* The science grid: nx * ny nodes (tomo_rtc_science_size), node (i, j) at
 * (x0_m + i dx_m, y0_m + j dx_m) in the pupil, metres. Any output may be NULL. */
int tomo_rtc_science_grid(const tomo_rtc* rtc, int* nx, int* ny, double* x0_m, double* y0_m,
                          double* dx_m);

/* Real-time path: reconstructs one frame. `slopes`: n_slopes floats (== tomo_rtc_n_slopes),
 * radians; a subaperture with a NaN or Inf x or y slope gets zero weight for this frame.
 * `status`: NULL, or filled with the frame's status (also when the solver fails); its
 * struct_size must be set (tomo_frame_status_init), the call keeps it. Returns
 * TOMO_ERR_SOLVER when the solve broke down (the previous solution is kept and the science
 * outputs recomputed from it; the frame still counts). Allocates nothing. */
int tomo_rtc_reconstruct(tomo_rtc* rtc, const float* slopes, size_t n_slopes,
                         tomo_frame_status* status);

/* Copies science output k (0 <= k < n_science) of the last frame into out: n floats
 * (== tomo_rtc_science_size), metres of OPD. Zero before the first frame. */
int tomo_rtc_science(const tomo_rtc* rtc, int k, float* out, size_t n);
/* Copies the reconstructed layers of the last frame into out: n floats
 * (== tomo_rtc_n_unknowns), metres of OPD. */
int tomo_rtc_layers(const tomo_rtc* rtc, float* out, size_t n);

/* Flags, for the next frame only, one valid subaperture (0 <= subap < n_subapertures of
 * tomo_rtc_wfs_layout) or a whole WFS (0 <= wfs < n_wfs): zero weight, slopes ignored. */
int tomo_rtc_flag_subaperture(tomo_rtc* rtc, int wfs, int subap);
int tomo_rtc_flag_wfs(tomo_rtc* rtc, int wfs);

/* Model updates, any thread; each takes effect at the next frame. Arrays of n_layers
 * (== tomo_rtc_n_layers) or n_wfs (== tomo_rtc_n_wfs) values, one per reconstruction layer
 * or WFS, in configuration order. Winds: velocity components, m/s, finite; a wind whose ray
 * footprints leave the reconstruction grids (sized at creation) is refused with
 * TOMO_ERR_ARGUMENT. Cn2 fractions: > 0. Noise: slope noise rms per axis, radians, > 0.
 * A refused update changes nothing. Concurrent updates are applied one after the other. */
int tomo_rtc_update_wind(tomo_rtc* rtc, const double* wind_x_ms, const double* wind_y_ms,
                         int n_layers);
int tomo_rtc_update_profile(tomo_rtc* rtc, const double* cn2_fractions, int n_layers);
int tomo_rtc_update_noise(tomo_rtc* rtc, const double* sigma_rad, int n_wfs);

/* The layer winds (m/s) of the model in use, i.e. those of the last frame: n_layers values
 * each (== tomo_rtc_n_layers). Real-time thread only. */
int tomo_rtc_wind(const tomo_rtc* rtc, double* wind_x_ms, double* wind_y_ms, int n_layers);

/* Version 4: the estimator thread (docs/rtc.md, "Estimation beside the loop"). Once started,
 * tomo_rtc_reconstruct hands each frame's layers (and, with `profile`, its slopes) to a thread
 * of the engine's through a preallocated ring: no allocation, lock or wait on the real-time
 * thread; when the ring is full the frame is dropped and counted. The thread estimates the
 * layers' winds from their temporal correlation once per window, and with `profile` the
 * turbulence profile from the slopes' cross-covariances (SLODAR) once per profile window, and
 * (with `apply`) gives them to the reconstructor as tomo_rtc_update_wind and _profile would
 * (layers whose wind estimate is not reliable keep the model's). */
typedef struct tomo_estimator_options {
  size_t struct_size;      /* the caller's sizeof (tomo_estimator_default_options) */
  double window_s;         /* the winds: one estimate per window of this many seconds of
                              frames, each from its own frames only (default 1) */
  const double* delays_s;  /* the layer correlation's delays, s, ascending, at least one fed
                              frame apart; NULL: the defaults 0.025, 0.05, 0.1, 0.2 (copied) */
  int n_delays;            /* values in delays_s (ignored when it is NULL) */
  int feed_every;          /* one frame in this many enters the ring (default 1) */
  int ring_frames;         /* the ring's capacity, frames, 2 to 100000 (default 64) */
  int profile;             /* 1: the SLODAR profile too (default 0) */
  double profile_window_s; /* seconds of frames per profile estimate (default 20) */
  int apply;               /* 1: give the estimates to the reconstructor (default 1) */
} tomo_estimator_options;

int tomo_estimator_default_options_sized(tomo_estimator_options* options, size_t struct_size);
static inline int tomo_estimator_default_options(tomo_estimator_options* options) {
  return tomo_estimator_default_options_sized(options, sizeof *options);
}

/* What the estimator has published (tomo_rtc_estimates). */
typedef struct tomo_estimates {
  size_t struct_size;       /* the caller's sizeof (tomo_estimates_init) */
  int running;              /* 1: an estimator is running */
  uint64_t windows;         /* wind estimates made (0: none yet: the winds are the model's) */
  uint64_t last_frame;      /* tomo_frame_status.frame of the last frame of the last window */
  uint64_t profiles;        /* profile estimates made */
  uint64_t applied;         /* updates the reconstructor accepted */
  uint64_t dropped_frames;  /* frames not taken because the ring was full */
  uint64_t consumed_frames; /* frames the estimator has taken */
  double r0_m;              /* of the last profile (0: none yet) */
  char last_refusal[256];   /* why the last update the reconstructor refused was refused ("") */
} tomo_estimates;

int tomo_estimates_init_sized(tomo_estimates* estimates, size_t struct_size);
static inline int tomo_estimates_init(tomo_estimates* estimates) {
  return tomo_estimates_init_sized(estimates, sizeof *estimates);
}

/* Starts the estimator (options NULL: the defaults). Real-time thread, between frames.
 * TOMO_ERR_ARGUMENT, nothing started, for options out of range (named in the message) or
 * when one is running already. */
int tomo_rtc_start_estimator(tomo_rtc* rtc, const tomo_estimator_options* options);
/* Stops it (the thread finishes the frame it has) and joins it; TOMO_OK when none runs.
 * Real-time thread, between frames. The published estimates go with it. */
int tomo_rtc_stop_estimator(tomo_rtc* rtc);
/* Any thread: the estimator's counters into `estimates` (struct_size set), and when the
 * arrays are not NULL, per reconstruction layer (n_layers == tomo_rtc_n_layers) the last
 * winds (m/s), whether each was reliable (1/0), and the last profile's Cn2 fractions (0
 * before the first). With no estimator running: running = 0, the rest zero, arrays
 * untouched. */
int tomo_rtc_estimates(const tomo_rtc* rtc, tomo_estimates* estimates, double* wind_x_ms,
                       double* wind_y_ms, int* reliable, double* cn2_fractions, int n_layers);

/* Message of the last failing call on rtc ("" when none has failed; it is not cleared by
 * later successful calls). The string is valid until the next tomo_rtc_last_error call on
 * the same thread. NULL rtc: a message saying so. */
const char* tomo_rtc_last_error(const tomo_rtc* rtc);
/* Message of the last failed create on this thread, or of the last call on this thread
 * given a NULL handle ("" when none). Valid until the next such failure on this thread. */
const char* tomo_last_create_error(void);

#ifdef __cplusplus
} /* extern "C" */
#endif

#endif /* TOMO_ENGINE_TOMO_C_H */
