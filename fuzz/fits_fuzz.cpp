// Fuzzes the FITS readers (io/fits.hpp, io/telemetry_files.hpp): the input is written to a
// file in a temporary folder (cfitsio reads files), which is then read the ways the project
// reads files:
//   - read_image (a valid-subaperture or amplitude map);
//   - SlopeFile against the geometry of the preset "small", every frame and the truth read;
//   - FitsReader: every HDU's keywords, a bounded part of each image, every column of each
//     table (after check_complete, as the project's readers do), and the CONFIG text;
//   - FitsReader without check_complete: keywords and a bounded part of the primary image.
// A FitsError is the documented refusal; any other exception or a sanitizer report is a
// finding.
#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <filesystem>
#include <optional>
#include <string>
#include <typeinfo>
#include <vector>

#include "core/config.hpp"
#include "io/fits.hpp"
#include "io/telemetry_files.hpp"

namespace {

[[noreturn]] void finding(const std::string& what) {
  std::fprintf(stderr, "FINDING: %s\n", what.c_str());
  std::fflush(stderr);
  std::abort();
}

// The temporary folder and the file the inputs are written to (removed at exit).
std::string g_dir, g_path;

void remove_temporary() {
  std::error_code ec;
  if (!g_dir.empty()) std::filesystem::remove_all(g_dir, ec);
}

const tomo::SystemGeometry& geometry() {
  static const tomo::SystemGeometry g = tomo::load_config("small");
  return g;
}

// Runs `read`; a FitsError is the documented refusal.
template <class F>
void expect_clean(const char* what, F&& read) {
  try {
    read();
  } catch (const tomo::io::FitsError&) {
  } catch (const std::exception& e) {
    finding(std::string(what) + ": an exception other than FitsError: " + typeid(e).name() + ": " +
            e.what());
  } catch (...) {
    finding(std::string(what) + ": an exception that is not a std::exception");
  }
}

// A bounded part of the current image, in each type the reader converts to.
void read_some_pixels(const tomo::io::FitsReader& r) {
  const tomo::io::ImageInfo info = r.image();
  const std::int64_t n = std::min<std::int64_t>(info.size(), 4096);
  if (n <= 0) return;
  const auto count = static_cast<std::size_t>(n);
  std::vector<double> d(count);
  r.read(0, d.data(), n);
  std::vector<float> f(count);
  r.read(info.size() - n, f.data(), n);
  std::vector<std::int32_t> i(count);
  r.read(0, i.data(), n);
  std::vector<std::uint8_t> b(count);
  r.read(0, b.data(), n);
}

void read_keys(const tomo::io::FitsReader& r) {
  for (const char* key : {"EXTNAME", "BUNIT", "SLOPEORD", "CONFIG", "PROGRAM", "TOMOVER"})
    (void)r.key_string(key, "");
  for (const char* key : {"NSLOPES", "NFRAMES", "NWFS", "NSUBAP", "FIRST", "NVALID", "NX"})
    (void)r.key_int(key, 0);
  for (const char* key : {"FRATE", "PITCH_M", "DIR_X", "RANGE_M", "SIGMA", "DX_M"})
    (void)r.key_double(key, 0.0);
}

// Every HDU: keywords, then the image's pixels or the table's columns.
void read_everything(tomo::io::FitsReader& r) {
  r.check_complete();
  r.primary();
  read_keys(r);
  read_some_pixels(r);
  for (const std::string& e : r.extensions()) {
    expect_clean("move_to", [&] {
      r.move_to(e);
      read_keys(r);
      const std::int64_t fields = r.key_int("TFIELDS", -1);
      if (fields < 0) {
        read_some_pixels(r);
        return;
      }
      (void)r.table_rows();
      for (std::int64_t c = 1; c <= std::min<std::int64_t>(fields, 64); ++c) {
        const std::string name = r.key_string("TTYPE" + std::to_string(c), "");
        if (name.empty()) continue;
        expect_clean("column_double", [&] { (void)r.column_double(name); });
        expect_clean("column_int", [&] { (void)r.column_int(name); });
      }
    });
  }
  if (r.has("CONFIG")) (void)r.read_text("CONFIG");
}

void read_slopes() {
  tomo::io::SlopeFile f(g_path, geometry());
  std::vector<float> frame(std::size_t(geometry().n_slopes()));
  for (std::int64_t k = 0; k < std::min<std::int64_t>(f.frames(), 64); ++k)
    f.read_frame(k, frame.data());
  expect_clean("read_frame past the end", [&] { f.read_frame(f.frames(), frame.data()); });
  if (f.has_truth()) {
    std::vector<double> truth(std::size_t(f.truth_nodes() * f.truth_directions()));
    for (std::int64_t k = 0; k < std::min<std::int64_t>(f.frames(), 8); ++k)
      f.read_truth(k, truth.data());
  }
}

}  // namespace

// cfitsio sizes some buffers from the header before it reads the data, and handles a failed
// allocation as an error (MEMORY_ALLOCATION, a FitsError here): an allocation too large to be
// served returns NULL, as it does outside AddressSanitizer, instead of stopping the run.
// (libFuzzer's -malloc_limit_mb still reports any allocation that succeeds above the limit.)
extern "C" const char* __asan_default_options() { return "allocator_may_return_null=1"; }

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  std::string templ = (std::filesystem::temp_directory_path() / "tomo_fits_fuzz.XXXXXX").string();
  if (mkdtemp(templ.data()) == nullptr) {
    std::perror("mkdtemp");
    std::abort();
  }
  g_dir = templ;
  g_path = g_dir + "/input.fits";
  std::atexit(remove_temporary);
  (void)geometry();
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  {
    const int fd = open(g_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0600);
    if (fd < 0) finding("cannot write the input file");
    std::size_t done = 0;
    while (done < size) {
      const ssize_t n = write(fd, data + done, size - done);
      if (n <= 0) finding("cannot write the input file");
      done += std::size_t(n);
    }
    close(fd);
  }
  expect_clean("read_image", [] { (void)tomo::io::read_image(g_path); });
  expect_clean("SlopeFile", [] { read_slopes(); });
  expect_clean("FitsReader", [] {
    tomo::io::FitsReader r(g_path);
    read_everything(r);
  });
  expect_clean("FitsReader without check_complete", [] {
    tomo::io::FitsReader r(g_path);
    read_keys(r);
    read_some_pixels(r);
  });
  return 0;
}
