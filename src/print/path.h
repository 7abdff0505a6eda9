// Print paths: the order in which the nozzle visits the pixels of a raster, one pixel a step.
//
// A path is a permutation of the pixels, precomputed as two index arrays so that hot loops
// gather and scatter without virtual calls. New space-filling paths are new factories.
#pragma once
#include <cstdint>
#include <string>
#include <vector>

namespace fusedep {

class Path {
 public:
  // Serpentine (zigzag) raster: even rows left to right, odd rows right to left, continuous
  // across row ends (the paper's rectilinear path).
  static Path Serpentine(int width, int height);

  int width() const { return width_; }
  int height() const { return height_; }
  std::int64_t steps() const { return static_cast<std::int64_t>(order_.size()); }
  const std::string& name() const { return name_; }

  // Pixel index (row * width + col) visited at `step`.
  std::int64_t PixelAt(std::int64_t step) const { return order_[static_cast<std::size_t>(step)]; }
  int RowAt(std::int64_t step) const { return static_cast<int>(PixelAt(step) / width_); }
  int ColAt(std::int64_t step) const { return static_cast<int>(PixelAt(step) % width_); }
  // Step at which the pixel (row, col) is visited.
  std::int64_t StepAt(int row, int col) const {
    return step_of_[static_cast<std::size_t>(row) * width_ + col];
  }

  const std::vector<std::int64_t>& order() const { return order_; }

  // Reorders per-pixel data (`stride` values per pixel, raster order) into path order, and back.
  template <class T>
  std::vector<T> ToPathOrder(const std::vector<T>& raster, int stride) const;
  template <class T>
  std::vector<T> ToRasterOrder(const std::vector<T>& path_ordered, int stride) const;

 private:
  Path(std::string name, int width, int height, std::vector<std::int64_t> order);

  std::string name_;
  int width_ = 0;
  int height_ = 0;
  std::vector<std::int64_t> order_;    // step -> pixel
  std::vector<std::int64_t> step_of_;  // pixel -> step
};

template <class T>
std::vector<T> Path::ToPathOrder(const std::vector<T>& raster, int stride) const {
  std::vector<T> out(raster.size());
  for (std::size_t s = 0; s < order_.size(); ++s)
    for (int c = 0; c < stride; ++c) out[s * stride + c] = raster[order_[s] * stride + c];
  return out;
}

template <class T>
std::vector<T> Path::ToRasterOrder(const std::vector<T>& path_ordered, int stride) const {
  std::vector<T> out(path_ordered.size());
  for (std::size_t s = 0; s < order_.size(); ++s)
    for (int c = 0; c < stride; ++c) out[order_[s] * stride + c] = path_ordered[s * stride + c];
  return out;
}

}  // namespace fusedep
