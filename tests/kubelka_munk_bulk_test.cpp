// Tests that the blocked, vectorised bulk Kubelka-Munk forms equal the scalar templates.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>
#include <span>
#include <string>
#include <vector>

#include "color/kubelka_munk.h"
#include "color/materials.h"
#include "util/error.h"

namespace fusedep {
namespace {

using color::Vec3;

// Eight materials: random reflectances and scatterings, one of them a perfect white (K = 0,
// which takes the K/S floor), so that every material count 2..8 can be taken from it.
Materials EightMaterials() {
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> refl(0.005, 0.95), scat(0.3, 3.0);
  std::string list;
  for (int m = 0; m < 8; ++m) {
    const bool white = m == 6;
    char item[256];
    std::snprintf(item, sizeof item,
                  R"(%s{"name": "m%d", "reflectance": [%.9f, %.9f, %.9f], )"
                  R"("scattering": [%.6f, %.6f, %.6f]})",
                  m ? ", " : "", m, white ? 1.0 : refl(rng), white ? 1.0 : refl(rng),
                  white ? 1.0 : refl(rng), scat(rng), scat(rng), scat(rng));
    list += item;
  }
  return ParseMaterials(R"({"name": "eight", "materials": [)" + list + "]}", "eight.json");
}

Materials FirstOf(const Materials& all, int n) {
  std::vector<std::string> names;
  for (int i = 0; i < n; ++i) names.push_back(all.items[i].name);
  return SubsetMaterials(all, names);
}

// `rows` mixtures: the vertices and edge midpoints first, then random points of the simplex
// with about a third of the entries zero.
std::vector<double> TestMixtures(int n, std::size_t rows, unsigned seed) {
  std::mt19937 rng(seed);
  std::exponential_distribution<double> expo(1.0);
  std::uniform_int_distribution<int> coin(0, 2);
  std::vector<double> w;
  std::vector<std::vector<double>> fixed;
  for (int i = 0; i < n; ++i) {
    std::vector<double> v(n, 0.0);
    v[i] = 1;
    fixed.push_back(v);
    for (int j = i + 1; j < n; ++j) {
      std::vector<double> e(n, 0.0);
      e[i] = e[j] = 0.5;
      fixed.push_back(e);
    }
  }
  for (std::size_t r = 0; r < rows; ++r) {
    std::vector<double> v(n, 0.0);
    if (r < fixed.size()) {
      v = fixed[r];
    } else {
      double sum = 0;
      for (int i = 0; i < n; ++i) sum += v[i] = coin(rng) == 0 ? 0.0 : expo(rng);
      if (sum == 0) v[0] = sum = 1;
      for (double& x : v) x /= sum;
    }
    w.insert(w.end(), v.begin(), v.end());
  }
  return w;
}

double Norm(const Vec3<double>& v) { return std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]); }

struct Errors {
  double refl_f = 0, lab_f = 0;       // float bulk vs float scalar, relative
  double refl_d = 0, lab_d = 0;       // double bulk vs double scalar, relative
  double lab_f_vs_double = 0;         // float bulk vs double scalar, absolute (CIELAB units)
  double lab_f_scalar_vs_double = 0;  // float scalar vs double scalar, absolute: the reference
};

// Relative differences: per channel for reflectance (every channel is > 0); for CIELAB relative
// to the colour's magnitude, since a* and b* near zero are differences of two cube roots and
// carry the rounding of the whole colour, not of their own size.
Errors Compare(const KubelkaMunk& km, const std::vector<double>& w) {
  const int n = km.materials();
  const std::size_t rows = w.size() / n;
  const std::vector<float> wf(w.begin(), w.end());
  std::vector<float> refl_f(rows * 3), lab_f(rows * 3);
  std::vector<double> refl_d(rows * 3), lab_d(rows * 3);
  km.Reflectance(std::span<const float>(wf), std::span<float>(refl_f));
  km.Lab(std::span<const float>(wf), std::span<float>(lab_f));
  km.Reflectance(std::span<const double>(w), std::span<double>(refl_d));
  km.Lab(std::span<const double>(w), std::span<double>(lab_d));
  Errors e;
  for (std::size_t r = 0; r < rows; ++r) {
    const Vec3<float> rf = km.Reflectance(&wf[r * n]), lf = km.Lab(&wf[r * n]);
    const Vec3<double> rd = km.Reflectance(&w[r * n]), ld = km.Lab(&w[r * n]);
    const Vec3<double> lfd{lf[0], lf[1], lf[2]};
    for (int c = 0; c < 3; ++c) {
      const std::size_t at = 3 * r + c;
      const double bf_r = refl_f[at], bf_l = lab_f[at], sf_r = rf[c], sf_l = lf[c];
      e.refl_f = std::max(e.refl_f, std::abs(bf_r - sf_r) / sf_r);
      e.lab_f = std::max(e.lab_f, std::abs(bf_l - sf_l) / std::max(1.0, Norm(lfd)));
      e.refl_d = std::max(e.refl_d, std::abs(refl_d[at] - rd[c]) / rd[c]);
      e.lab_d = std::max(e.lab_d, std::abs(lab_d[at] - ld[c]) / std::max(1.0, Norm(ld)));
      e.lab_f_vs_double = std::max(e.lab_f_vs_double, std::abs(bf_l - ld[c]));
      e.lab_f_scalar_vs_double = std::max(e.lab_f_scalar_vs_double, std::abs(sf_l - ld[c]));
    }
  }
  return e;
}

void ExpectClose(const Errors& e, const std::string& where) {
  EXPECT_LT(e.refl_f, 1e-5) << where;
  EXPECT_LT(e.lab_f, 1e-5) << where;
  EXPECT_LT(e.refl_d, 1e-12) << where;
  EXPECT_LT(e.lab_d, 1e-12) << where;
  // The float bulk Lab (its own vectorised cube root) is as close to the double result as the
  // float scalar template (std::cbrt) is, up to a few units in the last place of L* ~ 100.
  EXPECT_LT(e.lab_f_vs_double, 2 * e.lab_f_scalar_vs_double + 1e-4) << where;
}

TEST(KubelkaMunkBulk, EqualsScalarForTheDefaultMaterials) {
  const KubelkaMunk km(LoadMaterials(DefaultMaterialsPath()));
  ExpectClose(Compare(km, TestMixtures(km.materials(), 20000, 1)), "default materials");
}

TEST(KubelkaMunkBulk, EqualsScalarForEveryMaterialCount) {
  const Materials all = EightMaterials();
  for (int n = 2; n <= 8; ++n) {
    const KubelkaMunk km(FirstOf(all, n));
    ExpectClose(Compare(km, TestMixtures(n, 3000, 100 + n)), "materials " + std::to_string(n));
  }
}

TEST(KubelkaMunkBulk, EqualsScalarAtEveryBlockBoundary) {
  // Lengths around the block (256 mixtures) and lane (16) sizes, and a partial last block.
  const KubelkaMunk km(LoadMaterials(DefaultMaterialsPath()));
  for (std::size_t rows : {1, 2, 15, 16, 17, 255, 256, 257, 511, 513, 1000})
    ExpectClose(Compare(km, TestMixtures(km.materials(), rows, static_cast<unsigned>(rows))),
                "rows " + std::to_string(rows));
}

TEST(KubelkaMunkBulk, EqualsScalarOnTheMultithreadedPath) {
  // From 65536 mixtures on, blocks are spread over threads; the result must not change.
  const KubelkaMunk km(LoadMaterials(DefaultMaterialsPath()));
  ExpectClose(Compare(km, TestMixtures(km.materials(), 70001, 5)), "70001 rows");
}

TEST(KubelkaMunkBulk, PerfectWhiteTakesTheRatioFloorLikeTheScalarForm) {
  const KubelkaMunk km(FirstOf(EightMaterials(), 8));
  std::vector<float> w(8, 0.0f);
  w[6] = 1;  // m6 has reflectance 1: K = 0
  std::vector<float> rgb(3);
  km.Reflectance(std::span<const float>(w), std::span<float>(rgb));
  const float expected = KubelkaMunk::ReflectanceOfRatio(float(KubelkaMunk::kMinRatio));
  for (int c = 0; c < 3; ++c) {
    EXPECT_FLOAT_EQ(rgb[c], expected);
    EXPECT_FLOAT_EQ(rgb[c], km.Reflectance(w.data())[c]);
  }
}

TEST(KubelkaMunkBulk, RejectsArraysOfInconsistentLength) {
  const KubelkaMunk km(LoadMaterials(DefaultMaterialsPath()));
  std::vector<float> w(10, 0.2f), out(6), short_out(5);
  EXPECT_NO_THROW(km.Lab(std::span<const float>(w), std::span<float>(out)));
  EXPECT_THROW(km.Lab(std::span<const float>(w), std::span<float>(short_out)), Error);
  EXPECT_THROW(km.Reflectance(std::span<const float>(w.data(), 9), std::span<float>(out)), Error);
}

}  // namespace
}  // namespace fusedep
