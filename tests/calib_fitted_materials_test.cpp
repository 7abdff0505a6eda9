// A fitted materials file (two-constant: scattering differs per material and channel) through
// the rest of fusedep: the gamut inversion stays accurate and continuous, and the analytic
// derivatives the optimal controller and the gamut refinement use stay exact.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <memory>
#include <nlohmann/json.hpp>
#include <random>
#include <set>

#include "calib/color_fit.h"
#include "calib/swatch_chart.h"
#include "color/delta_e.h"
#include "color/gamut.h"
#include "color/kubelka_munk.h"
#include "control/optimal.h"
#include "print/nozzle.h"
#include "support/gamut_checks.h"
#include "support/synthetic_swatches.h"

namespace fusedep {
namespace {

using color::Vec3;

// The materials file `calibrate colors` writes for swatches of a known two-constant model.
Materials FittedFile() {
  const testing::SyntheticTruth t = testing::MakeCmykwTruth(61);
  const std::vector<Swatch> sw =
      testing::MeasureSwatches(t.truth, ChartMixtures(t.truth.size(), true), 0.3, 8);
  const std::string csv = testing::SwatchesCsvText(sw, t.start, t.start.Names());
  const SwatchSet set = ParseSwatchCsv(csv, "SWATCHES.csv", t.start);
  const ColorFit fit = FitMaterials(t.start, set.swatches, {});
  return ParseMaterials(FittedMaterialsJson(fit, t.start, set, nlohmann::json::object(), nullptr),
                        "fitted.json");
}

class FittedMaterials : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    materials_ = new Materials(FittedFile());
    GamutOptions o;
    o.grid = 17;               // as gamut_test: small for test speed
    o.refine_iterations = 40;  // see InGamutColoursInvertAccurately
    map_ = new GamutMap(GamutMap::Build(*materials_, o));
  }
  static void TearDownTestSuite() {
    delete map_;
    delete materials_;
  }
  static Materials* materials_;
  static GamutMap* map_;
};
Materials* FittedMaterials::materials_ = nullptr;
GamutMap* FittedMaterials::map_ = nullptr;

std::vector<double> Dirichlet(std::mt19937& rng, int n, double alpha) {
  std::gamma_distribution<double> g(alpha, 1.0);
  std::vector<double> w(n);
  double s = 0;
  for (double& v : w) s += (v = g(rng) + 1e-4);
  for (double& v : w) v /= s;
  return w;
}

TEST_F(FittedMaterials, ScatteringDiffersPerMaterialAndChannel) {
  std::set<double> values;
  for (const Material& m : materials_->items)
    for (double s : m.scattering) values.insert(std::round(s * 1e6));
  EXPECT_GE(values.size(), 10u);  // 15 numbers, the reference's 3 held at 1
  for (const Material& m : materials_->items)
    if (m.name != "white") {
      EXPECT_NE(m.scattering[0], m.scattering[2]) << m.name;
    }
}

// The fixture's table refines with 40 iterations, not the default 12: at grid 17 with 12, one
// colour of these 2000 (on the gamut's edge) stops at DeltaE76 0.65; with 40 the worst is 0.20.
// The default table (grid 33, 12 iterations: what print, paint and eval build) measured 0.44
// worst on the same colours, in 19 s: too slow for this suite.
TEST_F(FittedMaterials, InGamutColoursInvertAccurately) {
  std::mt19937 rng(5);
  const GamutMap& map = *map_;
  const KubelkaMunk& km = map.km();
  double worst = 0;
  for (int t = 0; t < 2000; ++t) {
    const std::vector<double> w = Dirichlet(rng, km.materials(), 0.7);
    const Vec3<double> lab = km.Lab(w.data());
    std::vector<double> x(km.materials());
    map.InvertLab(lab, x.data());
    double s = 0;
    for (double v : x) {
      ASSERT_GE(v, 0.0);
      s += v;
    }
    ASSERT_NEAR(s, 1.0, 1e-9);
    worst = std::max(worst, color::DeltaE76(lab, km.Lab(x.data())));
  }
  std::printf("fitted materials: worst in-gamut inversion DeltaE76 %.4f\n", worst);
  EXPECT_LT(worst, 0.5);  // the bound gamut_test holds the default materials to
}

// Continuity. The bound gamut_test holds the default materials to (no fraction changes by more
// than 0.5 between neighbouring in-gamut nodes at grid 17) holds here too. Its second statement,
// that halving the step shrinks the worst jump, does not: measured 0.62, 0.47, 0.47, 0.47 and
// 0.41 at grids 9, 13, 17, 25 and 33. The worst pairs lie near the magenta corner, where this
// fitted white barely moves the colour (a fraction change of 0.47 for 6 DeltaE76), so the
// inverse is steep there, not broken: what shows continuity is that each table node is the
// solution reached from its neighbour's mixture by the solver itself (the same branch of the
// family), which is checked for every in-gamut neighbour pair whose mixtures differ by > 0.05.
TEST_F(FittedMaterials, NeighbouringInGamutNodesLieOnOneBranch) {
  std::size_t pairs = 0;
  const double worst = testing::WorstInGamutNeighbourJump(*map_, &pairs);
  std::printf("fitted materials: worst neighbour jump %.4f at grid 17 (%zu pairs)\n", worst, pairs);
  EXPECT_GT(pairs, 500u);
  EXPECT_LE(worst, 0.5);
  const int g = map_->grid(), n = map_->km().materials();
  const auto& table = map_->table();
  auto srgb = [g](std::size_t idx) {
    return Vec3<double>{double(idx / (g * g)) / (g - 1), double(idx / g % g) / (g - 1),
                        double(idx % g) / (g - 1)};
  };
  auto node = [&](std::size_t idx) {
    return std::vector<double>(table.begin() + idx * n, table.begin() + (idx + 1) * n);
  };
  auto inside = [&](std::size_t idx) {
    const std::vector<double> w = node(idx);
    return color::DeltaE76(color::SrgbToLab(srgb(idx)), map_->km().Lab(w.data())) < 0.5;
  };
  int checked = 0;
  for (std::size_t a = 0; a < table.size() / n; ++a) {
    const std::size_t i = a / (g * g), j = a / g % g, k = a % g;
    const std::size_t nb[3] = {a + std::size_t(g) * g, a + g, a + 1};
    const bool ok[3] = {i + 1 < std::size_t(g), j + 1 < std::size_t(g), k + 1 < std::size_t(g)};
    for (int d = 0; d < 3; ++d) {
      if (!ok[d] || !inside(a) || !inside(nb[d])) continue;
      const std::vector<double> wa = node(a), wb = node(nb[d]);
      double jump = 0;
      for (int m = 0; m < n; ++m) jump = std::max(jump, std::abs(wa[m] - wb[m]));
      if (jump <= 0.05) continue;
      ++checked;
      std::vector<double> x = wa;  // from a's mixture, solve b's colour as the table does
      RefineInverse(map_->km(), color::SrgbToLab(srgb(nb[d])), GamutOptions{}.regularization, 200,
                    x.data());
      double apart = 0;
      for (int m = 0; m < n; ++m) apart = std::max(apart, std::abs(x[m] - wb[m]));
      EXPECT_LT(apart, 0.02) << "nodes " << a << " and " << nb[d] << " (jump " << jump << ")";
    }
  }
  std::printf("fitted materials: %d neighbour pairs with a jump > 0.05 each on one branch\n",
              checked);
  EXPECT_GT(checked, 10);
}

// d(Lab)/dw of Kubelka-Munk (used by the gamut refinement and the optimal controller).
TEST_F(FittedMaterials, LabJacobianMatchesCentralDifferences) {
  std::mt19937 rng(9);
  const KubelkaMunk& km = map_->km();
  const int n = km.materials();
  for (int t = 0; t < 50; ++t) {
    std::vector<double> w = Dirichlet(rng, n, 1.0);
    std::vector<double> jac(3 * n);
    km.LabJacobian(w.data(), jac.data());
    for (int i = 0; i < n; ++i) {
      std::vector<double> up = w, down = w;
      const double h = 1e-6;
      up[i] += h;
      down[i] -= h;
      const Vec3<double> a = km.Lab(up.data()), b = km.Lab(down.data());
      for (int c = 0; c < 3; ++c) {
        const double fd = (a[c] - b[c]) / (2 * h);
        EXPECT_NEAR(jac[c * n + i], fd, 1e-5 * std::max(1.0, std::abs(fd)));
      }
    }
  }
}

// The optimal controller's objective gradient (adjoint nozzle, analytic Kubelka-Munk), as
// optimal_test checks it for the default materials.
TEST_F(FittedMaterials, OptimalGradientMatchesCentralDifferences) {
  std::mt19937 rng(13);
  const KubelkaMunk& km = map_->km();
  const int n = km.materials();
  for (const NozzleParams& nozzle : {NozzleParams{}, NozzleParams{0.3, 0, {}}}) {
    const std::size_t steps = 20;
    Mixtures u(steps, n), other(steps, n);
    for (std::size_t r = 0; r < steps; ++r) {
      const std::vector<double> a = Dirichlet(rng, n, 1.0), b = Dirichlet(rng, n, 0.3);
      std::copy(a.begin(), a.end(), u.row(r).begin());
      std::copy(b.begin(), b.end(), other.row(r).begin());
    }
    std::vector<double> lab(steps * 3);
    km.Lab(std::span<const double>(other.w), std::span<double>(lab));
    const std::vector<float> target(lab.begin(), lab.end());
    Mixtures grad;
    TrajectoryObjective(km, nozzle, target, u, &grad);
    double scale = 0;
    std::vector<double> fd(u.w.size());
    for (std::size_t i = 0; i < u.w.size(); ++i) {
      Mixtures up = u, down = u;
      const double h = 1e-6;
      up.w[i] += h;
      down.w[i] -= h;
      fd[i] = (TrajectoryObjective(km, nozzle, target, up) -
               TrajectoryObjective(km, nozzle, target, down)) /
              (2 * h);
      scale = std::max(scale, std::abs(fd[i]));
    }
    ASSERT_GT(scale, 1.0);
    for (std::size_t i = 0; i < u.w.size(); ++i) {
      if (i / n + static_cast<std::size_t>(nozzle.delay) >= steps) continue;
      EXPECT_LT(std::abs(grad.w[i] - fd[i]) / std::max(std::abs(fd[i]), 1e-3 * scale), 1e-4)
          << "entry " << i << " (xi " << nozzle.xi << ", delay " << nozzle.delay << ")";
    }
  }
}

}  // namespace
}  // namespace fusedep
