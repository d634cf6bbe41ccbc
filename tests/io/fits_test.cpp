// The FITS layer: what is written is read back (pixels, keywords, tables, text), a writer that
// is not committed leaves nothing, and bad files are refused naming what is wrong.
#include "io/fits.hpp"

#include <gtest/gtest.h>

#include <cstdlib>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <numeric>

#include "core/config.hpp"
#include "io/telemetry_files.hpp"
#include "tests/support/test_geometry.hpp"

namespace tomo::io {
namespace {

namespace fs = std::filesystem;

std::string temp_path(const std::string& name) {
  return (fs::temp_directory_path() /
          (std::to_string(::testing::UnitTest::GetInstance()->random_seed()) + "_" +
           ::testing::UnitTest::GetInstance()->current_test_info()->name() + "_" + name))
      .string();
}

TEST(Fits, WritesAndReadsImagesKeywordsTablesAndText) {
  const std::string path = temp_path("a.fits");
  {
    FitsWriter w(path);
    w.begin_image("FIRST", Pixel::kFloat32, {3, 2});
    const float a[] = {1.5F, -2.0F, 3.25F};
    w.write(a, 3);  // streamed: row by row
    w.write(a, 3);
    w.key("BUNIT", "rad");
    w.key("ANSWER", 42);
    w.key("PI", 3.141592653589793);
    w.key("FLAG", true);
    const int second = w.begin_image("SECOND", Pixel::kFloat64, {2});
    w.begin_table("TAB", {{"K", "1K", ""}, {"X", "1D", "m"}}, 2);
    const std::int64_t k[] = {7, 8};
    const double x[] = {0.1, 0.2};
    w.write_column(0, 0, k, 2);
    w.write_column(1, 0, x, 2);
    w.select(second);  // HDUs filled side by side
    const double b[] = {1e-300, -0.0};
    w.write(b, 2);
    w.write_text("TEXT", "line one\n  line two\n");
    EXPECT_FALSE(fs::exists(path));  // nothing at the path before commit()
    w.commit();
  }
  ASSERT_TRUE(fs::exists(path));
  EXPECT_FALSE(fs::exists(path + ".partial"));
  FitsReader r(path);
  r.check_complete();
  const ImageInfo first = r.image();
  EXPECT_EQ(first.type, Pixel::kFloat32);
  EXPECT_EQ(first.axes, (std::vector<std::int64_t>{3, 2}));
  std::vector<float> pix(6);
  r.read(0, pix.data(), 6);
  EXPECT_EQ(pix, (std::vector<float>{1.5F, -2.0F, 3.25F, 1.5F, -2.0F, 3.25F}));
  EXPECT_EQ(r.key_string("BUNIT", ""), "rad");
  EXPECT_EQ(r.key_int("ANSWER", 0), 42);
  EXPECT_EQ(r.key_double("PI", 0), 3.141592653589793);  // 17 digits: bit for bit
  EXPECT_EQ(r.key_int("MISSING", -1), -1);
  EXPECT_EQ(r.extensions(), (std::vector<std::string>{"SECOND", "TAB", "TEXT"}));
  r.move_to("SECOND");
  std::vector<double> b(2);
  r.read(0, b.data(), 2);
  EXPECT_EQ(b[0], 1e-300);
  r.move_to("TAB");
  EXPECT_EQ(r.column_int("K"), (std::vector<std::int64_t>{7, 8}));
  EXPECT_EQ(r.column_double("X"), (std::vector<double>{0.1, 0.2}));
  EXPECT_THROW((void)r.column_double("Y"), FitsError);
  EXPECT_EQ(r.read_text("TEXT"), "line one\n  line two\n");
  try {
    r.move_to("NOPE");
    ADD_FAILURE() << "no error for a missing extension";
  } catch (const FitsError& e) {
    EXPECT_NE(std::string(e.what()).find("no extension NOPE (there are: SECOND, TAB, TEXT)"),
              std::string::npos)
        << e.what();
  }
  fs::remove(path);
}

TEST(Fits, AWriterNotCommittedLeavesNothingAndAnImageNotFilledIsRefused) {
  const std::string path = temp_path("b.fits");
  {
    FitsWriter w(path);
    w.begin_image("X", Pixel::kFloat32, {4});
    const float a[] = {1, 2};
    w.write(a, 2);
    EXPECT_THROW(w.commit(), FitsError);  // 2 of 4 pixels
  }
  EXPECT_FALSE(fs::exists(path));
  EXPECT_FALSE(fs::exists(path + ".partial"));
  {
    FitsWriter w(path);
    w.begin_image("X", Pixel::kFloat32, {1});
    const float a[] = {1, 2};
    EXPECT_THROW(w.write(a, 2), FitsError);  // more than the image holds
  }                                          // destroyed without commit: an exception on the way
  EXPECT_FALSE(fs::exists(path));
  EXPECT_THROW(FitsWriter("/nonexistent-directory/x.fits"), FitsError);
}

TEST(Fits, RefusesMissingNonFitsAndTruncatedFiles) {
  EXPECT_THROW(FitsReader(temp_path("missing.fits")), FitsError);
  const std::string text = temp_path("text.fits");
  std::ofstream(text) << "this is not a FITS file\n";
  try {
    FitsReader r(text);
    ADD_FAILURE() << "a text file was opened";
  } catch (const FitsError& e) {
    EXPECT_NE(std::string(e.what()).find("not a readable FITS file"), std::string::npos);
  }
  const std::string path = temp_path("c.fits");
  {
    FitsWriter w(path);
    w.begin_image("X", Pixel::kFloat64, {1000});
    std::vector<double> a(1000, 1.0);
    w.write(a.data(), 1000);
    w.commit();
  }
  fs::resize_file(path, fs::file_size(path) - 2880);  // the last block of data gone
  FitsReader r(path);
  try {
    r.check_complete();
    ADD_FAILURE() << "a truncated file passed";
  } catch (const FitsError& e) {
    EXPECT_NE(std::string(e.what()).find("truncated"), std::string::npos) << e.what();
  }
  fs::remove(text);
  fs::remove(path);
}

// Found by fuzzing (docs/fuzzing.md): cfitsio (4.2, and later) writes past its buffers, and
// the program aborts, on header values that are not FITS values (an unquoted TTYPEn of 70
// characters) or that it cannot convert to the number it expects (a numeric keyword read as
// "(  0 / ...", heasarc/cfitsio#132), and divides by a tile size of 0 (SIGFPE). The reader
// checks the headers first and refuses such files, and reads numbers from a keyword's text
// itself.
std::string write_header(const std::string& path, const std::vector<std::string>& cards) {
  std::string header;
  for (std::string c : cards) {
    c.resize(80, ' ');
    header += c;
  }
  header.resize(2880, ' ');
  std::ofstream(path, std::ios::binary) << header;
  return path;
}

TEST(Fits, RefusesHeaderValuesThatAreNoFitsValues) {
  const std::vector<std::string> start = {"SIMPLE  =                    T",
                                          "BITPIX  =                    8",
                                          "NAXIS   =                    0"};
  for (const std::string& bad : std::vector<std::string>{
           "FIRST   =             (      0 / first slope of this WFS in a frame (0-based)",
           "BIG     = 123456789012345678901234567890123456789012",
           "TTYPE1  =" + std::string(70, 'x'), "NAXIS1  = 'four'",
           "ZTILE2  =                    0"}) {
    std::vector<std::string> cards = start;
    cards.insert(cards.end(), {bad, "END"});
    const std::string path = write_header(temp_path("bad.fits"), cards);
    try {
      FitsReader r(path);
      ADD_FAILURE() << "opened: " << bad;
    } catch (const FitsError& e) {
      EXPECT_NE(std::string(e.what()).find("keyword " + bad.substr(0, bad.find(' '))),
                std::string::npos)
          << e.what();
    }
    fs::remove(path);
  }
  std::vector<std::string> cards = start;
  cards.insert(cards.end(), {"TEXT    = 'seven   '", "REAL    =                 2.75",
                             "EXPD    =               1.5D+2", "NEG     =                 -3.9",
                             "FLAG    =                    T",
                             "COMMENT = any text (commentary: not a value)", "END"});
  const std::string path = write_header(temp_path("keys.fits"), cards);
  FitsReader r(path);
  EXPECT_THROW((void)r.key_int("TEXT", 0), FitsError);
  EXPECT_THROW((void)r.key_double("TEXT", 0), FitsError);
  EXPECT_EQ(r.key_int("REAL", 0), 2);  // cut towards zero, as cfitsio does
  EXPECT_EQ(r.key_int("NEG", 0), -3);
  EXPECT_EQ(r.key_double("EXPD", 0), 150.0);
  EXPECT_EQ(r.key_int("FLAG", 0), 1);
  EXPECT_EQ(r.key_int("MISSING", -1), -1);
  fs::remove(path);
}

// Before cfitsio reads a header: a structural keyword without its value indicator is refused
// (the fuzzing finding that made cfitsio overflow a buffer: "BITPIX   = -32" hid the HDU sizes
// from the check, and cfitsio read on to a BINTABLE header holding bytes 255), and so is a
// header byte outside ASCII text, naming the card.
TEST(Fits, RefusesHeaderBytesThatAreNotAsciiText) {
  const char* src = std::getenv("TOMO_SOURCE_DIR");
  ASSERT_NE(src, nullptr);
  const std::string finding = std::string(src) + "/fuzz/findings/fits_header_not_ascii";
  try {
    (void)read_image(finding);
    ADD_FAILURE() << "read: " << finding;
  } catch (const FitsError& e) {
    EXPECT_NE(std::string(e.what()).find(
                  "HDU 1, keyword BITPIX without its value indicator '= ' in columns 9 and 10"),
              std::string::npos)
        << e.what();
  }
  const std::string path = write_header(
      temp_path("tab.fits"), {"SIMPLE  =                    T", "BITPIX  =                    8",
                              "NAXIS   =                    0", "NOTE    = 'caf\xe9'", "END"});
  try {
    FitsReader r(path);
    ADD_FAILURE() << "opened a header with byte 233";
  } catch (const FitsError& e) {
    EXPECT_NE(std::string(e.what()).find("HDU 1, header card 4: byte 233"), std::string::npos)
        << e.what();
  }
  fs::remove(path);
}

// Found by fuzzing: cfitsio takes a file beginning with "BZ" for bzip2 and overflowed a buffer
// decompressing it (fuzz/findings/fits_bzip2_magic begins "BZEROE  ="). A file that does not
// begin with SIMPLE, or is shorter than one header card, is refused before cfitsio opens it.
TEST(Fits, RefusesAFileThatDoesNotBeginWithSimpleOrIsShorterThanACard) {
  const char* src = std::getenv("TOMO_SOURCE_DIR");
  ASSERT_NE(src, nullptr);
  const std::string finding = std::string(src) + "/fuzz/findings/fits_bzip2_magic";
  ASSERT_TRUE(fs::exists(finding));
  try {
    FitsReader r(finding);
    ADD_FAILURE() << "opened: " << finding;
  } catch (const FitsError& e) {
    EXPECT_NE(std::string(e.what()).find("it does not begin with 'SIMPLE  ='"), std::string::npos)
        << e.what();
  }
  const std::string gz = write_header(temp_path("gz.fits"), {"\x1f\x8b", "END"});
  EXPECT_THROW(FitsReader r(gz), FitsError);
  const std::string short_file = temp_path("short.fits");
  std::ofstream(short_file, std::ios::binary) << "SIMPLE  =";
  try {
    FitsReader r(short_file);
    ADD_FAILURE() << "opened a file of 9 bytes";
  } catch (const FitsError& e) {
    EXPECT_NE(std::string(e.what()).find("9 bytes, expected at least one 80-byte header card"),
              std::string::npos)
        << e.what();
  }
  fs::remove(gz);
  fs::remove(short_file);
}

// A slope file of the test geometry written by the project's own functions is read back frame
// by frame in the engine's order, from either slope order, and checked against the geometry.
TEST(SlopeFile, ReadsBothOrdersAndRefusesAnotherLayout) {
  const SystemGeometry g = test::small_geometry();
  const Index n = g.n_slopes();
  const std::string native = temp_path("native.fits"), inter = temp_path("inter.fits");
  std::vector<float> frame(static_cast<std::size_t>(n));
  std::iota(frame.begin(), frame.end(), 0.0F);
  {
    FitsWriter w(native);
    begin_slopes(w, g, 1, {"test", g.name(), ""});
    w.write(frame.data(), n);
    write_wfs_tables(w, g);
    w.commit();
  }
  {
    // The same slopes interleaved (x, y per subaperture) as another program would write them.
    std::vector<float> xy(static_cast<std::size_t>(n));
    for (int k = 0; k < g.n_wfs(); ++k) {
      const Index f = g.wfs_slope_offset(k), nv = g.wfs()[std::size_t(k)].n_valid();
      for (Index v = 0; v < nv; ++v) {
        xy[std::size_t(f + 2 * v)] = frame[std::size_t(f + v)];
        xy[std::size_t(f + 2 * v + 1)] = frame[std::size_t(f + nv + v)];
      }
    }
    FitsWriter w(inter);
    w.begin_image("SLOPES", Pixel::kFloat32, {n, 1});
    w.key("SLOPEORD", "xyxy");
    w.write(xy.data(), n);
    w.commit();
  }
  for (const std::string& path : {native, inter}) {
    SlopeFile f(path, g);
    EXPECT_EQ(f.frames(), 1);
    std::vector<float> out(static_cast<std::size_t>(n));
    f.read_frame(0, out.data());
    EXPECT_EQ(out, frame) << path;
  }
  EXPECT_TRUE(SlopeFile(native, g).has_wfs_tables());
  EXPECT_FALSE(SlopeFile(inter, g).has_wfs_tables());
  // Another geometry: another slope count, named with both sides.
  const SystemGeometry other = test::small_geometry({"wfs_defaults.subapertures=6"});
  try {
    SlopeFile f(native, other);
    ADD_FAILURE() << "a slope file of another layout was accepted";
  } catch (const FitsError& e) {
    EXPECT_NE(std::string(e.what()).find(std::to_string(n) + " slopes per frame"),
              std::string::npos)
        << e.what();
    EXPECT_NE(std::string(e.what()).find("expects " + std::to_string(other.n_slopes())),
              std::string::npos)
        << e.what();
  }
  fs::remove(native);
  fs::remove(inter);
}

// A valid-subaperture map given as a FITS image, relative to the configuration file's folder,
// read through the I/O layer's parser options; an image of another size is refused.
TEST(ValidSubapertureMap, ReadsAFitsImageRelativeToTheConfigurationFile) {
  const fs::path dir = temp_path("config_dir");
  fs::create_directories(dir);
  {
    FitsWriter w((dir / "mask.fits").string());
    w.begin_image("", Pixel::kInt32, {4, 4});
    const std::int32_t m[16] = {0, 1, 1, 0, 1, 1, 1, 1, 1, 0, 0, 1, 0, 1, 1, 0};
    w.write(m, 16);
    w.commit();
  }
  const fs::path yaml = dir / "c.yaml";
  std::ofstream(yaml) << test::kSmallYaml;
  const Configuration c =
      load_configuration(yaml.string(),
                         {"wfs.1.valid_subapertures=mask.fits", "wfs.1.slope_order=xyxy"},
                         config_options());
  EXPECT_EQ(c.geometry.wfs()[1].valid_index, (std::vector<int>{1, 2, 4, 5, 6, 7, 8, 11, 13, 14}));
  EXPECT_EQ(c.geometry.wfs()[1].slope_order, SlopeOrder::kXyxy);
  {
    FitsWriter w((dir / "small.fits").string());
    w.begin_image("", Pixel::kFloat32, {3, 3});
    const float m[9] = {};
    w.write(m, 9);
    w.commit();
  }
  try {
    (void)load_configuration(yaml.string(), {"wfs.1.valid_subapertures=small.fits"},
                             config_options());
    ADD_FAILURE() << "a 3 x 3 map was accepted for 4 x 4 subapertures";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("an image of 3 x 3"), std::string::npos) << e.what();
  }
  fs::remove_all(dir);
}

// Files without SLOPEORD are read in each WFS's configured order; a file that states its order
// is read in it, whatever the configuration's slope_order.
TEST(SlopeFile, ReadsEachWfsInItsConfiguredOrder) {
  const SystemGeometry g = test::small_geometry({"wfs.2.slope_order=xyxy"});
  const Index n = g.n_slopes();
  std::vector<float> native(static_cast<std::size_t>(n));
  std::iota(native.begin(), native.end(), 1.0F);
  std::vector<float> file = native;  // WFS 2 interleaved, the others as the engine's
  const Index f = g.wfs_slope_offset(2), nv = g.wfs()[2].n_valid();
  for (Index v = 0; v < nv; ++v) {
    file[std::size_t(f + 2 * v)] = native[std::size_t(f + v)];
    file[std::size_t(f + 2 * v + 1)] = native[std::size_t(f + nv + v)];
  }
  const std::string path = temp_path("mixed.fits");
  {
    FitsWriter w(path);
    w.begin_image("SLOPES", Pixel::kFloat32, {n, 1});
    w.write(file.data(), n);
    w.commit();
  }
  SlopeFile in(path, g);
  EXPECT_EQ(in.order(), "configured");
  std::vector<float> out(static_cast<std::size_t>(n));
  in.read_frame(0, out.data());
  EXPECT_EQ(out, native);
  {
    FitsWriter w(path);
    w.begin_image("SLOPES", Pixel::kFloat32, {n, 1});
    w.key("SLOPEORD", "xxyy");
    w.write(file.data(), n);
    w.commit();
  }
  SlopeFile stated(path, g);
  EXPECT_EQ(stated.order(), "xxyy");
  stated.read_frame(0, out.data());
  EXPECT_EQ(out, file);  // read as the file says: xxyy
  fs::remove(path);
}

}  // namespace
}  // namespace tomo::io
