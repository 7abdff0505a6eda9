#include "color/delta_e.h"

#include <numbers>

#include "util/error.h"

namespace fusedep::color {

double DeltaE2000(const Vec3<double>& lab1, const Vec3<double>& lab2) {
  constexpr double kPi = std::numbers::pi;
  constexpr double kDeg = kPi / 180.0;
  constexpr double k25To7 = 6103515625.0;  // 25^7
  const double L1 = lab1[0], a1 = lab1[1], b1 = lab1[2];
  const double L2 = lab2[0], a2 = lab2[1], b2 = lab2[2];

  const double c1 = std::hypot(a1, b1), c2 = std::hypot(a2, b2);
  const double cbar = 0.5 * (c1 + c2);
  const double cbar7 = std::pow(cbar, 7.0);
  const double g = 0.5 * (1.0 - std::sqrt(cbar7 / (cbar7 + k25To7)));
  const double a1p = (1.0 + g) * a1, a2p = (1.0 + g) * a2;
  const double c1p = std::hypot(a1p, b1), c2p = std::hypot(a2p, b2);
  auto hue = [&](double b, double ap) {
    if (b == 0.0 && ap == 0.0) return 0.0;
    double h = std::atan2(b, ap);
    return h < 0.0 ? h + 2.0 * kPi : h;
  };
  const double h1p = hue(b1, a1p), h2p = hue(b2, a2p);

  const double dLp = L2 - L1;
  const double dCp = c2p - c1p;
  double dhp = 0.0;
  if (c1p * c2p != 0.0) {
    dhp = h2p - h1p;
    if (dhp > kPi) dhp -= 2.0 * kPi;
    if (dhp < -kPi) dhp += 2.0 * kPi;
  }
  const double dHp = 2.0 * std::sqrt(c1p * c2p) * std::sin(0.5 * dhp);

  const double Lbarp = 0.5 * (L1 + L2);
  const double Cbarp = 0.5 * (c1p + c2p);
  double hbarp = h1p + h2p;
  if (c1p * c2p != 0.0) {
    if (std::abs(h1p - h2p) <= kPi) {
      hbarp *= 0.5;
    } else if (h1p + h2p < 2.0 * kPi) {
      hbarp = 0.5 * (hbarp + 2.0 * kPi);
    } else {
      hbarp = 0.5 * (hbarp - 2.0 * kPi);
    }
  }
  const double t = 1.0 - 0.17 * std::cos(hbarp - 30.0 * kDeg) + 0.24 * std::cos(2.0 * hbarp) +
                   0.32 * std::cos(3.0 * hbarp + 6.0 * kDeg) -
                   0.20 * std::cos(4.0 * hbarp - 63.0 * kDeg);
  const double dTheta = 30.0 * kDeg * std::exp(-std::pow((hbarp / kDeg - 275.0) / 25.0, 2.0));
  const double cbarp7 = std::pow(Cbarp, 7.0);
  const double rc = 2.0 * std::sqrt(cbarp7 / (cbarp7 + k25To7));
  const double l50 = (Lbarp - 50.0) * (Lbarp - 50.0);
  const double sl = 1.0 + 0.015 * l50 / std::sqrt(20.0 + l50);
  const double sc = 1.0 + 0.045 * Cbarp;
  const double sh = 1.0 + 0.015 * Cbarp * t;
  const double rt = -std::sin(2.0 * dTheta) * rc;

  const double tl = dLp / sl, tc = dCp / sc, th = dHp / sh;
  return std::sqrt(tl * tl + tc * tc + th * th + rt * tc * th);
}

namespace {
void CheckPairs(std::span<const float> lab1, std::span<const float> lab2, std::span<float> out) {
  if (lab1.size() % 3 != 0 || lab2.size() != lab1.size() || out.size() != lab1.size() / 3)
    throw Error("DeltaE: arrays must hold equal numbers of Lab triples and one output per pair");
}
}  // namespace

void DeltaE76(std::span<const float> lab1, std::span<const float> lab2, std::span<float> out) {
  CheckPairs(lab1, lab2, out);
  for (std::size_t i = 0; i < out.size(); ++i) {
    out[i] = DeltaE76(Vec3<float>{lab1[3 * i], lab1[3 * i + 1], lab1[3 * i + 2]},
                      Vec3<float>{lab2[3 * i], lab2[3 * i + 1], lab2[3 * i + 2]});
  }
}

void DeltaE2000(std::span<const float> lab1, std::span<const float> lab2, std::span<float> out) {
  CheckPairs(lab1, lab2, out);
#pragma omp parallel for schedule(static) if (out.size() > 16384)
  for (std::size_t i = 0; i < out.size(); ++i) {
    out[i] =
        static_cast<float>(DeltaE2000(Vec3<double>{lab1[3 * i], lab1[3 * i + 1], lab1[3 * i + 2]},
                                      Vec3<double>{lab2[3 * i], lab2[3 * i + 1], lab2[3 * i + 2]}));
  }
}

}  // namespace fusedep::color
