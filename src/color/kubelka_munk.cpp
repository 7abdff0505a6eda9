#include "color/kubelka_munk.h"

#include <fmt/format.h>

#include "util/error.h"

namespace fusedep {

KubelkaMunk::KubelkaMunk(const Materials& materials) : n_(materials.size()) {
  if (n_ < 2 || n_ > kMaxMaterials)
    throw Error(fmt::format("Kubelka-Munk: needs 2 to {} materials, got {}", kMaxMaterials, n_));
  for (int i = 0; i < n_; ++i)
    for (int c = 0; c < 3; ++c) {
      k_[c][i] = materials.items[i].absorption[c];
      s_[c][i] = materials.items[i].scattering[c];
    }
}

color::Vec3<double> KubelkaMunk::LabJacobian(const double* w, double* jacobian) const {
  color::Vec3<double> rgb{};
  double dr_dw[3][kMaxMaterials];
  for (int c = 0; c < 3; ++c) {
    double k = 0, s = 0;
    for (int i = 0; i < n_; ++i) {
      k += w[i] * k_[c][i];
      s += w[i] * s_[c][i];
    }
    const double raw = k / s;
    const bool floored = raw < kMinRatio;
    const double a = floored ? kMinRatio : raw;
    const double root = std::sqrt(a * a + 2.0 * a);
    const double r = 1.0 / (1.0 + a + root);
    rgb[c] = r;
    // dR/da = -R^2 (1 + (a + 1) / sqrt(a^2 + 2a)); da/dw_i = (K_i - a S_i) / S.
    const double dr_da = floored ? 0.0 : -r * r * (1.0 + (a + 1.0) / root);
    for (int i = 0; i < n_; ++i) dr_dw[c][i] = dr_da * (k_[c][i] - a * s_[c][i]) / s;
  }
  const auto dlab = color::LinearToLabJacobian(rgb);  // 3 x 3
  for (int row = 0; row < 3; ++row)
    for (int i = 0; i < n_; ++i)
      jacobian[row * n_ + i] =
          dlab[row][0] * dr_dw[0][i] + dlab[row][1] * dr_dw[1][i] + dlab[row][2] * dr_dw[2][i];
  return color::LinearToLab(rgb);
}

template <class T>
void KubelkaMunk::ReflectanceBulk(std::span<const T> w, std::span<T> rgb) const {
  const std::size_t n = static_cast<std::size_t>(n_);
  if (w.size() % n != 0 || rgb.size() != w.size() / n * 3)
    throw Error("Kubelka-Munk: mixture and colour arrays disagree in length");
  const std::size_t rows = w.size() / n;
  // Blocks of kBlock mixtures: accumulate K and S lane-wise so the compiler vectorises across
  // mixtures (the material loop is too short to vectorise on its own).
  constexpr std::size_t kBlock = 16;
  T kc[3][kBlock], sc[3][kBlock];
  T kk[3][kMaxMaterials], ss[3][kMaxMaterials];
  for (int c = 0; c < 3; ++c)
    for (std::size_t i = 0; i < n; ++i) {
      kk[c][i] = T(k_[c][i]);
      ss[c][i] = T(s_[c][i]);
    }
  for (std::size_t base = 0; base < rows; base += kBlock) {
    const std::size_t len = std::min(kBlock, rows - base);
    const T* wb = w.data() + base * n;
    for (int c = 0; c < 3; ++c) {
      for (std::size_t p = 0; p < kBlock; ++p) kc[c][p] = sc[c][p] = T(0);
      for (std::size_t i = 0; i < n; ++i) {
        const T ki = kk[c][i], si = ss[c][i];
        for (std::size_t p = 0; p < len; ++p) {
          kc[c][p] += wb[p * n + i] * ki;
          sc[c][p] += wb[p * n + i] * si;
        }
      }
      for (std::size_t p = 0; p < len; ++p) {
        const T a = std::max(kc[c][p] / sc[c][p], T(kMinRatio));
        rgb[(base + p) * 3 + c] = T(1) / (T(1) + a + std::sqrt(a * a + T(2) * a));
      }
    }
  }
}

void KubelkaMunk::Reflectance(std::span<const float> w, std::span<float> rgb) const {
  ReflectanceBulk(w, rgb);
}
void KubelkaMunk::Reflectance(std::span<const double> w, std::span<double> rgb) const {
  ReflectanceBulk(w, rgb);
}

void KubelkaMunk::Lab(std::span<const float> w, std::span<float> lab) const {
  ReflectanceBulk(w, lab);
  color::LinearToLab(lab, lab);
}

void KubelkaMunk::Lab(std::span<const double> w, std::span<double> lab) const {
  ReflectanceBulk(w, lab);
  for (std::size_t i = 0; i < lab.size(); i += 3) {
    const auto v = color::LinearToLab(color::Vec3<double>{lab[i], lab[i + 1], lab[i + 2]});
    lab[i] = v[0];
    lab[i + 1] = v[1];
    lab[i + 2] = v[2];
  }
}

void KubelkaMunk::Srgb(std::span<const double> w, std::span<float> srgb) const {
  std::vector<double> lin(srgb.size());
  ReflectanceBulk(w, std::span<double>(lin));
  for (std::size_t i = 0; i < lin.size(); ++i)
    srgb[i] = static_cast<float>(color::LinearToSrgb(lin[i]));
}

}  // namespace fusedep
