/* rtc_example: drives the reconstructor through the C interface, as an RTC written in C would.
 *
 *   rtc_example [PRESET_OR_FILE [FRAMES]]     (defaults: small, 100)
 *
 * Creates a reconstructor, prints its sizes, feeds it FRAMES frames of synthetic slopes (a
 * smooth travelling pattern plus deterministic pseudo-random noise, radians), with one NaN
 * slope in every 7th frame and a whole WFS flagged in one frame, updates the layer winds once
 * between frames, and checks every return code and the frame statuses. Prints the status of
 * the last frame and the rms of science output 0 (nm). Also shows that an invalid
 * configuration and a wrongly sized frame are refused with a code and a message.
 * Exit status: 0 on success, 1 on any failure, 2 on bad command-line arguments.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>

#include "c_api/tomo_c.h"

/* Reports a failed call (code, name and the handle's message) and jumps to cleanup. */
#define CHECK(call)                                                                    \
  do {                                                                                 \
    const int rc_ = (call);                                                            \
    if (rc_ != TOMO_OK) {                                                              \
      fprintf(stderr, "rtc_example: %s failed: %s: %s\n", #call, tomo_error_name(rc_), \
              tomo_rtc_last_error(rtc));                                               \
      goto done;                                                                       \
    }                                                                                  \
  } while (0)

/* A check of a value the example expects; jumps to cleanup when it fails. */
#define EXPECT(cond, what)                                         \
  do {                                                             \
    if (!(cond)) {                                                 \
      fprintf(stderr, "rtc_example: frame %d: %s\n", frame, what); \
      goto done;                                                   \
    }                                                              \
  } while (0)

/* Deterministic pseudo-random numbers in [-0.5, 0.5) (a 32-bit LCG). */
static double uniform(unsigned long* state) {
  *state = (*state * 1664525UL + 1013904223UL) & 0xffffffffUL;
  return (double)(*state) / 4294967296.0 - 0.5;
}

/* One frame of synthetic slopes, radians: a smooth pattern moving with the frame index, plus
 * white noise of 20 nrad. */
static void synthetic_slopes(float* slopes, size_t n, int frame, unsigned long* state) {
  size_t i;
  for (i = 0; i < n; ++i) {
    const double phase = 0.21 * (double)i + 0.13 * (double)frame;
    slopes[i] = (float)(2e-7 * sin(phase) + 1e-7 * cos(0.05 * (double)i) + 2e-8 * uniform(state));
  }
}

static int parse_frames(const char* text, int* frames) {
  char* end = NULL;
  const long v = strtol(text, &end, 10);
  if (end == text || *end != '\0' || v < 1 || v > 1000000) return 0;
  *frames = (int)v;
  return 1;
}

/* An invalid configuration: the key is misspelt. Returns 1 when it is refused as expected. */
static int show_config_error(void) {
  const char* yaml = "telescope: {diamter_m: 4.0}\n"
                     "frame_rate_hz: 100\n";
  tomo_rtc* bad = NULL;
  const int rc = tomo_rtc_create_from_string(yaml, NULL, 0, NULL, &bad);
  if (rc != TOMO_ERR_CONFIG || bad != NULL) {
    fprintf(stderr, "rtc_example: an invalid configuration was not refused (%s)\n",
            tomo_error_name(rc));
    tomo_rtc_destroy(bad);
    return 0;
  }
  printf("invalid configuration refused as expected: %s: %s\n", tomo_error_name(rc),
         tomo_last_create_error());
  return 1;
}

int main(int argc, char** argv) {
  const char* source = argc > 1 ? argv[1] : "small";
  int n_frames = 100;
  int status_code = 1;
  int frame = -1;
  tomo_rtc* rtc = NULL;
  tomo_rtc_options options;
  tomo_frame_status st;
  float* slopes = NULL;
  float* science = NULL;
  double* wind_x = NULL;
  double* wind_y = NULL;
  size_t n_slopes, science_size, i;
  int n_layers, n_wfs, nan_wfs_subaps, flag_wfs, flag_frame, wind_frame, w, rc, nx, ny;
  unsigned long rng = 12345UL;
  double sum2 = 0.0;

  if (argc > 3 || (argc > 2 && !parse_frames(argv[2], &n_frames))) {
    fprintf(stderr, "usage: rtc_example [PRESET_OR_FILE [FRAMES >= 1]]\n");
    return 2;
  }
  if (tomo_api_version() < TOMO_API_VERSION) {
    fprintf(stderr, "rtc_example: built against tomo_c.h version %d, linked with version %d\n",
            TOMO_API_VERSION, tomo_api_version());
    return 1;
  }
  if (!show_config_error()) return 1;

  tomo_rtc_default_options(&options);
  tomo_frame_status_init(&st);
  options.threads = 2;
  rc = tomo_rtc_create_from_file(source, NULL, 0, &options, &rtc);
  if (rc != TOMO_OK) {
    fprintf(stderr, "rtc_example: cannot create a reconstructor from '%s': %s: %s\n", source,
            tomo_error_name(rc), tomo_last_create_error());
    return 1;
  }

  n_slopes = tomo_rtc_n_slopes(rtc);
  science_size = tomo_rtc_science_size(rtc);
  n_layers = tomo_rtc_n_layers(rtc);
  n_wfs = tomo_rtc_n_wfs(rtc);
  CHECK(tomo_rtc_science_grid(rtc, &nx, &ny, NULL, NULL, NULL));
  printf("%s: %zu slopes, %zu unknowns, %d layers, %d WFS, %d science outputs of %zu nodes "
         "(%d x %d)\n",
         source, n_slopes, tomo_rtc_n_unknowns(rtc), n_layers, n_wfs, tomo_rtc_n_science(rtc),
         science_size, nx, ny);
  for (w = 0; w < n_wfs; ++w) {
    int nv;
    size_t first;
    CHECK(tomo_rtc_wfs_layout(rtc, w, &nv, &first));
    printf("  WFS %d: %d valid subapertures, slopes %zu..%zu\n", w, nv, first,
           first + 2 * (size_t)nv - 1);
  }
  CHECK(tomo_rtc_wfs_layout(rtc, 0, &nan_wfs_subaps, NULL));

  slopes = (float*)malloc(n_slopes * sizeof(float));
  science = (float*)malloc(science_size * sizeof(float));
  wind_x = (double*)malloc((size_t)n_layers * sizeof(double));
  wind_y = (double*)malloc((size_t)n_layers * sizeof(double));
  if (slopes == NULL || science == NULL || wind_x == NULL || wind_y == NULL) {
    fprintf(stderr, "rtc_example: out of memory\n");
    goto done;
  }

  /* A wrongly sized frame is refused and changes nothing. */
  rc = tomo_rtc_reconstruct(rtc, slopes, n_slopes - 1, NULL);
  if (rc != TOMO_ERR_SIZE) {
    fprintf(stderr, "rtc_example: a short frame was not refused (%s)\n", tomo_error_name(rc));
    goto done;
  }
  printf("short frame refused as expected: %s: %s\n", tomo_error_name(rc),
         tomo_rtc_last_error(rtc));

  flag_wfs = n_wfs - 1;
  flag_frame = n_frames / 2;
  wind_frame = n_frames / 3;
  for (frame = 0; frame < n_frames; ++frame) {
    const int inject_nan = frame % 7 == 3 && frame != flag_frame;
    synthetic_slopes(slopes, n_slopes, frame, &rng);
    if (inject_nan) slopes[frame % nan_wfs_subaps] = NAN; /* an x slope of WFS 0 */
    if (frame == flag_frame) CHECK(tomo_rtc_flag_wfs(rtc, flag_wfs));
    if (frame == wind_frame) {
      /* Between frames: half the winds of the model in use (footprints stay on the grids). */
      int l;
      CHECK(tomo_rtc_wind(rtc, wind_x, wind_y, n_layers));
      for (l = 0; l < n_layers; ++l) {
        wind_x[l] *= 0.5;
        wind_y[l] *= 0.5;
      }
      CHECK(tomo_rtc_update_wind(rtc, wind_x, wind_y, n_layers));
      printf("frame %d: wind update submitted (layer 0: %.2f, %.2f m/s)\n", frame, wind_x[0],
             wind_y[0]);
    }
    CHECK(tomo_rtc_reconstruct(rtc, slopes, n_slopes, &st));
    EXPECT(st.frame == (uint64_t)frame, "unexpected frame index");
    EXPECT(st.nonfinite_subapertures == (inject_nan ? 1 : 0), "unexpected non-finite count");
    EXPECT(st.flagged_wfs == (frame == flag_frame ? 1 : 0), "unexpected flagged WFS count");
    EXPECT(st.model_updated == (frame == wind_frame ? 1 : 0), "unexpected model_updated");
    CHECK(tomo_rtc_science(rtc, 0, science, science_size));
    for (i = 0; i < science_size; ++i) EXPECT(isfinite(science[i]), "non-finite science output");
  }
  frame = n_frames - 1;

  for (i = 0; i < science_size; ++i) sum2 += (double)science[i] * (double)science[i];
  printf("last frame %llu: solver %s, %d iterations, %d offsets used, %d non-finite, %d flagged "
         "subapertures, %d flagged WFS, model updated %d\n",
         (unsigned long long)st.frame, tomo_solver_status_name(st.solver), st.iterations,
         st.offsets_used, st.nonfinite_subapertures, st.flagged_subapertures, st.flagged_wfs,
         st.model_updated);
  printf("science output 0: rms %.3f nm over %zu nodes\n", 1e9 * sqrt(sum2 / (double)science_size),
         science_size);
  status_code = 0;

done:
  free(slopes);
  free(science);
  free(wind_x);
  free(wind_y);
  tomo_rtc_destroy(rtc);
  return status_code;
}
