// Tests for image loading, atomic PNG saving, resizing and size limits.
#include "image/image.h"

#include <gtest/gtest.h>
#include <stb/stb_image_write.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <fstream>
#include <random>
#include <string>

#include "util/error.h"
#include "util/files.h"

namespace fusedep {
namespace {

namespace fs = std::filesystem;

// A fresh directory per test, removed afterwards.
class ImageTest : public ::testing::Test {
 protected:
  void SetUp() override {
    static std::atomic<int> counter{0};
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    dir_ = fs::temp_directory_path() /
           ("fusedep-image-test-" + std::to_string(::getpid()) + "-" + info->name() + "-" +
            std::to_string(counter++) + "-" +
            std::to_string(std::chrono::steady_clock::now().time_since_epoch().count()));
    fs::create_directories(dir_);
  }
  void TearDown() override {
    std::error_code ec;
    fs::permissions(dir_, fs::perms::owner_all, fs::perm_options::add, ec);
    fs::remove_all(dir_, ec);
  }

  // Writes a PNG with stb_image_write (independent of SavePng).
  fs::path WritePng(const std::string& name, int w, int h, int channels,
                    const std::vector<std::uint8_t>& px) {
    const fs::path p = dir_ / name;
    EXPECT_TRUE(stbi_write_png(p.c_str(), w, h, channels, px.data(), w * channels));
    return p;
  }

  fs::path WriteBytes(const std::string& name, const std::string& bytes) {
    const fs::path p = dir_ / name;
    std::ofstream(p, std::ios::binary) << bytes;
    return p;
  }

  fs::path dir_;
};

Image RandomImage(int w, int h, unsigned seed) {
  Image img;
  img.width = w;
  img.height = h;
  img.rgb.resize(img.Pixels() * 3);
  std::mt19937 rng(seed);
  for (auto& v : img.rgb) v = static_cast<std::uint8_t>(rng() & 0xff);
  return img;
}

Image Flat(int w, int h, std::uint8_t r, std::uint8_t g, std::uint8_t b) {
  Image img;
  img.width = w;
  img.height = h;
  for (std::size_t i = 0; i < img.Pixels(); ++i) img.rgb.insert(img.rgb.end(), {r, g, b});
  return img;
}

// Expects `f` to throw fusedep::Error whose message names `path`.
template <class F>
void ExpectErrorNaming(F f, const fs::path& path) {
  try {
    f();
    ADD_FAILURE() << "no exception for " << path;
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(path.string()), std::string::npos)
        << "message '" << e.what() << "' does not name " << path;
  } catch (const std::exception& e) {
    ADD_FAILURE() << "not a fusedep::Error: " << e.what();
  }
}

TEST_F(ImageTest, PngRoundTripIsBitExact) {
  for (auto [w, h] : {std::pair{1, 1}, std::pair{37, 23}, std::pair{256, 3}}) {
    const Image img = RandomImage(w, h, static_cast<unsigned>(w * 1000 + h));
    const fs::path p = dir_ / ("round-" + std::to_string(w) + ".png");
    SavePng(p, img);
    ImageInfo info;
    const Image back = LoadImage(p, &info);
    EXPECT_EQ(back.width, w);
    EXPECT_EQ(back.height, h);
    EXPECT_EQ(info.channels, 3);
    EXPECT_EQ(back.rgb, img.rgb);
  }
}

TEST_F(ImageTest, SavePngOverwritesAndLeavesNoTemporaryFile) {
  const fs::path p = dir_ / "out.png";
  SavePng(p, Flat(4, 4, 1, 2, 3));
  SavePng(p, Flat(5, 2, 200, 100, 50));
  const Image back = LoadImage(p);
  EXPECT_EQ(back.width, 5);
  EXPECT_EQ(back.height, 2);
  EXPECT_EQ(back.rgb, Flat(5, 2, 200, 100, 50).rgb);
  int files = 0;
  for (const auto& e : fs::directory_iterator(dir_)) {
    ++files;
    EXPECT_EQ(e.path().filename(), "out.png");
  }
  EXPECT_EQ(files, 1);
}

TEST_F(ImageTest, SavePngCreatesMissingDirectories) {
  const fs::path p = dir_ / "a" / "b" / "out.png";
  SavePng(p, Flat(2, 2, 9, 9, 9));
  EXPECT_EQ(LoadImage(p).rgb, Flat(2, 2, 9, 9, 9).rgb);
}

TEST_F(ImageTest, SavePngRejectsBadImages) {
  Image bad = Flat(3, 3, 0, 0, 0);
  bad.rgb.pop_back();
  ExpectErrorNaming([&] { SavePng(dir_ / "bad.png", bad); }, dir_ / "bad.png");
  ExpectErrorNaming([&] { SavePng(dir_ / "empty.png", Image{}); }, dir_ / "empty.png");
  EXPECT_FALSE(fs::exists(dir_ / "bad.png"));
  EXPECT_FALSE(fs::exists(dir_ / "empty.png"));
}

TEST_F(ImageTest, SavePngIntoUnwritableDirectoryThrowsAndLeavesNothing) {
  if (::geteuid() == 0) GTEST_SKIP() << "root ignores directory permissions";
  const fs::path ro = dir_ / "ro";
  fs::create_directories(ro);
  fs::permissions(ro, fs::perms::owner_read | fs::perms::owner_exec);
  ExpectErrorNaming([&] { SavePng(ro / "x.png", Flat(2, 2, 1, 1, 1)); }, ro / "x.png");
  fs::permissions(ro, fs::perms::owner_all);
  EXPECT_TRUE(fs::is_empty(ro));
}

TEST_F(ImageTest, LoadErrorsNameTheFile) {
  ExpectErrorNaming([&] { LoadImage(dir_ / "missing.png"); }, dir_ / "missing.png");
  fs::create_directories(dir_ / "adir.png");
  ExpectErrorNaming([&] { LoadImage(dir_ / "adir.png"); }, dir_ / "adir.png");
  const fs::path empty = WriteBytes("empty.png", "");
  ExpectErrorNaming([&] { LoadImage(empty); }, empty);
  const fs::path text = WriteBytes("text.png", "this is not an image\n");
  ExpectErrorNaming([&] { LoadImage(text); }, text);

  // A valid PNG cut in half.
  const Image img = RandomImage(64, 64, 5);
  const fs::path good = dir_ / "good.png";
  SavePng(good, img);
  const std::string bytes = ReadFile(good);
  ASSERT_GT(bytes.size(), 100u);
  const fs::path cut = WriteBytes("cut.png", bytes.substr(0, bytes.size() / 2));
  ExpectErrorNaming([&] { LoadImage(cut); }, cut);
  // Only the 8-byte signature and a part of the header.
  const fs::path stub = WriteBytes("stub.png", bytes.substr(0, 20));
  ExpectErrorNaming([&] { LoadImage(stub); }, stub);
}

TEST_F(ImageTest, GreyLoadsAsRgb) {
  const std::vector<std::uint8_t> grey = {0, 64, 128, 255, 17, 200};
  const fs::path p = WritePng("grey.png", 3, 2, 1, grey);
  ImageInfo info;
  const Image img = LoadImage(p, &info);
  EXPECT_EQ(info.channels, 1);
  ASSERT_EQ(img.width, 3);
  ASSERT_EQ(img.height, 2);
  for (std::size_t i = 0; i < grey.size(); ++i)
    for (int c = 0; c < 3; ++c) EXPECT_EQ(img.rgb[3 * i + c], grey[i]) << i;
}

TEST_F(ImageTest, AlphaIsCompositedOverWhite) {
  // RGBA pixels: opaque red, transparent black, half-transparent black, 3/4-opaque blue.
  const std::vector<std::uint8_t> rgba = {255, 0, 0, 255, 0, 0, 0, 0, 0, 0, 0, 128, 0, 0, 255, 191};
  const fs::path p = WritePng("rgba.png", 4, 1, 4, rgba);
  ImageInfo info;
  const Image img = LoadImage(p, &info);
  EXPECT_EQ(info.channels, 4);
  ASSERT_EQ(img.width, 4);
  ASSERT_EQ(img.height, 1);
  // out = c a / 255 + 255 (1 - a / 255), rounded to nearest.
  auto over_white = [](int c, int a) {
    return static_cast<int>(std::lround(c * a / 255.0 + 255.0 - a));
  };
  for (int i = 0; i < 4; ++i)
    for (int c = 0; c < 3; ++c)
      EXPECT_EQ(img.rgb[3 * i + c], over_white(rgba[4 * i + c], rgba[4 * i + 3])) << i << c;
  EXPECT_EQ(img.rgb[0], 255);
  EXPECT_EQ(img.rgb[1], 0);
  EXPECT_EQ(img.rgb[3], 255);  // fully transparent is white
  EXPECT_EQ(img.rgb[6], 127);  // 255 * (1 - 128/255)

  const std::vector<std::uint8_t> ga = {0, 0, 100, 255, 0, 51};
  ImageInfo info2;
  const Image g = LoadImage(WritePng("ga.png", 3, 1, 2, ga), &info2);
  EXPECT_EQ(info2.channels, 2);
  EXPECT_EQ(g.rgb, (std::vector<std::uint8_t>{255, 255, 255, 100, 100, 100, 204, 204, 204}));
}

TEST_F(ImageTest, JpegLoads) {
  const fs::path p = dir_ / "flat.jpg";
  const Image flat = Flat(16, 8, 90, 150, 210);
  ASSERT_TRUE(stbi_write_jpg(p.c_str(), 16, 8, 3, flat.rgb.data(), 95));
  const Image img = LoadImage(p);
  EXPECT_EQ(img.width, 16);
  EXPECT_EQ(img.height, 8);
  for (std::size_t i = 0; i < img.rgb.size(); ++i) EXPECT_NEAR(img.rgb[i], flat.rgb[i], 4) << i;
}

TEST(ImageResize, SizeAndAspect) {
  const Image img = RandomImage(100, 50, 1);
  Image r = ResizeToWidth(img, 40);
  EXPECT_EQ(r.width, 40);
  EXPECT_EQ(r.height, 20);
  EXPECT_EQ(r.rgb.size(), 40u * 20u * 3u);
  r = ResizeToWidth(img, 33);  // 16.5 rounds to 17 (llround rounds halves away from zero)
  EXPECT_EQ(r.width, 33);
  EXPECT_EQ(r.height, 17);
  r = ResizeToWidth(img, 250);
  EXPECT_EQ(r.width, 250);
  EXPECT_EQ(r.height, 125);
  EXPECT_EQ(r.rgb.size(), r.Pixels() * 3);
  r = ResizeToWidth(RandomImage(300, 1, 2), 10);  // height would round to 0
  EXPECT_EQ(r.height, 1);
  r = ResizeToWidth(Flat(1, 1, 5, 6, 7), 50);  // a single pixel upsampled
  EXPECT_EQ(r.width, 50);
  EXPECT_EQ(r.height, 50);
  EXPECT_EQ(r.rgb, Flat(50, 50, 5, 6, 7).rgb);
  r = ResizeToWidth(RandomImage(3, 2, 3), 1);
  EXPECT_EQ(r.width, 1);
  EXPECT_EQ(r.height, 1);
  const Image same = ResizeToWidth(img, 100);
  EXPECT_EQ(same.width, 100);
  EXPECT_EQ(same.height, 50);
  EXPECT_EQ(same.rgb, img.rgb);
}

TEST(ImageResize, FlatStaysFlat) {
  for (int target : {7, 64, 201}) {
    const Image img = Flat(97, 61, 12, 128, 250);
    const Image r = ResizeToWidth(img, target);
    ASSERT_EQ(r.rgb.size(), r.Pixels() * 3);
    for (std::size_t i = 0; i < r.Pixels(); ++i) {
      ASSERT_EQ(r.rgb[3 * i], 12) << target << " " << i;
      ASSERT_EQ(r.rgb[3 * i + 1], 128) << target << " " << i;
      ASSERT_EQ(r.rgb[3 * i + 2], 250) << target << " " << i;
    }
  }
}

TEST(ImageResize, FiltersInLinearLight) {
  // A 1-pixel black/white checkerboard halved: each output is the average of black and white
  // in linear light (0.5), which sRGB-encodes to 188 (0.7354 * 255), not the 8-bit average 128.
  Image img;
  img.width = img.height = 64;
  for (int y = 0; y < 64; ++y)
    for (int x = 0; x < 64; ++x) {
      const std::uint8_t v = (x + y) % 2 ? 255 : 0;
      img.rgb.insert(img.rgb.end(), {v, v, v});
    }
  const Image r = ResizeToWidth(img, 32);
  for (int y = 4; y < 28; ++y)
    for (int x = 4; x < 28; ++x) EXPECT_NEAR(r.rgb[3 * (y * 32 + x)], 188, 2) << x << " " << y;
}

TEST(ImageResize, BadWidthThrows) {
  const Image img = Flat(10, 10, 0, 0, 0);
  EXPECT_THROW(ResizeToWidth(img, 0), Error);
  EXPECT_THROW(ResizeToWidth(img, -3), Error);
  EXPECT_THROW(ResizeToWidth(img, kMaxImageSide + 1), Error);
  EXPECT_THROW(ResizeToWidth(Image{}, 10), Error);  // nothing to resize
  Image short_buffer = Flat(10, 10, 0, 0, 0);
  short_buffer.rgb.resize(10);
  EXPECT_THROW(ResizeToWidth(short_buffer, 5), Error);
}

TEST(ImageSize, CheckImageSizeLimits) {
  EXPECT_NO_THROW(CheckImageSize(1, 1, "x"));
  EXPECT_NO_THROW(CheckImageSize(kMaxImageSide, kMaxImagePixels / kMaxImageSide, "x"));
  EXPECT_THROW(CheckImageSize(0, 10, "x"), Error);
  EXPECT_THROW(CheckImageSize(10, 0, "x"), Error);
  EXPECT_THROW(CheckImageSize(-1, 10, "x"), Error);
  EXPECT_THROW(CheckImageSize(kMaxImageSide + 1, 1, "x"), Error);
  EXPECT_THROW(CheckImageSize(1, kMaxImageSide + 1, "x"), Error);
  EXPECT_THROW(CheckImageSize(kMaxImageSide, kMaxImageSide, "x"), Error);  // 256 Mpx > 64 Mpx
  EXPECT_THROW(CheckImageSize(std::int64_t{1} << 40, std::int64_t{1} << 40, "x"), Error);
  try {
    CheckImageSize(0, 5, "thing.png");
    ADD_FAILURE();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("thing.png"), std::string::npos);
  }
}

}  // namespace
}  // namespace fusedep
