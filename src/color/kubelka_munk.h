// Broadband Kubelka-Munk mixing (the paper's eq. 3-4): mixture -> linear-sRGB reflectance ->
// sRGB / CIELAB, with the analytic Jacobian d(Lab)/d(mixture).
//
// For a mixture w on the simplex, per channel c: K = sum_i w_i K_ic, S = sum_i w_i S_ic,
// a = K / S and R = 1 + a - sqrt(a^2 + 2a), evaluated as 1 / (1 + a + sqrt(a^2 + 2a)) (the
// same number, without the cancellation of the first form when a is large).
#pragma once
#include <algorithm>
#include <span>

#include "color/color_space.h"
#include "color/materials.h"

namespace fusedep {

class KubelkaMunk {
 public:
  explicit KubelkaMunk(const Materials& materials);

  int materials() const { return n_; }
  // The absorption K and scattering S of `material` in linear-sRGB `channel` (0 R, 1 G, 2 B):
  // for kernels that evaluate the model themselves (e.g. the optimal controller's gradient).
  double absorption(int channel, int material) const { return k_[channel][material]; }
  double scattering(int channel, int material) const { return s_[channel][material]; }

  // Linear-sRGB reflectance of one mixture (`w` has materials() entries).
  template <class T>
  color::Vec3<T> Reflectance(const T* w) const {
    color::Vec3<T> r{};
    for (int c = 0; c < 3; ++c) {
      T k = 0, s = 0;
      for (int i = 0; i < n_; ++i) {
        k += w[i] * T(k_[c][i]);
        s += w[i] * T(s_[c][i]);
      }
      r[c] = ReflectanceOfRatio(std::max(k / s, T(kMinRatio)));
    }
    return r;
  }

  template <class T>
  color::Vec3<T> Lab(const T* w) const {
    return color::LinearToLab(Reflectance(w));
  }

  // CIELAB of w, and its Jacobian d(Lab)/dw into `jacobian` (3 x materials(), row-major: row 0
  // is dL*/dw). Exact for the formula above (the ratio floor kMinRatio is a constant there).
  color::Vec3<double> LabJacobian(const double* w, double* jacobian) const;

  // Bulk forms over `rows` mixtures (rows x materials(), row-major) into rows x 3 outputs.
  void Reflectance(std::span<const float> w, std::span<float> rgb) const;
  void Reflectance(std::span<const double> w, std::span<double> rgb) const;
  void Lab(std::span<const float> w, std::span<float> lab) const;
  void Lab(std::span<const double> w, std::span<double> lab) const;
  void Srgb(std::span<const double> w, std::span<float> srgb) const;

  // R(a) for the K/S ratio a >= 0, and dR/da.
  template <class T>
  static T ReflectanceOfRatio(T a) {
    return T(1) / (T(1) + a + std::sqrt(a * a + T(2) * a));
  }

  // The K/S floor: keeps dR/da finite for a material of reflectance exactly 1.
  static constexpr double kMinRatio = 1e-12;

 private:
  template <class T>
  void ReflectanceBulk(std::span<const T> w, std::span<T> rgb) const;

  int n_ = 0;
  double k_[3][kMaxMaterials] = {};  // absorption, per channel and material
  double s_[3][kMaxMaterials] = {};  // scattering
};

}  // namespace fusedep
