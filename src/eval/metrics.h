// Image-quality metrics between two sRGB images: PSNR, SSIM, mean CIEDE76 and CIEDE2000.
//
// Images are interleaved RGB floats, sRGB-encoded, nominally in [0, 1] (an 8-bit image divided
// by 255), row-major without padding. Both images of a pair must have the same size, or Error
// is thrown. Sums are accumulated in double and do not depend on the number of threads.
#pragma once
#include <span>
#include <vector>

namespace fusedep {

// Peak signal-to-noise ratio in dB with data range 1: 10 log10(1 / MSE), the mean squared
// error taken over all values (every channel of every pixel). Identical images give
// +infinity (std::numeric_limits<double>::infinity()); callers that write JSON, which has no
// infinity, must handle it. Throws Error for empty or differently sized inputs.
double Psnr(std::span<const float> a, std::span<const float> b);

// Mean structural similarity (Wang, Bovik, Sheikh and Simoncelli, IEEE TIP 13(4), 2004):
//
//   SSIM = (2 mu_a mu_b + C1)(2 s_ab + C2) / ((mu_a^2 + mu_b^2 + C1)(s_a^2 + s_b^2 + C2))
//
// with C1 = (0.01)^2 and C2 = (0.03)^2 (K1 = 0.01, K2 = 0.03, data range 1), and local means,
// variances and covariance weighted by an 11x11 Gaussian window of sigma 1.5, normalised to sum
// 1, with population (1/N, not 1/(N-1)) moments. Computed per channel, the SSIM map averaged
// over every pixel whose window lies wholly inside the image (5 px are dropped at each border),
// then averaged over R, G and B.
//
// This is the convention of scikit-image's structural_similarity with gaussian_weights=True,
// sigma=1.5, use_sample_covariance=False, data_range=1, channel_axis=-1 (version 0.19: it
// filters with an 11-tap kernel, truncate 3.5, mode 'reflect', then crops a 5 px strip); the
// border mode has no effect on the mean because every retained window lies inside the image,
// so only those windows are computed here. Throws Error if width or height is below 11 or the
// spans do not hold width * height * 3 values.
double Ssim(std::span<const float> a, std::span<const float> b, int width, int height);

// Mean over pixels of the CIE 1976 colour difference (Euclidean distance in CIELAB, D65) and of
// CIEDE2000 (kL = kC = kH = 1), sRGB converted with color::SrgbToLab in double precision.
// Throws Error for empty inputs, sizes that are not a multiple of 3, or different sizes.
double MeanDeltaE76(std::span<const float> a, std::span<const float> b);
double MeanDeltaE2000(std::span<const float> a, std::span<const float> b);

// Both means at once, each pixel converted to CIELAB once: the same values as MeanDeltaE76 and
// MeanDeltaE2000, bit for bit, in about half their time. Same errors.
struct MeanDeltaEs {
  double de76 = 0;
  double de2000 = 0;
};
MeanDeltaEs MeanDeltaE76And2000(std::span<const float> a, std::span<const float> b);

// Per-pixel CIEDE76, one value per pixel in the order of the input (row-major for an image).
std::vector<float> DeltaE76Map(std::span<const float> a, std::span<const float> b);

}  // namespace fusedep
