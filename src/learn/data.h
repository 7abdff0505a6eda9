// Training data for the learned policy: procedural images and image folders, gamut-mapped, cut
// into path-ordered crops.
//
// The procedural generator draws the spatial frequencies that make deposition hard: stripes and
// checkers of random period and angle, sharp-edged shapes, gradients, smooth and pixel noise and
// text-like strokes, composited in random layers. Everything is a function of the seed alone.
#pragma once
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "color/gamut.h"
#include "image/image.h"
#include "print/nozzle.h"

namespace fusedep::learn {

// A procedural image, deterministic from `seed` (same seed, same pixels, on any machine with
// IEEE doubles).
Image ProceduralImage(std::uint64_t seed, int width, int height);

// One gamut-mapped image in raster order.
struct TrainingImage {
  std::string name;
  int width = 0;
  int height = 0;
  std::vector<float> lab;       // gamut-mapped target, CIELAB, 3 per pixel
  std::vector<float> srgb;      // the same colour, sRGB in [0, 1]
  std::vector<double> inverse;  // inverse mixture, materials per pixel
};

// A path-ordered crop (serpentine over the crop): what one episode prints.
struct Crop {
  int width = 0;
  int height = 0;
  std::vector<float> lab;       // steps x 3
  std::vector<float> srgb;      // steps x 3
  std::vector<double> inverse;  // steps x materials
  NozzleParams nozzle;          // the nozzle it is printed with
};

class Dataset {
 public:
  Dataset() = default;
  // `count` procedural images of size x size from seeds derived from `seed`, then every PNG or
  // JPEG in `folders` (sorted by name, resized to `folder_width`), all gamut-mapped through
  // `gamut`. Throws Error for an unreadable folder or image, or an empty data set.
  static Dataset Build(const GamutMap& gamut, std::uint64_t seed, int count, int size,
                       const std::vector<std::string>& folders, int folder_width, int threads);

  int materials() const { return materials_; }
  std::size_t size() const { return images_.size(); }
  const TrainingImage& image(std::size_t i) const { return images_[i]; }
  void Add(TrainingImage image);

  // Copies the w x h crop at (x0, y0) of image `index` in serpentine order into `out`, reusing
  // its buffers (no allocation once they are large enough). Requires the crop to fit.
  void CutCrop(std::size_t index, int x0, int y0, int w, int h, Crop& out) const;

 private:
  int materials_ = 0;
  std::vector<TrainingImage> images_;
};

// Gamut-maps one image into a TrainingImage.
TrainingImage MapTrainingImage(const GamutMap& gamut, const Image& image, std::string name,
                               int threads);

}  // namespace fusedep::learn
