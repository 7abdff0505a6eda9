// A sequence of mixtures (points on the simplex of N materials), row-major: one row per pixel
// or path step. Used for gamut inverses, feed-rate commands and chamber contents alike.
#pragma once
#include <cstddef>
#include <span>
#include <vector>

namespace fusedep {

struct Mixtures {
  int materials = 0;      // N, the number of columns
  std::vector<double> w;  // rows() * materials values; each row sums to 1, entries >= 0

  Mixtures() = default;
  Mixtures(std::size_t rows, int n) : materials(n), w(rows * static_cast<std::size_t>(n), 0.0) {}
  std::size_t rows() const {
    return materials ? w.size() / static_cast<std::size_t>(materials) : 0;
  }
  std::span<double> row(std::size_t i) {
    return {w.data() + i * materials, static_cast<std::size_t>(materials)};
  }
  std::span<const double> row(std::size_t i) const {
    return {w.data() + i * materials, static_cast<std::size_t>(materials)};
  }
};

}  // namespace fusedep
