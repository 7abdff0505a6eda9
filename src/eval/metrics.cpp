// Image-quality metrics: PSNR, separable-Gaussian SSIM and mean CIELAB colour differences.
#include "eval/metrics.h"

#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <numeric>

#include "color/color_space.h"
#include "color/delta_e.h"
#include "util/error.h"

namespace fusedep {
namespace {

// SSIM constants, Wang et al. 2004 (IEEE TIP 13(4)), section III-C: K1, K2, and an 11x11
// circular-symmetric Gaussian window with standard deviation 1.5 samples.
constexpr double kSsimK1 = 0.01;
constexpr double kSsimK2 = 0.03;
constexpr double kSsimSigma = 1.5;
constexpr int kSsimRadius = 5;  // 11 taps
constexpr int kSsimTaps = 2 * kSsimRadius + 1;

void CheckPair(const char* what, std::span<const float> a, std::span<const float> b) {
  if (a.size() != b.size())
    throw Error(
        fmt::format("{}: images differ in size ({} vs {} values)", what, a.size(), b.size()));
  if (a.empty()) throw Error(fmt::format("{}: images are empty", what));
}

void CheckRgbPair(const char* what, std::span<const float> a, std::span<const float> b) {
  CheckPair(what, a, b);
  if (a.size() % 3 != 0)
    throw Error(fmt::format("{}: {} values is not a whole number of RGB pixels", what, a.size()));
}

// The normalised Gaussian window (1-D factor): exp(-x^2 / (2 sigma^2)) / sum, x = -5..5.
std::array<double, kSsimTaps> GaussianWindow() {
  std::array<double, kSsimTaps> w{};
  double sum = 0;
  for (int i = 0; i < kSsimTaps; ++i) {
    const double x = i - kSsimRadius;
    sum += w[i] = std::exp(-0.5 * x * x / (kSsimSigma * kSsimSigma));
  }
  for (double& v : w) v /= sum;
  return w;
}

// sRGB decoding of the values an 8-bit image gives (k / 255.0f, k = 0..255), precomputed: the
// metrics usually compare 8-bit images, and std::pow is most of a pixel's conversion.
struct SrgbDecodeTable {
  float key[256];
  double linear[256];
  SrgbDecodeTable() {
    for (int k = 0; k < 256; ++k) {
      key[k] = static_cast<float>(k) / 255.0f;  // as report.cpp's ToUnitFloat
      linear[k] = color::SrgbToLinear(static_cast<double>(key[k]));
    }
  }
};
const SrgbDecodeTable kSrgbDecode;

// color::SrgbToLinear(double(v)), exactly: from the table when v is one of its keys.
inline double DecodeSrgb(float v) {
  const float scaled = v * 255.0f + 0.5f;
  if (scaled >= 0.0f && scaled < 256.0f) {  // false for NaN
    const int k = static_cast<int>(scaled);
    if (kSrgbDecode.key[k] == v) return kSrgbDecode.linear[k];
  }
  return color::SrgbToLinear(static_cast<double>(v));
}

// One pixel's CIELAB in double: color::SrgbToLab of the pixel, bit for bit (the same decoding,
// then the same color::LinearToLab). Kept out of line so that both images of a pair go through
// the same machine code: inlined twice, the compiler may contract the two copies differently,
// and identical pixels would then differ by ~1e-15 instead of exactly 0.
[[gnu::noinline]] color::Vec3<double> PixelLab(const float* rgb) {
  return color::LinearToLab(
      color::Vec3<double>{DecodeSrgb(rgb[0]), DecodeSrgb(rgb[1]), DecodeSrgb(rgb[2])});
}

// Per-pixel Lab differences in double, written to out[pixel] (parallel over pixels).
template <class F>
void PerPixelLab(std::span<const float> a, std::span<const float> b, double* out, F&& diff) {
  const auto pixels = static_cast<std::int64_t>(a.size() / 3);
#pragma omp parallel for schedule(static)
  for (std::int64_t p = 0; p < pixels; ++p) {
    out[p] = diff(PixelLab(a.data() + 3 * p), PixelLab(b.data() + 3 * p));
  }
}

template <class F>
double MeanLabDifference(const char* what, std::span<const float> a, std::span<const float> b,
                         F&& diff) {
  CheckRgbPair(what, a, b);
  std::vector<double> d(a.size() / 3);
  PerPixelLab(a, b, d.data(), diff);
  return std::accumulate(d.begin(), d.end(), 0.0) / static_cast<double>(d.size());
}

}  // namespace

double Psnr(std::span<const float> a, std::span<const float> b) {
  CheckPair("PSNR", a, b);
  double sum = 0;
  for (std::size_t i = 0; i < a.size(); ++i) {
    const double d = static_cast<double>(a[i]) - static_cast<double>(b[i]);
    sum += d * d;
  }
  if (sum == 0) return std::numeric_limits<double>::infinity();
  const double mse = sum / static_cast<double>(a.size());
  return -10.0 * std::log10(mse);  // 10 log10(range^2 / MSE), range 1
}

double Ssim(std::span<const float> a, std::span<const float> b, int width, int height) {
  if (width < kSsimTaps || height < kSsimTaps)
    throw Error(fmt::format("SSIM: image {}x{} is smaller than the {}x{} Gaussian window", width,
                            height, kSsimTaps, kSsimTaps));
  const std::size_t row_len = static_cast<std::size_t>(width) * 3;  // values in an RGB row
  const std::size_t expected = row_len * static_cast<std::size_t>(height);
  if (a.size() != expected || b.size() != expected)
    throw Error(fmt::format("SSIM: expected {}x{}x3 = {} values, got {} and {}", width, height,
                            expected, a.size(), b.size()));

  const std::array<double, kSsimTaps> win = GaussianWindow();
  const double c1 = (kSsimK1 * 1.0) * (kSsimK1 * 1.0);  // (K1 L)^2, data range L = 1
  const double c2 = (kSsimK2 * 1.0) * (kSsimK2 * 1.0);  // (K2 L)^2
  const int out_rows = height - 2 * kSsimRadius;
  // Values of an output row: every channel of the columns whose window fits, interleaved.
  const std::size_t out_begin = 3 * kSsimRadius;
  const std::size_t out_end = row_len - 3 * kSsimRadius;
  std::vector<double> row_sums(static_cast<std::size_t>(out_rows));

#pragma omp parallel
  {
    // Vertically filtered moments of one output row, all columns, channels interleaved:
    // E[a], E[b], E[a^2], E[b^2], E[ab] under the window's vertical factor.
    std::vector<double> buf(5 * row_len);
    double* va = buf.data();
    double* vb = va + row_len;
    double* vaa = vb + row_len;
    double* vbb = vaa + row_len;
    double* vab = vbb + row_len;
#pragma omp for schedule(static)
    for (int r = 0; r < out_rows; ++r) {
      std::fill(buf.begin(), buf.end(), 0.0);
      for (int k = 0; k < kSsimTaps; ++k) {  // input row r + k is output row r + 5's k-th tap
        const float* ra = a.data() + static_cast<std::size_t>(r + k) * row_len;
        const float* rb = b.data() + static_cast<std::size_t>(r + k) * row_len;
        const double w = win[k];
        for (std::size_t i = 0; i < row_len; ++i) {
          const double x = ra[i], y = rb[i];
          va[i] += w * x;
          vb[i] += w * y;
          vaa[i] += w * (x * x);
          vbb[i] += w * (y * y);
          vab[i] += w * (x * y);
        }
      }
      // Horizontal factor: neighbouring pixels of the same channel are 3 values apart.
      double sum = 0;
      for (std::size_t i = out_begin; i < out_end; ++i) {
        double ma = 0, mb = 0, maa = 0, mbb = 0, mab = 0;
        for (int k = 0; k < kSsimTaps; ++k) {
          const std::size_t j = i + 3 * static_cast<std::size_t>(k) - 3 * kSsimRadius;
          const double w = win[k];
          ma += w * va[j];
          mb += w * vb[j];
          maa += w * vaa[j];
          mbb += w * vbb[j];
          mab += w * vab[j];
        }
        const double var_a = maa - ma * ma;
        const double var_b = mbb - mb * mb;
        const double cov = mab - ma * mb;
        sum += ((2 * ma * mb + c1) * (2 * cov + c2)) /
               ((ma * ma + mb * mb + c1) * (var_a + var_b + c2));
      }
      row_sums[static_cast<std::size_t>(r)] = sum;
    }
  }
  // Every channel has the same number of retained pixels, so the mean over all retained values
  // equals the mean over channels of the per-channel means.
  const double count = static_cast<double>(out_rows) * static_cast<double>(out_end - out_begin);
  return std::accumulate(row_sums.begin(), row_sums.end(), 0.0) / count;
}

double MeanDeltaE76(std::span<const float> a, std::span<const float> b) {
  return MeanLabDifference("mean CIEDE76", a, b,
                           [](const auto& la, const auto& lb) { return color::DeltaE76(la, lb); });
}

double MeanDeltaE2000(std::span<const float> a, std::span<const float> b) {
  return MeanLabDifference("mean CIEDE2000", a, b, [](const auto& la, const auto& lb) {
    return color::DeltaE2000(la, lb);
  });
}

MeanDeltaEs MeanDeltaE76And2000(std::span<const float> a, std::span<const float> b) {
  CheckRgbPair("mean CIEDE76 and CIEDE2000", a, b);
  const auto pixels = static_cast<std::int64_t>(a.size() / 3);
  std::vector<double> d76(static_cast<std::size_t>(pixels)), d2000(d76.size());
#pragma omp parallel for schedule(static)
  for (std::int64_t p = 0; p < pixels; ++p) {
    const color::Vec3<double> la = PixelLab(a.data() + 3 * p), lb = PixelLab(b.data() + 3 * p);
    d76[static_cast<std::size_t>(p)] = color::DeltaE76(la, lb);
    d2000[static_cast<std::size_t>(p)] = color::DeltaE2000(la, lb);
  }
  // Summed in pixel order, as MeanLabDifference does: the same bits for any thread count.
  MeanDeltaEs out;
  out.de76 = std::accumulate(d76.begin(), d76.end(), 0.0) / static_cast<double>(pixels);
  out.de2000 = std::accumulate(d2000.begin(), d2000.end(), 0.0) / static_cast<double>(pixels);
  return out;
}

std::vector<float> DeltaE76Map(std::span<const float> a, std::span<const float> b) {
  CheckRgbPair("CIEDE76 map", a, b);
  std::vector<double> d(a.size() / 3);
  PerPixelLab(a, b, d.data(),
              [](const auto& la, const auto& lb) { return color::DeltaE76(la, lb); });
  return std::vector<float>(d.begin(), d.end());
}

}  // namespace fusedep
