// FITS files on cfitsio: a writer that streams images and tables HDU by HDU, and a reader that
// checks what it reads. The engine does not depend on this layer; the tools and the Python
// module do (docs/file-formats.md describes the files the project writes).
//
// Writing is all or nothing: a FitsWriter writes to PATH.partial and renames it to PATH in
// commit(); a writer destroyed without commit() (an exception on the way) removes the partial
// file, so a refused or failed run leaves no output behind. Memory stays bounded whatever the
// size: pixels and rows go to the file as they are written (cfitsio buffers a few blocks).
//
// Axes are given in FITS order, the fastest first: a frames x n_slopes image of one row per
// frame is {n_slopes, frames}; numpy and astropy show it as (frames, n_slopes).
//
// Errors are FitsError, naming the file, the HDU and what was wrong (cfitsio's own message
// included when it has one).
#pragma once

#include <cstdint>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "core/config.hpp"

namespace tomo::io {

class FitsError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// The pixel types the project writes and reads.
enum class Pixel { kUint8, kInt32, kInt64, kFloat32, kFloat64 };
const char* to_string(Pixel p);

// A column of a binary table: name, FITS format ("1J", "1K", "1D", "1E", "16A", ...) and unit.
struct Column {
  std::string name;
  std::string format;
  std::string unit;
};

// FitsError unless `path` can be written: not empty, not a directory, in a folder that exists
// (the tools check their --out before the work whose result it takes).
void check_output_path(const std::string& path);

class FitsWriter {
 public:
  // Opens PATH.partial for writing (an existing PATH is replaced only at commit()).
  explicit FitsWriter(std::string path);
  ~FitsWriter();
  FitsWriter(const FitsWriter&) = delete;
  FitsWriter& operator=(const FitsWriter&) = delete;

  // A new image HDU (the primary one first, then extensions) named `extname`, and pixels are
  // appended to it in order by write(). Returns its number (0: primary), for select().
  int begin_image(const std::string& extname, Pixel type, const std::vector<std::int64_t>& axes);
  // A new binary table HDU with `rows` rows; columns are written by write_column().
  int begin_table(const std::string& extname, const std::vector<Column>& columns,
                  std::int64_t rows);
  // Makes an HDU begun earlier the current one again: its keywords, pixels (appended after
  // those written before) or rows. HDUs may so be filled side by side, frame after frame.
  void select(int hdu);

  // Header keywords of the current HDU.
  void key(const std::string& name, const std::string& value, const std::string& comment = "");
  void key(const std::string& name, const char* value, const std::string& comment = "") {
    key(name, std::string(value), comment);
  }
  void key(const std::string& name, double value, const std::string& comment = "");
  void key(const std::string& name, std::int64_t value, const std::string& comment = "");
  void key(const std::string& name, int value, const std::string& comment = "") {
    key(name, std::int64_t(value), comment);
  }
  void key(const std::string& name, bool value, const std::string& comment = "");
  // A COMMENT card (layout notes and the like).
  void comment(const std::string& text);

  // Appends n pixels to the current image (converted to its type by cfitsio).
  void write(const float* values, std::int64_t n);
  void write(const double* values, std::int64_t n);
  void write(const std::int32_t* values, std::int64_t n);
  void write(const std::int64_t* values, std::int64_t n);
  void write(const std::uint8_t* values, std::int64_t n);

  // Rows first_row .. first_row + n - 1 (0-based) of column `col` (0-based) of the table.
  void write_column(int col, std::int64_t first_row, const double* values, std::int64_t n);
  void write_column(int col, std::int64_t first_row, const std::int64_t* values, std::int64_t n);
  void write_column(int col, std::int64_t first_row, const std::int32_t* values, std::int64_t n);
  void write_column(int col, std::int64_t first_row, const std::vector<std::string>& values);

  // A text (a YAML configuration) as a table of one 'A' column named LINE, one line per row.
  void write_text(const std::string& extname, const std::string& text);

  // Closes the file and renames it to its path; throws if an image was not filled.
  void commit();
  [[nodiscard]] const std::string& path() const { return path_; }

 private:
  struct Hdu {
    std::string name;
    std::int64_t image_size = -1;  // pixels of an image; -1: a table
    std::int64_t written = 0;
  };
  template <class T>
  void write_pixels(int datatype, const T* values, std::int64_t n);
  void check_filled() const;
  [[noreturn]] void fail(const std::string& what, int status) const;
  std::string path_, partial_;
  void* file_ = nullptr;  // fitsfile*
  std::vector<Hdu> hdus_;
  int current_ = -1;
};

// The image HDU of a FitsReader: its name, type and axes (FITS order, fastest first).
struct ImageInfo {
  std::string extname;
  Pixel type = Pixel::kFloat32;
  int bitpix = 0;
  std::vector<std::int64_t> axes;
  [[nodiscard]] std::int64_t size() const;
};

class FitsReader {
 public:
  // Opens PATH for reading: FitsError if it is missing, not FITS or damaged.
  explicit FitsReader(std::string path);
  ~FitsReader();
  FitsReader(const FitsReader&) = delete;
  FitsReader& operator=(const FitsReader&) = delete;

  // Moves to the primary HDU, or to the extension named `extname` (FitsError naming it and the
  // extensions there are when it is missing); has() only tells.
  void primary();
  void move_to(const std::string& extname);
  [[nodiscard]] bool has(const std::string& extname);
  [[nodiscard]] std::vector<std::string> extensions();
  // FitsError when the file ends before the data of its last HDU does (a truncated file:
  // cfitsio itself would only fail on reading the missing part).
  void check_complete();

  // The current HDU as an image (FitsError if it is a table).
  [[nodiscard]] ImageInfo image() const;
  // n pixels from pixel `first` (0-based, in file order) of the current image, converted to
  // the type asked for.
  void read(std::int64_t first, float* out, std::int64_t n) const;
  void read(std::int64_t first, double* out, std::int64_t n) const;
  void read(std::int64_t first, std::int32_t* out, std::int64_t n) const;
  void read(std::int64_t first, std::uint8_t* out, std::int64_t n) const;

  // Header keywords of the current HDU: the value, or the fallback when the key is missing.
  [[nodiscard]] std::string key_string(const std::string& name, const std::string& fallback) const;
  [[nodiscard]] double key_double(const std::string& name, double fallback) const;
  [[nodiscard]] std::int64_t key_int(const std::string& name, std::int64_t fallback) const;

  // The current table: its rows and a column by name (FitsError naming it if missing).
  [[nodiscard]] std::int64_t table_rows() const;
  [[nodiscard]] std::vector<double> column_double(const std::string& name) const;
  [[nodiscard]] std::vector<std::int64_t> column_int(const std::string& name) const;

  // The text of a table written by FitsWriter::write_text (lines joined by newlines).
  [[nodiscard]] std::string read_text(const std::string& extname);

  [[nodiscard]] const std::string& path() const { return path_; }

 private:
  template <class T>
  void read_pixels(int datatype, std::int64_t first, T* out, std::int64_t n) const;
  [[nodiscard]] int column_index(const std::string& name) const;
  [[noreturn]] void fail(const std::string& what, int status) const;
  std::string path_;
  void* file_ = nullptr;  // fitsfile*
  std::string hdu_ = "primary";
};

// The primary image of a FITS file as doubles (a valid-subaperture map), and the parser's
// options that read such files (core/config.hpp: ConfigOptions::read_image).
MapImage read_image(const std::string& path);
ConfigOptions config_options();

}  // namespace tomo::io
