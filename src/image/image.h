// 8-bit RGB images: loading (PNG, JPEG), saving (PNG, atomically) and resizing to a width.
#pragma once
#include <cstdint>
#include <filesystem>
#include <vector>

namespace fusedep {

// Interleaved 8-bit sRGB, row-major, no padding.
struct Image {
  int width = 0;
  int height = 0;
  std::vector<std::uint8_t> rgb;  // width * height * 3

  std::size_t Pixels() const { return static_cast<std::size_t>(width) * height; }
};

// The largest image fusedep accepts on either side, and in total, so that a corrupt or
// hostile header cannot ask for gigabytes.
inline constexpr int kMaxImageSide = 16384;
inline constexpr std::int64_t kMaxImagePixels = std::int64_t{64} << 20;  // 64 Mpx

// What a file held before conversion to RGB.
struct ImageInfo {
  int channels = 0;  // 1 grey, 2 grey+alpha, 3 RGB, 4 RGBA
};

// Loads a PNG or JPEG (anything stb_image decodes), converted to RGB; alpha is composited over
// white. Throws Error naming the file and the problem (missing, unreadable, truncated, too big).
Image LoadImage(const std::filesystem::path& path, ImageInfo* info = nullptr);

// Writes a PNG via a temporary file and rename. Throws Error on failure.
void SavePng(const std::filesystem::path& path, const Image& image);

// Resizes (gamma-correct filtering in linear light) so that the width is `width` pixels, keeping
// the aspect ratio (height rounded, at least 1). Returns a copy when the width already matches.
Image ResizeToWidth(const Image& image, int width);

// Checks a requested size against the limits above; throws Error naming the problem.
void CheckImageSize(std::int64_t width, std::int64_t height, const char* what);

}  // namespace fusedep
