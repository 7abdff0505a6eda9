// Tests of the broadband Kubelka-Munk model: pure materials, symmetry, the R(K/S) inverse, the
// analytic Lab Jacobian against finite differences, bulk forms, monotonicity and K/S invariance.
#include "color/kubelka_munk.h"

#include <fmt/format.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>
#include <random>
#include <span>
#include <string>
#include <vector>

#include "color/color_space.h"
#include "color/materials.h"
#include "util/error.h"

namespace fusedep {
namespace {

using color::Vec3;

const std::string kDefaultFile = std::string(FUSEDEP_SOURCE_DIR) + "/data/materials/cmykw-pla.json";

// The numbers a random materials file was written from, kept to check the model against.
struct RandomSet {
  std::vector<Vec3<double>> reflectance, scattering;
  std::string json;
  Materials Parse() const { return ParseMaterials(json, "random.json"); }
};

std::string Triple(const Vec3<double>& v) { return fmt::format("[{}, {}, {}]", v[0], v[1], v[2]); }

// Writes a materials file from reflectances and scatterings ("{}" prints doubles exactly).
std::string MaterialsJson(const std::vector<Vec3<double>>& r, const std::vector<Vec3<double>>& s) {
  std::string list;
  for (std::size_t i = 0; i < r.size(); ++i)
    list += fmt::format(R"({}{{"name": "m{}", "reflectance": {}, "scattering": {}}})",
                        i ? ", " : "", i, Triple(r[i]), Triple(s[i]));
  return R"({"name": "random", "materials": [)" + list + "]}";
}

// `n` materials with reflectance in [0.01, 0.95] (K/S >= 1.3e-3, far above the kMinRatio floor)
// and scattering log-uniform in [0.2, 5], independently per channel.
RandomSet MakeRandomSet(std::mt19937_64& rng, int n) {
  std::uniform_real_distribution<double> refl(0.01, 0.95), log_s(std::log(0.2), std::log(5.0));
  RandomSet set;
  for (int i = 0; i < n; ++i) {
    set.reflectance.push_back({refl(rng), refl(rng), refl(rng)});
    set.scattering.push_back({std::exp(log_s(rng)), std::exp(log_s(rng)), std::exp(log_s(rng))});
  }
  set.json = MaterialsJson(set.reflectance, set.scattering);
  return set;
}

// A uniformly random point of the simplex.
std::vector<double> RandomMixture(std::mt19937_64& rng, int n) {
  std::exponential_distribution<double> e(1.0);
  std::vector<double> w(n);
  for (double& x : w) x = e(rng);
  const double sum = std::accumulate(w.begin(), w.end(), 0.0);
  for (double& x : w) x /= sum;
  return w;
}

// A mixture within `eps` (in total) of a random vertex.
std::vector<double> NearVertex(std::mt19937_64& rng, int n, double eps) {
  std::vector<double> w = RandomMixture(rng, n);
  const int v = std::uniform_int_distribution<int>(0, n - 1)(rng);
  for (double& x : w) x *= eps;
  w[v] += 1.0 - eps;
  return w;
}

std::vector<double> Vertex(int n, int i) {
  std::vector<double> w(n, 0.0);
  w[i] = 1.0;
  return w;
}

// K/S -> R with the textbook form 1 + a - sqrt(a^2 + 2a) (the model uses another form).
double TextbookReflectance(double a) { return 1.0 + a - std::sqrt(a * a + 2.0 * a); }

TEST(KubelkaMunk, RejectsTooFewOrTooManyMaterials) {
  Materials m = LoadMaterials(kDefaultFile);
  m.items.resize(1);
  EXPECT_THROW(KubelkaMunk{m}, Error);
  m.items.assign(kMaxMaterials + 1, m.items[0]);
  EXPECT_THROW(KubelkaMunk{m}, Error);
}

TEST(KubelkaMunk, PureMaterialReproducesItsReflectance) {
  std::mt19937_64 rng(1);
  for (int trial = 0; trial < 40; ++trial) {
    const int n = 2 + trial % (kMaxMaterials - 1);
    const RandomSet set = MakeRandomSet(rng, n);
    const KubelkaMunk km(set.Parse());
    ASSERT_EQ(km.materials(), n);
    for (int i = 0; i < n; ++i) {
      const std::vector<double> w = Vertex(n, i);
      const Vec3<double> r = km.Reflectance(w.data());
      const Vec3<double> lab = km.Lab(w.data());
      const Vec3<double> want_lab = color::LinearToLab(set.reflectance[i]);
      for (int c = 0; c < 3; ++c) {
        EXPECT_NEAR(r[c], set.reflectance[i][c], 1e-12) << "trial " << trial << " material " << i;
        EXPECT_NEAR(lab[c], want_lab[c], 1e-9) << "trial " << trial << " material " << i;
      }
    }
  }
  // And the default file's materials.
  const Materials m = LoadMaterials(kDefaultFile);
  const KubelkaMunk km(m);
  for (int i = 0; i < m.size(); ++i) {
    const std::vector<double> w = Vertex(m.size(), i);
    const Vec3<double> r = km.Reflectance(w.data());
    for (int c = 0; c < 3; ++c) EXPECT_NEAR(r[c], m.items[i].reflectance[c], 1e-12);
  }
}

TEST(KubelkaMunk, MixingIsSymmetricUnderPermutation) {
  std::mt19937_64 rng(2);
  for (int trial = 0; trial < 30; ++trial) {
    const int n = 2 + trial % (kMaxMaterials - 1);
    const RandomSet set = MakeRandomSet(rng, n);
    std::vector<int> p(n);
    std::iota(p.begin(), p.end(), 0);
    std::shuffle(p.begin(), p.end(), rng);
    // Material j of the permuted file is material p[j] of the original.
    std::vector<Vec3<double>> r2, s2;
    for (int j = 0; j < n; ++j) {
      r2.push_back(set.reflectance[p[j]]);
      s2.push_back(set.scattering[p[j]]);
    }
    const KubelkaMunk km(set.Parse());
    const KubelkaMunk permuted(ParseMaterials(MaterialsJson(r2, s2), "permuted.json"));
    for (int k = 0; k < 10; ++k) {
      const std::vector<double> w = RandomMixture(rng, n);
      std::vector<double> w2(n);
      for (int j = 0; j < n; ++j) w2[j] = w[p[j]];
      const Vec3<double> a = km.Reflectance(w.data()), b = permuted.Reflectance(w2.data());
      const Vec3<double> la = km.Lab(w.data()), lb = permuted.Lab(w2.data());
      for (int c = 0; c < 3; ++c) {
        EXPECT_NEAR(a[c], b[c], 1e-13);
        EXPECT_NEAR(la[c], lb[c], 1e-10);
      }
      // The Jacobian's columns permute with the materials.
      std::vector<double> ja(3 * n), jb(3 * n);
      km.LabJacobian(w.data(), ja.data());
      permuted.LabJacobian(w2.data(), jb.data());
      for (int row = 0; row < 3; ++row)
        for (int j = 0; j < n; ++j)
          EXPECT_NEAR(jb[row * n + j], ja[row * n + p[j]],
                      1e-9 * (1 + std::abs(ja[row * n + p[j]])));
    }
  }
}

TEST(KubelkaMunk, TwoMaterialMixIsTheSwappedMixAtOneMinusT) {
  const Materials all = LoadMaterials(kDefaultFile);
  std::mt19937_64 rng(3);
  const std::vector<std::pair<std::string, std::string>> pairs = {
      {"cyan", "yellow"}, {"magenta", "white"}, {"black", "white"}, {"yellow", "magenta"}};
  for (const auto& [x, y] : pairs) {
    const KubelkaMunk xy(SubsetMaterials(all, {x, y})), yx(SubsetMaterials(all, {y, x}));
    for (int k = 0; k <= 20; ++k) {
      const double t = k / 20.0;
      const std::vector<double> w = {t, 1.0 - t}, swapped = {1.0 - t, t};
      const Vec3<double> a = xy.Lab(w.data()), b = yx.Lab(swapped.data());
      for (int c = 0; c < 3; ++c) EXPECT_NEAR(a[c], b[c], 1e-10) << x << "/" << y << " t " << t;
    }
  }
  // Random pairs, including scattering that differs between the two.
  for (int trial = 0; trial < 20; ++trial) {
    const RandomSet set = MakeRandomSet(rng, 2);
    const KubelkaMunk xy(set.Parse());
    const KubelkaMunk yx(ParseMaterials(MaterialsJson({set.reflectance[1], set.reflectance[0]},
                                                      {set.scattering[1], set.scattering[0]}),
                                        "swapped.json"));
    const double t = std::uniform_real_distribution<double>(0, 1)(rng);
    const std::vector<double> w = {t, 1.0 - t}, swapped = {1.0 - t, t};
    const Vec3<double> a = xy.Reflectance(w.data()), b = yx.Reflectance(swapped.data());
    for (int c = 0; c < 3; ++c) EXPECT_NEAR(a[c], b[c], 1e-13) << "trial " << trial;
  }
}

TEST(KubelkaMunk, ReflectanceOfRatioInvertsKOverS) {
  std::mt19937_64 rng(4);
  // a -> R -> (1 - R)^2 / (2 R) over twelve decades of a.
  std::uniform_real_distribution<double> log_a(std::log(1e-8), std::log(1e4));
  for (int k = 0; k < 2000; ++k) {
    const double a = std::exp(log_a(rng));
    const double r = KubelkaMunk::ReflectanceOfRatio(a);
    ASSERT_GT(r, 0.0);
    ASSERT_LT(r, 1.0);
    EXPECT_NEAR((1 - r) * (1 - r) / (2 * r), a, 1e-9 * a) << "a " << a;
    if (a > 1e-3 && a < 10) {
      EXPECT_NEAR(r, TextbookReflectance(a), 1e-13) << "a " << a;
    }
    const float rf = KubelkaMunk::ReflectanceOfRatio(static_cast<float>(a));
    EXPECT_NEAR(rf, r, 4e-7 * r) << "float, a " << a;
  }
  // R -> K/S -> R.
  std::uniform_real_distribution<double> refl(1e-4, 1.0 - 1e-4);
  for (int k = 0; k < 2000; ++k) {
    const double r = refl(rng);
    EXPECT_NEAR(KubelkaMunk::ReflectanceOfRatio((1 - r) * (1 - r) / (2 * r)), r, 1e-12);
  }
  EXPECT_EQ(KubelkaMunk::ReflectanceOfRatio(0.0), 1.0);
  // Strictly decreasing: more absorption per unit scattering reflects less.
  double prev = 1.0;
  for (double a = 1e-6; a < 1e3; a *= 1.5) {
    const double r = KubelkaMunk::ReflectanceOfRatio(a);
    EXPECT_LT(r, prev) << "a " << a;
    prev = r;
  }
}

// The central-difference step for coordinate i at w: at most 1e-6, and small enough that K/S
// moves by at most 1e-4 of itself in every channel. Near a vertex K/S can be very sensitive
// (a little cyan in yellow multiplies yellow's red K/S many times over), and a fixed step would
// measure the curvature of R(K/S) instead of the Jacobian. The relative bound also keeps K/S
// within 1e-4 of a value >= 1.3e-3 (reflectances <= 0.95), far above the kMinRatio floor.
double Step(const Materials& m, const std::vector<double>& w, int i) {
  double h = 1e-6;
  for (int c = 0; c < 3; ++c) {
    double k = 0, s = 0;
    for (int j = 0; j < m.size(); ++j) {
      k += w[j] * m.items[j].absorption[c];
      s += w[j] * m.items[j].scattering[c];
    }
    const double a = k / s;
    // d(K/S)/dw_i = (K_i - a S_i) / S, relative to a.
    const double sensitivity =
        std::abs(m.items[i].absorption[c] - a * m.items[i].scattering[c]) / (s * a);
    if (sensitivity > 0) h = std::min(h, 1e-4 / sensitivity);
  }
  return h;
}

// Largest |analytic - central difference| over the Jacobian, relative to its largest entry.
double JacobianError(const Materials& m, const std::vector<double>& w) {
  const KubelkaMunk km(m);
  const int n = km.materials();
  std::vector<double> jac(3 * n);
  const Vec3<double> lab = km.LabJacobian(w.data(), jac.data());
  const Vec3<double> direct = km.Lab(w.data());
  for (int c = 0; c < 3; ++c) EXPECT_NEAR(lab[c], direct[c], 1e-10);
  double max_err = 0, max_entry = 0;
  for (int i = 0; i < n; ++i) {
    // Each coordinate on its own, off the simplex: the formula is defined there too.
    const double h = Step(m, w, i);
    std::vector<double> up = w, down = w;
    up[i] += h;
    down[i] -= h;
    const Vec3<double> lu = km.Lab(up.data()), ld = km.Lab(down.data());
    for (int row = 0; row < 3; ++row) {
      const double fd = (lu[row] - ld[row]) / (2 * h);
      max_err = std::max(max_err, std::abs(fd - jac[row * n + i]));
      max_entry = std::max(max_entry, std::abs(jac[row * n + i]));
    }
  }
  EXPECT_GT(max_entry, 0.0);
  return max_err / max_entry;
}

TEST(KubelkaMunk, LabJacobianMatchesFiniteDifferences) {
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> log_eps(std::log(1e-8), std::log(1e-2));
  std::vector<std::pair<Materials, int>> runs = {{LoadMaterials(kDefaultFile), 200}};
  for (int trial = 0; trial < 8; ++trial)
    runs.push_back({MakeRandomSet(rng, 2 + trial % (kMaxMaterials - 1)).Parse(), 40});
  double worst = 0;
  int count = 0;
  for (const auto& [materials, mixtures] : runs) {
    const int n = materials.size();
    for (int k = 0; k < mixtures; ++k) {
      std::vector<double> w;
      if (k < n)
        w = Vertex(n, k);
      else if (k % 3 == 0)
        w = NearVertex(rng, n, std::exp(log_eps(rng)));
      else
        w = RandomMixture(rng, n);
      const double err = JacobianError(materials, w);
      EXPECT_LT(err, 1e-4) << "materials " << n << " mixture " << k;
      worst = std::max(worst, err);
      ++count;
    }
  }
  EXPECT_GE(count, 400);
  RecordProperty("worst_relative_error", fmt::format("{:.3g}", worst));
}

TEST(KubelkaMunk, LabJacobianPredictsAFiniteStepOnTheSimplex) {
  // A sanity check of scale: a small move along the simplex changes Lab by J dw, to first order.
  std::mt19937_64 rng(6);
  const KubelkaMunk km(LoadMaterials(kDefaultFile));
  const int n = km.materials();
  for (int k = 0; k < 50; ++k) {
    const std::vector<double> w = RandomMixture(rng, n), v = RandomMixture(rng, n);
    const double t = 1e-5;
    std::vector<double> moved(n), jac(3 * n);
    for (int i = 0; i < n; ++i) moved[i] = w[i] + t * (v[i] - w[i]);
    const Vec3<double> lab = km.LabJacobian(w.data(), jac.data()), after = km.Lab(moved.data());
    for (int row = 0; row < 3; ++row) {
      double predicted = 0;
      for (int i = 0; i < n; ++i) predicted += jac[row * n + i] * t * (v[i] - w[i]);
      const double actual = after[row] - lab[row];
      EXPECT_NEAR(actual, predicted, 1e-3 * std::abs(predicted) + 1e-9) << "row " << row;
    }
  }
}

TEST(KubelkaMunk, BulkFormsEqualTheScalarForms) {
  std::mt19937_64 rng(7);
  const RandomSet set = MakeRandomSet(rng, 6);
  for (const Materials& m : {LoadMaterials(kDefaultFile), set.Parse()}) {
    const KubelkaMunk km(m);
    const int n = km.materials();
    const int rows = 37;  // two full blocks of 16 and a partial one
    std::vector<double> w;
    for (int r = 0; r < rows; ++r) {
      const std::vector<double> one = r < n ? Vertex(n, r) : RandomMixture(rng, n);
      w.insert(w.end(), one.begin(), one.end());
    }
    const std::vector<float> wf(w.begin(), w.end());
    std::vector<double> refl(rows * 3), lab(rows * 3);
    std::vector<float> refl_f(rows * 3), lab_f(rows * 3), srgb(rows * 3);
    km.Reflectance(std::span<const double>(w), std::span<double>(refl));
    km.Lab(std::span<const double>(w), std::span<double>(lab));
    km.Reflectance(std::span<const float>(wf), std::span<float>(refl_f));
    km.Lab(std::span<const float>(wf), std::span<float>(lab_f));
    km.Srgb(std::span<const double>(w), std::span<float>(srgb));
    for (int r = 0; r < rows; ++r) {
      const Vec3<double> rd = km.Reflectance(&w[r * n]), ld = km.Lab(&w[r * n]);
      const Vec3<float> rf = km.Reflectance(&wf[r * n]), lf = km.Lab(&wf[r * n]);
      for (int c = 0; c < 3; ++c) {
        const int at = r * 3 + c;
        // The same formula; only the compiler's contraction of a*b+c into FMA may differ
        // between the vectorised bulk loop and the scalar one: a few units in the last place.
        EXPECT_NEAR(refl[at], rd[c], 1e-15) << "row " << r;
        EXPECT_NEAR(lab[at], ld[c], 1e-12) << "row " << r;
        EXPECT_NEAR(refl_f[at], rf[c], 4 * std::numeric_limits<float>::epsilon()) << "row " << r;
        EXPECT_NEAR(lab_f[at], lf[c], 1e-4) << "row " << r;
        EXPECT_NEAR(srgb[at], static_cast<float>(color::LinearToSrgb(rd[c])), 1e-7) << "row " << r;
        // Float against double: float precision, a sanity check that float is not truncated.
        EXPECT_NEAR(refl_f[at], rd[c], 1e-5) << "row " << r;
        EXPECT_NEAR(lab_f[at], ld[c], 2e-3) << "row " << r;
      }
    }
    // Inconsistent lengths are refused, not read past.
    std::vector<double> short_out(rows * 3 - 1);
    EXPECT_THROW(km.Reflectance(std::span<const double>(w), std::span<double>(short_out)), Error);
    EXPECT_THROW(
        km.Reflectance(std::span<const double>(w.data(), w.size() - 1), std::span<double>(refl)),
        Error);
  }
}

// L* along the straight line from w to the pure material `target`, at `steps` + 1 points.
std::vector<double> LightnessToward(const KubelkaMunk& km, const std::vector<double>& w, int target,
                                    int steps) {
  std::vector<double> out;
  for (int k = 0; k <= steps; ++k) {
    const double t = static_cast<double>(k) / steps;
    std::vector<double> m(w.size());
    for (std::size_t i = 0; i < w.size(); ++i)
      m[i] = (1 - t) * w[i] + (i == std::size_t(target) ? t : 0.0);
    out.push_back(km.Lab(m.data())[0]);
  }
  return out;
}

TEST(KubelkaMunk, AddingBlackDarkensAndAddingWhiteLightens) {
  const Materials m = LoadMaterials(kDefaultFile);
  const KubelkaMunk km(m);
  const int n = km.materials(), black = m.IndexOf("black"), white = m.IndexOf("white");
  ASSERT_GE(black, 0);
  ASSERT_GE(white, 0);
  const double black_l = color::LinearToLab(m.items[black].reflectance)[0];
  const double white_l = color::LinearToLab(m.items[white].reflectance)[0];
  std::mt19937_64 rng(8);
  for (int k = 0; k < 300; ++k) {
    // Random mixtures, the other pure materials, and near-vertex ones.
    const std::vector<double> w = k < n        ? Vertex(n, k)
                                  : k % 4 == 0 ? NearVertex(rng, n, 1e-3)
                                               : RandomMixture(rng, n);
    if (w[black] < 1.0) {
      const std::vector<double> l = LightnessToward(km, w, black, 25);
      for (std::size_t i = 1; i < l.size(); ++i) EXPECT_LT(l[i], l[i - 1]) << "mixture " << k;
      EXPECT_NEAR(l.back(), black_l, 1e-9);
    }
    if (w[white] < 1.0) {
      const std::vector<double> l = LightnessToward(km, w, white, 25);
      for (std::size_t i = 1; i < l.size(); ++i) EXPECT_GT(l[i], l[i - 1]) << "mixture " << k;
      EXPECT_NEAR(l.back(), white_l, 1e-9);
    }
  }
}

TEST(KubelkaMunk, MaterialsOfEqualKOverSMixToThatColour) {
  std::mt19937_64 rng(9);
  std::uniform_real_distribution<double> refl(0.01, 0.95), log_c(std::log(0.05), std::log(20.0));
  for (int trial = 0; trial < 20; ++trial) {
    // One reflectance, several materials whose S (and so K = S (1-R)^2 / 2R) differ by factors.
    const Vec3<double> r{refl(rng), refl(rng), refl(rng)};
    const int n = 2 + trial % (kMaxMaterials - 1);
    std::vector<Vec3<double>> rs(n, r), ss;
    for (int i = 0; i < n; ++i)
      ss.push_back({std::exp(log_c(rng)), std::exp(log_c(rng)), std::exp(log_c(rng))});
    const KubelkaMunk km(ParseMaterials(MaterialsJson(rs, ss), "equal-ratio.json"));
    for (int k = 0; k < 10; ++k) {
      const std::vector<double> w = RandomMixture(rng, n);
      const Vec3<double> got = km.Reflectance(w.data());
      for (int c = 0; c < 3; ++c) EXPECT_NEAR(got[c], r[c], 1e-12) << "trial " << trial;
    }
  }
}

TEST(KubelkaMunk, ScalingAllScatteringLeavesEveryMixtureUnchanged) {
  // S -> c S for every material (so K -> c K): K/S of any mixture, hence its colour, is unchanged.
  std::mt19937_64 rng(10);
  std::uniform_real_distribution<double> log_c(std::log(0.01), std::log(100.0));
  for (int trial = 0; trial < 20; ++trial) {
    const int n = 2 + trial % (kMaxMaterials - 1);
    const RandomSet set = MakeRandomSet(rng, n);
    const double scale = std::exp(log_c(rng));
    std::vector<Vec3<double>> scaled = set.scattering;
    for (Vec3<double>& s : scaled)
      for (double& x : s) x *= scale;
    const KubelkaMunk km(set.Parse());
    const KubelkaMunk km_scaled(ParseMaterials(MaterialsJson(set.reflectance, scaled), "s.json"));
    for (int k = 0; k < 10; ++k) {
      const std::vector<double> w = RandomMixture(rng, n);
      const Vec3<double> a = km.Lab(w.data()), b = km_scaled.Lab(w.data());
      for (int c = 0; c < 3; ++c) EXPECT_NEAR(a[c], b[c], 1e-9) << "trial " << trial;
    }
  }
  // Scaling one material's S alone does change mixtures (the test above can fail).
  const RandomSet set = MakeRandomSet(rng, 3);
  std::vector<Vec3<double>> one = set.scattering;
  for (double& x : one[0]) x *= 4.0;
  const KubelkaMunk km(set.Parse());
  const KubelkaMunk changed(ParseMaterials(MaterialsJson(set.reflectance, one), "one.json"));
  const std::vector<double> w = {0.4, 0.3, 0.3};
  const Vec3<double> a = km.Lab(w.data()), b = changed.Lab(w.data());
  EXPECT_GT(std::abs(a[0] - b[0]) + std::abs(a[1] - b[1]) + std::abs(a[2] - b[2]), 0.1);
}

}  // namespace
}  // namespace fusedep
