// Tests for the image-quality metrics: scikit-image as the PSNR/SSIM oracle, closed forms.
#include "eval/metrics.h"

#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <limits>
#include <nlohmann/json.hpp>
#include <random>
#include <string>
#include <vector>

#include "color/color_space.h"
#include "color/delta_e.h"
#include "image/image.h"
#include "util/error.h"

namespace fusedep {
namespace {

const std::string kDataDir = std::string(FUSEDEP_SOURCE_DIR) + "/tests/data/metrics/";

// Tolerances against scikit-image (tests/data/metrics/expected.json, made by
// scripts/make-metrics-fixtures.py). skimage sees k / 255 in float64, we see it rounded to float,
// which moves PSNR by up to ~2e-7 dB and SSIM by ~1e-8 on these fixtures.
constexpr double kPsnrTolerance = 1e-6;  // dB, absolute
constexpr double kSsimTolerance = 1e-6;  // absolute

struct Loaded {
  std::vector<float> rgb;
  int width = 0;
  int height = 0;
};

Loaded LoadUnit(const std::string& name) {
  const Image img = LoadImage(kDataDir + name);
  Loaded out{std::vector<float>(img.rgb.size()), img.width, img.height};
  for (std::size_t i = 0; i < img.rgb.size(); ++i) out.rgb[i] = img.rgb[i] / 255.0f;
  return out;
}

nlohmann::json Expected() {
  std::ifstream in(kDataDir + "expected.json");
  EXPECT_TRUE(in.good()) << "missing " << kDataDir << "expected.json";
  return nlohmann::json::parse(in);
}

std::vector<float> RandomImage(int w, int h, std::mt19937& rng) {
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  std::vector<float> v(static_cast<std::size_t>(w) * h * 3);
  for (float& x : v) x = u(rng);
  return v;
}

TEST(Metrics, PsnrAndSsimMatchScikitImage) {
  const nlohmann::json expected = Expected();
  ASSERT_GE(expected.at("pairs").size(), 6u);
  for (const auto& pair : expected.at("pairs")) {
    const Loaded a = LoadUnit(pair.at("a").get<std::string>());
    const Loaded b = LoadUnit(pair.at("b").get<std::string>());
    ASSERT_EQ(a.width, pair.at("width").get<int>());
    ASSERT_EQ(a.height, pair.at("height").get<int>());
    ASSERT_EQ(b.width, a.width);
    ASSERT_EQ(b.height, a.height);
    const std::string label =
        pair.at("a").get<std::string>() + " vs " + pair.at("b").get<std::string>();
    EXPECT_NEAR(Psnr(a.rgb, b.rgb), pair.at("psnr").get<double>(), kPsnrTolerance) << label;
    EXPECT_NEAR(Ssim(a.rgb, b.rgb, a.width, a.height), pair.at("ssim").get<double>(),
                kSsimTolerance)
        << label;
    // Both metrics are symmetric in their arguments.
    EXPECT_DOUBLE_EQ(Psnr(b.rgb, a.rgb), Psnr(a.rgb, b.rgb));
    EXPECT_NEAR(Ssim(b.rgb, a.rgb, a.width, a.height), Ssim(a.rgb, b.rgb, a.width, a.height),
                1e-14);
  }
}

TEST(Metrics, IdenticalImages) {
  std::mt19937 rng(1);
  for (auto [w, h] : {std::pair{11, 11}, std::pair{32, 24}, std::pair{57, 13}}) {
    const std::vector<float> x = RandomImage(w, h, rng);
    EXPECT_NEAR(Ssim(x, x, w, h), 1.0, 1e-12);
    EXPECT_EQ(Psnr(x, x), std::numeric_limits<double>::infinity());
    EXPECT_EQ(MeanDeltaE76(x, x), 0.0);
    EXPECT_EQ(MeanDeltaE2000(x, x), 0.0);
  }
}

// A constant offset d on every value: MSE = d^2, so PSNR = -20 log10 d. The offset and the
// values are dyadic so that float addition is exact.
TEST(Metrics, PsnrOfConstantOffset) {
  std::mt19937 rng(2);
  std::uniform_int_distribution<int> level(0, 200);
  std::vector<float> a(20 * 10 * 3), b(a.size());
  for (std::size_t i = 0; i < a.size(); ++i) {
    a[i] = level(rng) / 256.0f;
    b[i] = a[i] + 0.125f;
  }
  EXPECT_NEAR(Psnr(a, b), -20.0 * std::log10(0.125), 1e-12);
}

// Two constant images: both variances and the covariance vanish, so SSIM is the luminance term
// (2 a b + C1) / (a^2 + b^2 + C1) with C1 = (0.01)^2 (Wang et al. 2004, eq. 6).
TEST(Metrics, SsimOfConstantImages) {
  const int w = 23, h = 14;
  const float ca = 0.3f, cb = 0.65f;
  const std::vector<float> a(w * h * 3, ca), b(w * h * 3, cb);
  const double c1 = 1e-4;
  const double expect = (2.0 * ca * cb + c1) / (double(ca) * ca + double(cb) * cb + c1);
  EXPECT_NEAR(Ssim(a, b, w, h), expect, 1e-12);
}

// SSIM is averaged over the three channels: a pair differing only in green scores
// (2 + SSIM_green) / 3.
TEST(Metrics, SsimAveragesChannels) {
  std::mt19937 rng(3);
  const int w = 30, h = 20;
  const std::vector<float> a = RandomImage(w, h, rng);
  std::vector<float> b = a;
  std::normal_distribution<float> noise(0.0f, 0.1f);
  std::vector<float> ga(w * h * 3, 0.0f), gb(w * h * 3, 0.0f);
  for (int p = 0; p < w * h; ++p) {
    b[3 * p + 1] += noise(rng);
    // The green channel alone, copied to all three channels of a grey image.
    for (int c = 0; c < 3; ++c) {
      ga[3 * p + c] = a[3 * p + 1];
      gb[3 * p + c] = b[3 * p + 1];
    }
  }
  EXPECT_NEAR(Ssim(a, b, w, h), (2.0 + Ssim(ga, gb, w, h)) / 3.0, 1e-12);
}

double DirectMean(const std::vector<float>& a, const std::vector<float>& b, bool de2000) {
  double sum = 0;
  const std::size_t pixels = a.size() / 3;
  for (std::size_t p = 0; p < pixels; ++p) {
    const auto la = color::SrgbToLab(color::Vec3<double>{a[3 * p], a[3 * p + 1], a[3 * p + 2]});
    const auto lb = color::SrgbToLab(color::Vec3<double>{b[3 * p], b[3 * p + 1], b[3 * p + 2]});
    sum += de2000 ? color::DeltaE2000(la, lb) : color::DeltaE76(la, lb);
  }
  return sum / static_cast<double>(pixels);
}

TEST(Metrics, DeltaEMeansMatchPerPixelComputation) {
  std::mt19937 rng(4);
  const int w = 37, h = 29;
  const std::vector<float> a = RandomImage(w, h, rng);
  const std::vector<float> b = RandomImage(w, h, rng);
  EXPECT_NEAR(MeanDeltaE76(a, b), DirectMean(a, b, false), 1e-9);
  EXPECT_NEAR(MeanDeltaE2000(a, b), DirectMean(a, b, true), 1e-9);
  const std::vector<float> map = DeltaE76Map(a, b);
  ASSERT_EQ(map.size(), static_cast<std::size_t>(w * h));
  double sum = 0;
  for (int p = 0; p < w * h; ++p) {
    const auto la = color::SrgbToLab(color::Vec3<double>{a[3 * p], a[3 * p + 1], a[3 * p + 2]});
    const auto lb = color::SrgbToLab(color::Vec3<double>{b[3 * p], b[3 * p + 1], b[3 * p + 2]});
    EXPECT_NEAR(map[p], color::DeltaE76(la, lb), 1e-4 * (1 + map[p]));
    sum += map[p];
  }
  EXPECT_NEAR(sum / (w * h), MeanDeltaE76(a, b), 1e-4);
}

TEST(Metrics, BothDeltaEMeansAtOnceAreBitIdentical) {
  std::mt19937 rng(6);
  const int w = 41, h = 23;
  // Arbitrary floats, and the k / 255 values of 8-bit images (the decoding table's keys).
  std::vector<float> a = RandomImage(w, h, rng), b = RandomImage(w, h, rng);
  std::vector<float> a8(a.size()), b8(b.size());
  for (std::size_t i = 0; i < a.size(); ++i) {
    a8[i] = static_cast<float>(static_cast<int>(a[i] * 255.0f)) / 255.0f;
    b8[i] = static_cast<float>(static_cast<int>(b[i] * 255.0f)) / 255.0f;
  }
  for (const auto& [x, y] : {std::pair{&a, &b}, std::pair{&a8, &b8}, std::pair{&a8, &b}}) {
    const MeanDeltaEs both = MeanDeltaE76And2000(*x, *y);
    EXPECT_EQ(both.de76, MeanDeltaE76(*x, *y));
    EXPECT_EQ(both.de2000, MeanDeltaE2000(*x, *y));
    EXPECT_NEAR(both.de76, DirectMean(*x, *y, false), 1e-9);
    EXPECT_NEAR(both.de2000, DirectMean(*x, *y, true), 1e-9);
  }
  EXPECT_EQ(MeanDeltaE76And2000(a8, a8).de2000, 0.0);
  EXPECT_THROW(MeanDeltaE76And2000(a, std::vector<float>(3)), Error);
}

// Black against white: L* 0 against L* 100 with a* = b* = 0, so both differences are 100.
TEST(Metrics, DeltaEBlackWhite) {
  const std::vector<float> black(8 * 3, 0.0f), white(8 * 3, 1.0f);
  EXPECT_NEAR(MeanDeltaE76(black, white), 100.0, 1e-9);
  EXPECT_NEAR(MeanDeltaE2000(black, white), 100.0, 1e-9);
  for (float d : DeltaE76Map(black, white)) EXPECT_NEAR(d, 100.0f, 1e-4f);
}

TEST(Metrics, BadInputsThrow) {
  const std::vector<float> a(12 * 12 * 3, 0.5f), b(12 * 11 * 3, 0.5f), empty;
  EXPECT_THROW(Psnr(a, b), Error);
  EXPECT_THROW(Psnr(empty, empty), Error);
  EXPECT_THROW(Ssim(a, b, 12, 12), Error);
  EXPECT_THROW(Ssim(a, a, 12, 11), Error);  // span does not match the size
  EXPECT_THROW(MeanDeltaE76(a, b), Error);
  EXPECT_THROW(MeanDeltaE2000(a, b), Error);
  EXPECT_THROW(DeltaE76Map(a, b), Error);
  EXPECT_THROW(MeanDeltaE76(empty, empty), Error);
  const std::vector<float> odd(10, 0.5f);
  EXPECT_THROW(MeanDeltaE76(odd, odd), Error);  // not whole RGB pixels
  // Smaller than the 11x11 window, on either side; the message says so.
  const std::vector<float> small(10 * 20 * 3, 0.5f);
  EXPECT_THROW(Ssim(small, small, 10, 20), Error);
  EXPECT_THROW(Ssim(small, small, 20, 10), Error);
  try {
    Ssim(small, small, 10, 20);
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("11x11"), std::string::npos) << e.what();
  }
  EXPECT_NO_THROW(Ssim(a, a, 12, 12));
}

}  // namespace
}  // namespace fusedep
