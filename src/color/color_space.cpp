#include "color/color_space.h"

#include "util/error.h"

namespace fusedep::color {

namespace {

void CheckTriples(std::span<const float> in, std::span<float> out) {
  if (in.size() % 3 != 0 || out.size() != in.size())
    throw Error("colour conversion: arrays must hold whole RGB triples of equal length");
}

template <class F>
void MapTriples(std::span<const float> in, std::span<float> out, F f) {
  CheckTriples(in, out);
  const std::size_t n = in.size() / 3;
#pragma omp parallel for schedule(static) if (n > 65536)
  for (std::size_t i = 0; i < n; ++i) {
    Vec3<float> v = f(Vec3<float>{in[3 * i], in[3 * i + 1], in[3 * i + 2]});
    out[3 * i] = v[0];
    out[3 * i + 1] = v[1];
    out[3 * i + 2] = v[2];
  }
}

}  // namespace

void SrgbToLinear(std::span<const float> in, std::span<float> out) {
  MapTriples(in, out, [](Vec3<float> v) {
    return Vec3<float>{SrgbToLinear(v[0]), SrgbToLinear(v[1]), SrgbToLinear(v[2])};
  });
}

void LinearToSrgb(std::span<const float> in, std::span<float> out) {
  MapTriples(in, out, [](Vec3<float> v) {
    return Vec3<float>{LinearToSrgb(v[0]), LinearToSrgb(v[1]), LinearToSrgb(v[2])};
  });
}

void LinearToLab(std::span<const float> in, std::span<float> out) {
  MapTriples(in, out, [](Vec3<float> v) { return LinearToLab(v); });
}

void SrgbToLab(std::span<const float> in, std::span<float> out) {
  MapTriples(in, out, [](Vec3<float> v) { return SrgbToLab(v); });
}

void LabToSrgb(std::span<const float> in, std::span<float> out) {
  MapTriples(in, out, [](Vec3<float> v) { return LabToSrgb(v); });
}

}  // namespace fusedep::color
