// Colour differences in CIELAB: CIEDE76 (Euclidean) and CIEDE2000 (CIE 142-2001), kL=kC=kH=1.
#pragma once
#include <span>

#include "color/color_space.h"

namespace fusedep::color {

template <class T>
inline T DeltaE76(const Vec3<T>& a, const Vec3<T>& b) {
  T d0 = a[0] - b[0], d1 = a[1] - b[1], d2 = a[2] - b[2];
  return std::sqrt(d0 * d0 + d1 * d1 + d2 * d2);
}

// CIEDE2000 following Sharma, Wu and Dalal (Color Res. Appl. 30(1), 2005), including their
// notes on hue-angle averaging and the atan2(0, 0) = 0 convention.
double DeltaE2000(const Vec3<double>& lab1, const Vec3<double>& lab2);

// Per-pair differences over interleaved Lab triples; out has one value per pair.
void DeltaE76(std::span<const float> lab1, std::span<const float> lab2, std::span<float> out);
void DeltaE2000(std::span<const float> lab1, std::span<const float> lab2, std::span<float> out);

}  // namespace fusedep::color
