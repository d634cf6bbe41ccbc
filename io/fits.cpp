#include "io/fits.hpp"

#include <fitsio.h>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <optional>
#include <sstream>
#include <string_view>

namespace tomo::io {
namespace {

fitsfile* F(void* p) { return static_cast<fitsfile*>(p); }

// cfitsio's message for a status, and the first line of its error stack.
std::string cfitsio_message(int status) {
  char text[FLEN_STATUS] = "";
  fits_get_errstatus(status, text);
  std::string m = text;
  char stack[FLEN_ERRMSG] = "";
  if (fits_read_errmsg(stack) != 0 && stack[0] != '\0' && m.find(stack) == std::string::npos)
    m += std::string(" (") + stack + ")";
  fits_clear_errmsg();
  return m;
}

// Numbers in keywords are read from the keyword's text here, not by cfitsio's conversions
// (fits_read_key with a numeric type): up to cfitsio 4.6.2 those write past a buffer when they
// report a value they cannot convert (heasarc/cfitsio#132), so that a slope file with a value
// such as "(  0" made the reader abort (found by fuzzing, docs/fuzzing.md).

// The value of keyword `name` of the current HDU as its card writes it (a string with its
// quotes), blanks trimmed; `status` as cfitsio sets it (KEY_NO_EXIST: no such keyword).
std::string key_text(fitsfile* f, const std::string& name, int& status) {
  char value[FLEN_VALUE] = "", comment[FLEN_COMMENT] = "";
  status = 0;
  if (fits_read_keyword(f, name.c_str(), value, comment, &status) != 0) {
    fits_clear_errmsg();
    return "";
  }
  std::string text = value;
  const auto first = text.find_first_not_of(' ');
  if (first == std::string::npos) return "";
  return text.substr(first, text.find_last_not_of(' ') - first + 1);
}

// A FITS number: an integer, or a real with an E or D exponent; a leading + allowed.
std::optional<double> fits_real(std::string text) {
  if (!text.empty() && text[0] == '+') text.erase(0, 1);
  std::replace(text.begin(), text.end(), 'D', 'E');
  std::replace(text.begin(), text.end(), 'd', 'e');
  double v = 0;
  const auto r = std::from_chars(text.data(), text.data() + text.size(), v);
  if (r.ec != std::errc() || r.ptr != text.data() + text.size() || !std::isfinite(v)) return {};
  return v;
}

// An integer keyword, as cfitsio reads one: digits, or a real (with a decimal point) cut
// towards zero, or a logical (T: 1, F: 0).
std::optional<std::int64_t> fits_integer(std::string text) {
  if (text == "T" || text == "F") return text == "T" ? 1 : 0;
  if (text.find('.') != std::string::npos) {
    const std::optional<double> v = fits_real(text);
    // Within the range of int64 (2^63), where the cut is defined.
    if (!v || !(std::abs(*v) < 9223372036854775808.0)) return {};
    return static_cast<std::int64_t>(*v);
  }
  if (!text.empty() && text[0] == '+') text.erase(0, 1);
  std::int64_t v = 0;
  const auto r = std::from_chars(text.data(), text.data() + text.size(), v);
  if (r.ec != std::errc() || r.ptr != text.data() + text.size()) return {};
  return v;
}

std::string_view trimmed(std::string_view v) {
  const auto first = v.find_first_not_of(' ');
  if (first == std::string_view::npos) return {};
  return v.substr(first, v.find_last_not_of(' ') - first + 1);
}

// A FITS integer within 64 bits (signed, or unsigned as BZERO = 2^63 of uint64 images), or a
// finite real, in at most 28 characters (cfitsio's messages quote 30 of a value it cannot
// convert into buffers some of which hold 28 more).
bool fits_number(std::string_view v) {
  if (v.empty() || v.size() > 28) return false;
  if (v.find_first_of(".EeDd") != std::string_view::npos)
    return fits_real(std::string(v)).has_value();
  if (v[0] == '+') v.remove_prefix(1);
  const char* end = v.data() + v.size();
  std::int64_t i = 0;
  std::uint64_t u = 0;
  const auto as_signed = std::from_chars(v.data(), end, i);
  const auto as_unsigned = std::from_chars(v.data(), end, u);
  return (as_signed.ec == std::errc() && as_signed.ptr == end) ||
         (as_unsigned.ec == std::errc() && as_unsigned.ptr == end);
}

// The value of a header card ("KEYWORD = value / comment", "=" in column 9) as cfitsio
// parses it: a string with its quotes, a complex "(re, im)", or the text before the comment,
// blanks trimmed.
std::string_view card_value(std::string_view card) {
  std::string_view v = trimmed(card.substr(9));
  if (v.empty() || v[0] == '\'') return v;
  if (v[0] == '(')
    return v.substr(0, v.find(')') == std::string_view::npos ? v.size() : v.find(')') + 1);
  return trimmed(v.substr(0, v.find('/')));
}

// Whether a card's value is one of FITS's: nothing, a string, a logical, a number or a
// complex of two numbers (in at most 28 characters, as a number).
bool fits_value(std::string_view v) {
  if (v.empty() || v[0] == '\'' || v == "T" || v == "F") return true;
  if (v[0] != '(') return fits_number(v);
  if (v.size() > 28 || v.back() != ')') return false;
  const std::string_view inside = v.substr(1, v.size() - 2);
  const auto comma = inside.find(',');
  return comma != std::string_view::npos && fits_number(trimmed(inside.substr(0, comma))) &&
         fits_number(trimmed(inside.substr(comma + 1)));
}

// Whether cfitsio reads keyword `key` as a number while it parses a header (the structure,
// the scalings and null values; TNULLn of an ASCII table is a string): its value must be one.
bool numeric_keyword(std::string_view key, bool ascii_table) {
  for (std::string_view k :
       {"BITPIX",  "NAXIS",   "PCOUNT", "GCOUNT", "TFIELDS", "THEAP",   "TBCOL",  "TSCAL",
        "TZERO",   "TNULL",   "BSCALE", "BZERO",  "BLANK",   "ZBITPIX", "ZNAXIS", "ZTILE",
        "ZPCOUNT", "ZGCOUNT", "ZBLANK", "ZSCALE", "ZZERO",   "ZTHEAP"}) {
    if (key.substr(0, k.size()) != k ||
        key.find_first_not_of("0123456789", k.size()) != std::string_view::npos)
      continue;
    return !(ascii_table && k == "TNULL");
  }
  return false;
}

// cfitsio (4.2 here, and later versions) writes past its buffers on some values that are not
// FITS values while it parses a header: an unquoted TTYPEn of 70 characters (found by fuzzing,
// docs/fuzzing.md), or values it cannot convert to the numbers it expects (heasarc/cfitsio#132).
// The headers of a file that begins as FITS are checked here before cfitsio reads them:
// FitsError naming the first card whose value is not a FITS value, or not a number where
// cfitsio expects one. The HDUs are followed by their sizes (BITPIX, NAXISn,
// PCOUNT, GCOUNT); where a header or data unit is cut, or the size is not plain (random
// groups), the check ends and cfitsio's own reports the rest.
void check_headers(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  const auto size = static_cast<std::uint64_t>(std::filesystem::file_size(path));
  std::uint64_t at = 0;
  char card[80];
  if (size < 80)
    throw FitsError(path + ": not a readable FITS file: " + std::to_string(size) +
                    " bytes, expected at least one 80-byte header card");
  for (int hdu = 1; at + 80 <= size; ++hdu) {
    std::int64_t bitpix = 0, naxis = 0, pcount = 0, gcount = 1;
    std::vector<std::int64_t> axes;
    bool ascii_table = false;
    for (bool end = false; !end;) {
      if (at + 80 > size) return;  // cut inside the header
      in.seekg(std::streamoff(at));
      if (!in.read(card, sizeof card)) return;
      const std::string_view c(card, sizeof card);
      // Not FITS: refused here, before cfitsio, which takes some first bytes for a compressed
      // file ("BZ": bzip2) and overflowed a buffer decompressing one (found by fuzzing).
      if (hdu == 1 && at == 0 && c.substr(0, 9) != "SIMPLE  =")
        throw FitsError(path + ": not a readable FITS file: it does not begin with 'SIMPLE  ='");
      // A header is ASCII text, bytes 32 to 126 (FITS 4.0, section 4.1.1). cfitsio overflowed
      // a buffer (an abort under _FORTIFY_SOURCE) on a BINTABLE header whose TTYPE1 card held
      // bytes 255 (found by fuzzing: fuzz/findings/fits_header_not_ascii, whose first header
      // also hid the sizes, below).
      for (std::size_t i = 0; i < sizeof card; ++i)
        if (const auto b = static_cast<unsigned char>(card[i]); b < 32 || b > 126)
          throw FitsError(path + ": not a readable FITS file: HDU " + std::to_string(hdu) +
                          ", header card " + std::to_string(at / 80 + 1) + ": byte " +
                          std::to_string(b) + " at column " + std::to_string(i + 1) +
                          ", expected ASCII text (32 to 126)");
      at += 80;
      const std::string_view key = trimmed(c.substr(0, 8));
      end = key == "END";
      // The keywords that give the HDU's structure must have a value ('=' in column 9):
      // without it the check could not follow the HDU sizes to the next header, while cfitsio
      // reads on (the fuzzing finding below had "BITPIX   = -32").
      if (c[8] != '=' &&
          (key == "SIMPLE" || key == "XTENSION" || key == "BITPIX" || key.substr(0, 5) == "NAXIS" ||
           key == "PCOUNT" || key == "GCOUNT" || key == "TFIELDS"))
        throw FitsError(path + ": not a readable FITS file: HDU " + std::to_string(hdu) +
                        ", keyword " + std::string(key) +
                        " without its value indicator '= ' in columns 9 and 10");
      // Commentary keywords take any text after them.
      if (end || key.empty() || key == "COMMENT" || key == "HISTORY" || c[8] != '=') continue;
      const std::string_view v = card_value(c);
      if (key == "XTENSION") ascii_table = v.substr(0, 6) == "'TABLE";
      const bool numeric = numeric_keyword(key, ascii_table);
      const auto refuse = [&](const std::string& expected) {
        throw FitsError(path + ": not a readable FITS file: HDU " + std::to_string(hdu) +
                        ", keyword " + std::string(key) + " = " + std::string(v) + ": not " +
                        expected);
      };
      if (!fits_value(v) || (numeric && !fits_number(v)))
        refuse(numeric ? "a number" : "a FITS value");
      // cfitsio divides by the tile sizes of a compressed image (SIGFPE for 0).
      if (key.substr(0, 5) == "ZTILE" && numeric && !(fits_integer(std::string(v)).value_or(0) > 0))
        refuse("a tile size >= 1");
      auto integer = [&](std::int64_t& out) {
        const std::optional<std::int64_t> i = fits_integer(std::string(v));
        if (i) out = *i;
      };
      if (key == "BITPIX") integer(bitpix);
      if (key == "NAXIS") integer(naxis);
      if (key == "PCOUNT") integer(pcount);
      if (key == "GCOUNT") integer(gcount);
      if (key.size() > 5 && key.substr(0, 5) == "NAXIS") {
        const std::optional<std::int64_t> n = fits_integer(std::string(key.substr(5)));
        if (n && *n >= 1 && *n <= 999) {
          if (axes.size() < std::size_t(*n)) axes.resize(std::size_t(*n), 0);
          integer(axes[std::size_t(*n - 1)]);
        }
      }
    }
    at = (at + 2879) / 2880 * 2880;
    // The data unit's size (|BITPIX| / 8 GCOUNT (PCOUNT + NAXIS1 ... NAXISn) bytes); anything
    // out of the ordinary, or beyond the file, ends the check.
    if (!(naxis >= 0 && naxis <= 999 && axes.size() <= std::size_t(naxis) && pcount >= 0 &&
          gcount >= 0 &&
          (bitpix == 8 || bitpix == 16 || bitpix == 32 || bitpix == 64 || bitpix == -32 ||
           bitpix == -64)))
      return;
    axes.resize(std::size_t(naxis), 0);
    if (naxis > 1 && axes[0] == 0) return;  // random groups
    std::uint64_t pixels = naxis > 0 ? 1 : 0;
    for (std::int64_t a : axes) {
      if (a < 0 || (a > 0 && pixels > size / std::uint64_t(a))) return;
      pixels *= std::uint64_t(a);
    }
    if (at > size || std::uint64_t(pcount) > size || pixels > size) return;
    const std::uint64_t per_group = std::uint64_t(pcount) + pixels;  // at most 2 x size
    if (gcount > 0 && per_group > size / std::uint64_t(gcount)) return;
    const std::uint64_t bytes =
        std::uint64_t(std::abs(bitpix) / 8) * std::uint64_t(gcount) * per_group;
    if (bytes > size - at) return;
    at += (bytes + 2879) / 2880 * 2880;
  }
}

int bitpix_of(Pixel p) {
  switch (p) {
    case Pixel::kUint8: return BYTE_IMG;
    case Pixel::kInt32: return LONG_IMG;
    case Pixel::kInt64: return LONGLONG_IMG;
    case Pixel::kFloat32: return FLOAT_IMG;
    case Pixel::kFloat64: return DOUBLE_IMG;
  }
  return FLOAT_IMG;
}

}  // namespace

const char* to_string(Pixel p) {
  switch (p) {
    case Pixel::kUint8: return "uint8 (BITPIX 8)";
    case Pixel::kInt32: return "int32 (BITPIX 32)";
    case Pixel::kInt64: return "int64 (BITPIX 64)";
    case Pixel::kFloat32: return "float32 (BITPIX -32)";
    case Pixel::kFloat64: return "float64 (BITPIX -64)";
  }
  return "?";
}

std::int64_t ImageInfo::size() const {
  std::int64_t n = axes.empty() ? 0 : 1;
  for (std::int64_t a : axes) n *= a;
  return n;
}

// ---- writer

void check_output_path(const std::string& path) {
  if (path.empty()) throw FitsError("FITS output: an empty path");
  const std::filesystem::path dir = std::filesystem::path(path).parent_path();
  if (!dir.empty() && !std::filesystem::is_directory(dir))
    throw FitsError(path + ": cannot write here, no directory " + dir.string());
  if (std::filesystem::is_directory(path)) throw FitsError(path + ": a directory, not a file");
}

FitsWriter::FitsWriter(std::string path) : path_(std::move(path)), partial_(path_ + ".partial") {
  check_output_path(path_);
  int status = 0;
  fitsfile* f = nullptr;
  std::error_code ec;
  std::filesystem::remove(partial_, ec);  // a stale one, from a run that was killed
  if (fits_create_diskfile(&f, partial_.c_str(), &status) != 0)
    throw FitsError(path_ + ": cannot create " + partial_ + ": " + cfitsio_message(status));
  file_ = f;
}

FitsWriter::~FitsWriter() {
  if (file_ == nullptr) return;
  int status = 0;
  fits_close_file(F(file_), &status);
  std::error_code ec;
  std::filesystem::remove(partial_, ec);
}

void FitsWriter::fail(const std::string& what, int status) const {
  const std::string hdu = current_ >= 0 ? hdus_[std::size_t(current_)].name : "none";
  throw FitsError(path_ + " (HDU " + hdu + "): " + what +
                  (status != 0 ? ": " + cfitsio_message(status) : std::string()));
}

void FitsWriter::check_filled() const {
  for (const Hdu& h : hdus_)
    if (h.image_size >= 0 && h.written != h.image_size)
      throw FitsError(path_ + " (HDU " + h.name + "): the image holds " +
                      std::to_string(h.written) + " of its " + std::to_string(h.image_size) +
                      " pixels");
}

int FitsWriter::begin_image(const std::string& extname, Pixel type,
                            const std::vector<std::int64_t>& axes) {
  std::vector<LONGLONG> n(axes.begin(), axes.end());
  int status = 0;
  if (!hdus_.empty()) select(int(hdus_.size()) - 1);  // a new HDU goes after the last one
  Hdu h{extname, axes.empty() ? 0 : 1, 0};            // no axes: an HDU of header only
  for (std::int64_t a : axes) h.image_size *= a;
  if (fits_create_imgll(F(file_), bitpix_of(type), int(n.size()), n.data(), &status) != 0)
    throw FitsError(path_ + " (HDU " + extname +
                    "): cannot create the image: " + cfitsio_message(status));
  hdus_.push_back(h);  // only once cfitsio has it: a refused HDU leaves no trace
  current_ = int(hdus_.size()) - 1;
  if (!extname.empty()) key("EXTNAME", extname);
  return current_;
}

int FitsWriter::begin_table(const std::string& extname, const std::vector<Column>& columns,
                            std::int64_t rows) {
  std::vector<char*> names, formats, units;
  for (const Column& c : columns) {
    names.push_back(const_cast<char*>(c.name.c_str()));
    formats.push_back(const_cast<char*>(c.format.c_str()));
    units.push_back(const_cast<char*>(c.unit.c_str()));
  }
  if (hdus_.empty()) begin_image("", Pixel::kUint8, {});  // a table cannot be the primary HDU
  select(int(hdus_.size()) - 1);
  int status = 0;
  if (fits_create_tbl(F(file_), BINARY_TBL, LONGLONG(rows), int(columns.size()), names.data(),
                      formats.data(), units.data(), extname.c_str(), &status) != 0)
    throw FitsError(path_ + " (HDU " + extname +
                    "): cannot create the table: " + cfitsio_message(status));
  hdus_.push_back({extname, -1, 0});  // only once cfitsio has it
  current_ = int(hdus_.size()) - 1;
  return current_;
}

void FitsWriter::select(int hdu) {
  if (hdu < 0 || hdu >= int(hdus_.size())) fail("no HDU " + std::to_string(hdu), 0);
  if (hdu == current_) return;
  int status = 0, type = 0;
  if (fits_movabs_hdu(F(file_), hdu + 1, &type, &status) != 0)
    fail("cannot move to HDU " + hdus_[std::size_t(hdu)].name, status);
  current_ = hdu;
}

void FitsWriter::key(const std::string& name, const std::string& value,
                     const std::string& comment) {
  int status = 0;
  if (fits_update_key_longstr(F(file_), name.c_str(), value.c_str(), comment.c_str(), &status) != 0)
    fail("cannot write keyword " + name, status);
}

void FitsWriter::key(const std::string& name, double value, const std::string& comment) {
  int status = 0;
  if (fits_update_key_dbl(F(file_), name.c_str(), value, -17, comment.c_str(), &status) != 0)
    fail("cannot write keyword " + name, status);
}

void FitsWriter::key(const std::string& name, std::int64_t value, const std::string& comment) {
  int status = 0;
  LONGLONG v = value;
  if (fits_update_key(F(file_), TLONGLONG, name.c_str(), &v, comment.c_str(), &status) != 0)
    fail("cannot write keyword " + name, status);
}

void FitsWriter::key(const std::string& name, bool value, const std::string& comment) {
  int status = 0;
  int v = value ? 1 : 0;
  if (fits_update_key(F(file_), TLOGICAL, name.c_str(), &v, comment.c_str(), &status) != 0)
    fail("cannot write keyword " + name, status);
}

void FitsWriter::comment(const std::string& text) {
  int status = 0;
  if (fits_write_comment(F(file_), text.c_str(), &status) != 0)
    fail("cannot write a comment", status);
}

template <class T>
void FitsWriter::write_pixels(int datatype, const T* values, std::int64_t n) {
  if (current_ < 0) fail("pixels written before any image", 0);
  Hdu& h = hdus_[std::size_t(current_)];
  if (h.image_size < 0) fail("pixels written to a table", 0);
  if (h.written + n > h.image_size)
    fail("more pixels than the image holds (" + std::to_string(h.image_size) + ")", 0);
  int status = 0;
  if (n > 0 && fits_write_img(F(file_), datatype, LONGLONG(h.written + 1), LONGLONG(n),
                              const_cast<T*>(values), &status) != 0)
    fail("cannot write pixels", status);
  h.written += n;
}

void FitsWriter::write(const float* v, std::int64_t n) { write_pixels(TFLOAT, v, n); }
void FitsWriter::write(const double* v, std::int64_t n) { write_pixels(TDOUBLE, v, n); }
void FitsWriter::write(const std::int32_t* v, std::int64_t n) { write_pixels(TINT, v, n); }
void FitsWriter::write(const std::int64_t* v, std::int64_t n) { write_pixels(TLONGLONG, v, n); }
void FitsWriter::write(const std::uint8_t* v, std::int64_t n) { write_pixels(TBYTE, v, n); }

void FitsWriter::write_column(int col, std::int64_t first_row, const double* values,
                              std::int64_t n) {
  int status = 0;
  if (fits_write_col(F(file_), TDOUBLE, col + 1, first_row + 1, 1, n, const_cast<double*>(values),
                     &status) != 0)
    fail("cannot write column " + std::to_string(col + 1), status);
}

void FitsWriter::write_column(int col, std::int64_t first_row, const std::int64_t* values,
                              std::int64_t n) {
  int status = 0;
  std::vector<LONGLONG> v(values, values + n);
  if (fits_write_col(F(file_), TLONGLONG, col + 1, first_row + 1, 1, n, v.data(), &status) != 0)
    fail("cannot write column " + std::to_string(col + 1), status);
}

void FitsWriter::write_column(int col, std::int64_t first_row, const std::int32_t* values,
                              std::int64_t n) {
  int status = 0;
  if (fits_write_col(F(file_), TINT, col + 1, first_row + 1, 1, n,
                     const_cast<std::int32_t*>(values), &status) != 0)
    fail("cannot write column " + std::to_string(col + 1), status);
}

void FitsWriter::write_column(int col, std::int64_t first_row,
                              const std::vector<std::string>& values) {
  std::vector<char*> p;
  for (const std::string& s : values) p.push_back(const_cast<char*>(s.c_str()));
  int status = 0;
  if (fits_write_col(F(file_), TSTRING, col + 1, first_row + 1, 1, LONGLONG(p.size()), p.data(),
                     &status) != 0)
    fail("cannot write column " + std::to_string(col + 1), status);
}

void FitsWriter::commit() {
  check_filled();
  int status = 0;
  fits_close_file(F(file_), &status);
  file_ = nullptr;
  if (status != 0) {
    std::error_code ec;
    std::filesystem::remove(partial_, ec);
    throw FitsError(path_ + ": cannot close " + partial_ + ": " + cfitsio_message(status));
  }
  std::error_code ec;
  std::filesystem::rename(partial_, path_, ec);
  if (ec) {
    std::filesystem::remove(partial_, ec);
    throw FitsError(path_ + ": cannot move " + partial_ + " there: " + ec.message());
  }
}

// ---- reader

FitsReader::FitsReader(std::string path) : path_(std::move(path)) {
  if (!std::filesystem::exists(path_)) throw FitsError(path_ + ": no such file");
  if (std::filesystem::is_regular_file(path_)) check_headers(path_);
  int status = 0;
  fitsfile* f = nullptr;
  if (fits_open_diskfile(&f, path_.c_str(), READONLY, &status) != 0)
    throw FitsError(path_ + ": not a readable FITS file: " + cfitsio_message(status));
  file_ = f;
}

FitsReader::~FitsReader() {
  int status = 0;
  if (file_ != nullptr) fits_close_file(F(file_), &status);
}

void FitsReader::fail(const std::string& what, int status) const {
  throw FitsError(path_ + " (HDU " + hdu_ + "): " + what +
                  (status != 0 ? ": " + cfitsio_message(status) : std::string()));
}

void FitsReader::primary() {
  int status = 0, type = 0;
  if (fits_movabs_hdu(F(file_), 1, &type, &status) != 0) fail("no primary HDU", status);
  hdu_ = "primary";
}

std::vector<std::string> FitsReader::extensions() {
  int status = 0, n = 0, type = 0, current = 0;
  fits_get_hdu_num(F(file_), &current);
  if (fits_get_num_hdus(F(file_), &n, &status) != 0) fail("cannot count the HDUs", status);
  std::vector<std::string> names;
  for (int i = 2; i <= n; ++i) {
    if (fits_movabs_hdu(F(file_), i, &type, &status) != 0)
      fail("cannot read HDU " + std::to_string(i), status);
    char value[FLEN_VALUE] = "";
    int s = 0;
    fits_read_key(F(file_), TSTRING, "EXTNAME", value, nullptr, &s);
    names.push_back(s == 0 ? value : "(unnamed " + std::to_string(i) + ")");
  }
  fits_movabs_hdu(F(file_), current, &type, &status);
  return names;
}

void FitsReader::check_complete() {
  int status = 0, n = 0, type = 0, current = 0;
  fits_get_hdu_num(F(file_), &current);
  if (fits_get_num_hdus(F(file_), &n, &status) != 0) fail("cannot count the HDUs", status);
  LONGLONG head = 0, start = 0, end = 0;
  if (fits_movabs_hdu(F(file_), n, &type, &status) != 0 ||
      fits_get_hduaddrll(F(file_), &head, &start, &end, &status) != 0)
    fail("cannot read the last HDU (a truncated file?)", status);
  const auto size = std::filesystem::file_size(path_);
  fits_movabs_hdu(F(file_), current, &type, &status);
  // The data end is rounded up to whole 2880-byte blocks by FITS; a file shorter than the
  // data itself is truncated, and one longer holds a part of an HDU whose header cfitsio could
  // not read (a file cut inside a header).
  if (LONGLONG(size) < end)
    throw FitsError(path_ + ": truncated: " + std::to_string(size) + " bytes, its HDU " +
                    std::to_string(n) + " ends at byte " + std::to_string(end));
  if (LONGLONG(size) > end)
    throw FitsError(path_ + ": truncated or damaged: " + std::to_string(LONGLONG(size) - end) +
                    " bytes after its last readable HDU (" + std::to_string(n) +
                    ", ending at byte " + std::to_string(end) + ")");
}

bool FitsReader::has(const std::string& extname) {
  for (const std::string& e : extensions())
    if (e == extname) return true;
  return false;
}

void FitsReader::move_to(const std::string& extname) {
  int status = 0;
  if (fits_movnam_hdu(F(file_), ANY_HDU, const_cast<char*>(extname.c_str()), 0, &status) != 0) {
    fits_clear_errmsg();
    std::string there;
    for (const std::string& e : extensions()) there += (there.empty() ? "" : ", ") + e;
    fail("no extension " + extname + " (there are: " + (there.empty() ? "none" : there) + ")", 0);
  }
  hdu_ = extname;
}

ImageInfo FitsReader::image() const {
  int status = 0, type = 0;
  if (fits_get_hdu_type(F(file_), &type, &status) != 0 || type != IMAGE_HDU)
    fail("expected an image, found a table", status);
  int bitpix = 0, naxis = 0;
  LONGLONG n[9] = {};
  if (fits_get_img_paramll(F(file_), 9, &bitpix, &naxis, n, &status) != 0)
    fail("cannot read the image's size", status);
  ImageInfo info;
  info.extname = hdu_;
  info.bitpix = bitpix;
  info.axes.assign(n, n + std::min(naxis, 9));
  switch (bitpix) {
    case BYTE_IMG: info.type = Pixel::kUint8; break;
    case LONG_IMG: info.type = Pixel::kInt32; break;
    case LONGLONG_IMG: info.type = Pixel::kInt64; break;
    case DOUBLE_IMG: info.type = Pixel::kFloat64; break;
    case FLOAT_IMG: info.type = Pixel::kFloat32; break;
    default:
      fail("an image of BITPIX " + std::to_string(bitpix) + ", expected 8, 32, 64, -32 or -64", 0);
  }
  return info;
}

template <class T>
void FitsReader::read_pixels(int datatype, std::int64_t first, T* out, std::int64_t n) const {
  int status = 0, anynul = 0;
  if (n > 0 && fits_read_img(F(file_), datatype, LONGLONG(first + 1), LONGLONG(n), nullptr, out,
                             &anynul, &status) != 0)
    fail("cannot read pixels " + std::to_string(first) + " to " + std::to_string(first + n - 1) +
             " (a truncated file?)",
         status);
}

void FitsReader::read(std::int64_t first, float* out, std::int64_t n) const {
  read_pixels(TFLOAT, first, out, n);
}
void FitsReader::read(std::int64_t first, double* out, std::int64_t n) const {
  read_pixels(TDOUBLE, first, out, n);
}
void FitsReader::read(std::int64_t first, std::int32_t* out, std::int64_t n) const {
  read_pixels(TINT, first, out, n);
}
void FitsReader::read(std::int64_t first, std::uint8_t* out, std::int64_t n) const {
  read_pixels(TBYTE, first, out, n);
}

std::string FitsReader::key_string(const std::string& name, const std::string& fallback) const {
  int status = 0;
  char* value = nullptr;
  if (fits_read_key_longstr(F(file_), name.c_str(), &value, nullptr, &status) != 0) {
    fits_clear_errmsg();
    if (status == KEY_NO_EXIST) return fallback;
    fail("cannot read keyword " + name, status);
  }
  std::string v = value;
  fits_free_memory(value, &status);
  return v;
}

double FitsReader::key_double(const std::string& name, double fallback) const {
  int status = 0;
  const std::string text = key_text(F(file_), name, status);
  if (status == KEY_NO_EXIST) return fallback;
  if (status != 0) fail("cannot read keyword " + name, status);
  if (text == "T" || text == "F") return text == "T" ? 1.0 : 0.0;  // as cfitsio reads them
  const std::optional<double> v = fits_real(text);
  if (!v) fail("cannot read keyword " + name + " as a number: got '" + text + "'", 0);
  return *v;
}

std::int64_t FitsReader::key_int(const std::string& name, std::int64_t fallback) const {
  int status = 0;
  const std::string text = key_text(F(file_), name, status);
  if (status == KEY_NO_EXIST) return fallback;
  if (status != 0) fail("cannot read keyword " + name, status);
  const std::optional<std::int64_t> v = fits_integer(text);
  if (!v) fail("cannot read keyword " + name + " as an integer: got '" + text + "'", 0);
  return *v;
}

std::int64_t FitsReader::table_rows() const {
  int status = 0, type = 0;
  if (fits_get_hdu_type(F(file_), &type, &status) != 0 || type != BINARY_TBL)
    fail("expected a binary table", status);
  LONGLONG rows = 0;
  if (fits_get_num_rowsll(F(file_), &rows, &status) != 0) fail("cannot count the rows", status);
  return rows;
}

int FitsReader::column_index(const std::string& name) const {
  int status = 0, col = 0;
  if (fits_get_colnum(F(file_), CASEINSEN, const_cast<char*>(name.c_str()), &col, &status) != 0) {
    fits_clear_errmsg();
    fail("no column " + name, 0);
  }
  return col;
}

std::vector<double> FitsReader::column_double(const std::string& name) const {
  const std::int64_t rows = table_rows();
  const int col = column_index(name);
  std::vector<double> v(static_cast<std::size_t>(rows));
  int status = 0, anynul = 0;
  if (rows > 0 &&
      fits_read_col(F(file_), TDOUBLE, col, 1, 1, rows, nullptr, v.data(), &anynul, &status) != 0)
    fail("cannot read column " + name, status);
  return v;
}

std::vector<std::int64_t> FitsReader::column_int(const std::string& name) const {
  const std::int64_t rows = table_rows();
  const int col = column_index(name);
  std::vector<LONGLONG> v(static_cast<std::size_t>(rows));
  int status = 0, anynul = 0;
  if (rows > 0 &&
      fits_read_col(F(file_), TLONGLONG, col, 1, 1, rows, nullptr, v.data(), &anynul, &status) != 0)
    fail("cannot read column " + name, status);
  return {v.begin(), v.end()};
}

// ---- text

void FitsWriter::write_text(const std::string& extname, const std::string& text) {
  std::vector<std::string> lines;
  std::istringstream in(text);
  std::size_t width = 1;
  for (std::string line; std::getline(in, line);) {
    width = std::max(width, line.size());
    lines.push_back(line);
  }
  begin_table(extname, {{"LINE", std::to_string(width) + "A", ""}}, std::int64_t(lines.size()));
  key("CONTENT", "text, one line per row", "read the rows in order, joined by newlines");
  if (!lines.empty()) write_column(0, 0, lines);
}

std::string FitsReader::read_text(const std::string& extname) {
  move_to(extname);
  const std::int64_t rows = table_rows();
  const int col = column_index("LINE");
  int status = 0, type = 0;
  long repeat = 0, width = 0;
  if (fits_get_coltype(F(file_), col, &type, &repeat, &width, &status) != 0 || type != TSTRING)
    fail("column LINE is not text", status);
  std::string out;
  std::vector<char> buffer(std::size_t(repeat) + 1);
  for (std::int64_t k = 0; k < rows; ++k) {
    char* p = buffer.data();
    int anynul = 0;
    if (fits_read_col(F(file_), TSTRING, col, k + 1, 1, 1, nullptr, &p, &anynul, &status) != 0)
      fail("cannot read line " + std::to_string(k), status);
    out += p;
    out += '\n';
  }
  return out;
}

MapImage read_image(const std::string& path) {
  FitsReader r(path);
  r.check_complete();
  const ImageInfo info = r.image();
  if (info.axes.size() != 2)
    throw FitsError(path + ": an image of " + std::to_string(info.axes.size()) +
                    " axes, expected 2");
  MapImage m;
  m.nx = int(info.axes[0]);
  m.ny = int(info.axes[1]);
  m.values.resize(std::size_t(info.size()));
  r.read(0, m.values.data(), info.size());
  return m;
}

ConfigOptions config_options() { return {.read_image = read_image, .base_dir = ""}; }

}  // namespace tomo::io
