// Tests of the stratified (sublayer) method: the linear colour model and its inverse, the convex
// hull and minimum enclosing triangle against shapes whose answer is known, the plan's exactness
// under the linear model, its larger error under Kubelka-Munk, degenerate layers and the purge.
#include "control/sublayer.h"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <random>
#include <set>

#include "color/color_space.h"
#include "color/delta_e.h"
#include "color/kubelka_munk.h"
#include "color/materials.h"
#include "util/error.h"

namespace fusedep {
namespace {

Materials DefaultMaterials() {
  return LoadMaterials(std::string(FUSEDEP_SOURCE_DIR) + "/data/materials/cmykw-pla.json");
}

// The CMY primaries of the default file, read from the file's numbers (not through the code).
const std::array<color::Vec3<double>, 3> kCmy = {
    {{0.005, 0.36799, 0.562149}, {0.586765, 0.038299, 0.262545}, {0.917082, 0.486619, 0.014884}}};

color::Vec3<double> Mix(const double* w) {
  color::Vec3<double> c{};
  for (int i = 0; i < 3; ++i)
    for (int ch = 0; ch < 3; ++ch) c[ch] += w[i] * kCmy[i][ch];
  return c;
}

// Uniform random points of the mixture simplex (sorted-uniform construction).
std::vector<std::array<double, 3>> RandomMixtures(int count, std::uint32_t seed, double lo = 0,
                                                  double hi = 1) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(0, 1);
  std::vector<std::array<double, 3>> out;
  while (static_cast<int>(out.size()) < count) {
    double a = u(rng), b = u(rng);
    if (a > b) std::swap(a, b);
    const std::array<double, 3> w = {a, b - a, 1 - b};
    if (*std::min_element(w.begin(), w.end()) >= lo && *std::max_element(w.begin(), w.end()) <= hi)
      out.push_back(w);
  }
  return out;
}

double PolygonArea(const std::vector<SimplexPoint>& p) {
  double a = 0;
  for (std::size_t i = 0; i < p.size(); ++i) {
    const auto& q = p[i];
    const auto& r = p[(i + 1) % p.size()];
    a += q[0] * r[1] - q[1] * r[0];
  }
  return std::abs(a) / 2;
}

double TriangleArea(const std::array<SimplexPoint, 3>& t) {
  return PolygonArea({t[0], t[1], t[2]});
}

// True when p lies in triangle t (within eps of its sides).
bool Contains(const std::array<SimplexPoint, 3>& t, const SimplexPoint& p, double eps = 1e-12) {
  auto cross = [](const SimplexPoint& o, const SimplexPoint& a, const SimplexPoint& b) {
    return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]);
  };
  const double sign = cross(t[0], t[1], t[2]) > 0 ? 1 : -1;
  for (int i = 0; i < 3; ++i)
    if (sign * cross(t[i], t[(i + 1) % 3], p) < -eps) return false;
  return true;
}

void ExpectInSimplex(const std::array<SimplexPoint, 3>& t) {
  for (const auto& v : t) {
    EXPECT_GE(v[0], 0);
    EXPECT_GE(v[1], 0);
    EXPECT_LE(v[0] + v[1], 1 + 1e-15);
  }
}

TEST(SublayerMaterials, PicksCmyInOrderAndNamesWhatIsMissing) {
  const Materials all = DefaultMaterials();
  const Materials cmy = SublayerMaterials(all);
  ASSERT_EQ(cmy.Names(), (std::vector<std::string>{"cyan", "magenta", "yellow"}));
  EXPECT_NE(cmy.hash, all.hash);  // its own gamut cache key
  const Materials rgb = ParseMaterials(R"({"name": "rgb", "materials": [
      {"name": "red", "reflectance": [0.8, 0.1, 0.1]},
      {"name": "magenta", "reflectance": [0.6, 0.04, 0.26]},
      {"name": "blue", "reflectance": [0.1, 0.1, 0.8]}]})",
                                       "rgb.json");
  try {
    SublayerMaterials(rgb);
    FAIL() << "no error for materials without cyan and yellow";
  } catch (const Error& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("rgb.json"), std::string::npos) << m;
    EXPECT_NE(m.find("cyan, yellow"), std::string::npos) << m;
    EXPECT_EQ(m.find("no magenta"), std::string::npos) << m;
  }
}

TEST(LinearMixing, PrimariesAreThePureMaterialsColours) {
  const KubelkaMunk km(SublayerMaterials(DefaultMaterials()));
  const LinearMixing model(km);
  for (int i = 0; i < 3; ++i) {
    double w[3] = {0, 0, 0};
    w[i] = 1;
    const auto c = model.Color(w);
    for (int ch = 0; ch < 3; ++ch) EXPECT_NEAR(c[ch], kCmy[i][ch], 1e-9) << i << " " << ch;
  }
}

TEST(LinearMixing, InvertRecoversMixturesOnTheTriangle) {
  const LinearMixing model(kCmy);
  for (const auto& w : RandomMixtures(200, 1)) {
    double got[3];
    model.Invert(Mix(w.data()), got);
    for (int i = 0; i < 3; ++i) EXPECT_NEAR(got[i], w[i], 1e-12);
  }
}

// The best of a 1/300 grid over the simplex by `err`.
template <class Err>
double GridBest(const Err& err) {
  double best = 1e9;
  for (int a = 0; a <= 300; ++a)
    for (int b = 0; a + b <= 300; ++b) {
      const double m[3] = {a / 300.0, b / 300.0, (300 - a - b) / 300.0};
      best = std::min(best, err(m));
    }
  return best;
}

TEST(LinearMixing, InvertOffTheTriangleIsTheNearestPointInCielab) {
  const LinearMixing model(kCmy);
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(0, 1);
  for (int trial = 0; trial < 30; ++trial) {
    const color::Vec3<double> t = {u(rng), u(rng), u(rng)};
    double w[3];
    model.Invert(t, w);
    EXPECT_NEAR(w[0] + w[1] + w[2], 1, 1e-12);
    for (double v : w) EXPECT_GE(v, 0);
    const auto lab = color::LinearToLab(t);
    auto err = [&](const double* m) { return color::DeltaE76(color::LinearToLab(Mix(m)), lab); };
    // Nothing on a fine grid of the simplex is nearer, and the grid comes close to it.
    const double best = GridBest(err);
    EXPECT_LE(err(w), best + 1e-9) << trial;
    EXPECT_GE(err(w), best - 0.5) << trial;
  }
}

TEST(LinearMixing, NearestInLinearRgbIsTheLeastSquaresPoint) {
  const LinearMixing model(kCmy);
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(0, 1);
  for (int trial = 0; trial < 20; ++trial) {
    const color::Vec3<double> t = {u(rng), u(rng), u(rng)};
    double w[3];
    model.NearestInLinearRgb(t, w);
    auto err = [&](const double* m) {
      const auto c = Mix(m);
      return std::hypot(c[0] - t[0], c[1] - t[1], c[2] - t[2]);
    };
    const double best = GridBest(err);
    EXPECT_LE(err(w), best + 1e-12) << trial;
    EXPECT_GE(err(w), best - 0.01) << trial;
  }
}

TEST(LinearMixing, CentralProjectionKeepsTheRayFromBlack) {
  const LinearMixing model(kCmy);
  const std::array<double, 3> w = {0.2, 0.3, 0.5};
  const auto c = Mix(w.data());
  double got[3];
  ASSERT_TRUE(model.CentralProjection({0.6 * c[0], 0.6 * c[1], 0.6 * c[2]}, got));
  for (int i = 0; i < 3; ++i) EXPECT_NEAR(got[i], w[i], 1e-12);
  EXPECT_FALSE(model.CentralProjection({0, 0, 0}, got));
}

TEST(ConvexHull, SquareWithInteriorAndEdgePoints) {
  std::vector<SimplexPoint> pts = {{0.1, 0.1}, {0.3, 0.1}, {0.3, 0.3},   {0.1, 0.3},
                                   {0.2, 0.1}, {0.2, 0.2}, {0.15, 0.25}, {0.1, 0.1}};
  const auto hull = ConvexHull(pts);
  ASSERT_EQ(hull.size(), 4u);
  EXPECT_NEAR(PolygonArea(hull), 0.04, 1e-15);
}

TEST(MinimumEnclosingTriangle, ATrianglePointSetIsItsOwnAnswer) {
  const std::array<SimplexPoint, 3> tri = {{{0.1, 0.2}, {0.6, 0.15}, {0.3, 0.55}}};
  std::vector<SimplexPoint> pts(tri.begin(), tri.end());
  std::mt19937 rng(4);
  std::uniform_real_distribution<double> u(0, 1);
  for (int i = 0; i < 100; ++i) {
    double a = u(rng), b = u(rng);
    if (a + b > 1) a = 1 - a, b = 1 - b;
    pts.push_back({tri[0][0] + a * (tri[1][0] - tri[0][0]) + b * (tri[2][0] - tri[0][0]),
                   tri[0][1] + a * (tri[1][1] - tri[0][1]) + b * (tri[2][1] - tri[0][1])});
  }
  int hull = 0;
  const auto got = MinimumEnclosingTriangle(pts, &hull);
  EXPECT_EQ(hull, 3);
  EXPECT_NEAR(TriangleArea(got), TriangleArea(tri), 1e-12);
  for (const auto& v : tri) {  // the same vertices, in some order
    double nearest = 1;
    for (const auto& g : got) nearest = std::min(nearest, std::hypot(g[0] - v[0], g[1] - v[1]));
    EXPECT_LT(nearest, 1e-9);
  }
}

TEST(MinimumEnclosingTriangle, SquareNeedsTwiceItsArea) {
  // The smallest triangle around a parallelogram has twice its area (a classical result).
  const double s = 0.08;
  const std::vector<SimplexPoint> sq = {
      {0.25, 0.25}, {0.25 + s, 0.25}, {0.25 + s, 0.25 + s}, {0.25, 0.25 + s}};
  const auto got = MinimumEnclosingTriangle(sq);
  EXPECT_NEAR(TriangleArea(got), 2 * s * s, 1e-6 * s * s);
  for (const auto& p : sq) EXPECT_TRUE(Contains(got, p));
  ExpectInSimplex(got);
}

TEST(MinimumEnclosingTriangle, RegularHexagonNeedsOneAndAHalfItsArea) {
  // Extending alternate sides of a regular hexagon gives the smallest triangle: 9/6 its area.
  std::vector<SimplexPoint> hex;
  for (int k = 0; k < 6; ++k) {
    const double a = std::numbers::pi / 3 * k + 0.2;
    hex.push_back({0.33 + 0.1 * std::cos(a), 0.33 + 0.1 * std::sin(a)});
  }
  const auto got = MinimumEnclosingTriangle(hex);
  EXPECT_NEAR(TriangleArea(got), 1.5 * PolygonArea(hex), 1e-6 * PolygonArea(hex));
  for (const auto& p : hex) EXPECT_TRUE(Contains(got, p));
}

TEST(MinimumEnclosingTriangle, TheWholeSimplexGivesTheSimplex) {
  const std::vector<SimplexPoint> pts = {{0, 0}, {1, 0}, {0, 1}, {0.2, 0.3}, {0.5, 0.5}};
  const auto got = MinimumEnclosingTriangle(pts);
  EXPECT_NEAR(TriangleArea(got), 0.5, 1e-12);
  ExpectInSimplex(got);
}

TEST(MinimumEnclosingTriangle, RandomSetsAreEnclosedWithinTheSimplexAndNearlyMinimal) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(0, 1);
  for (int trial = 0; trial < 20; ++trial) {
    // Points in a disc well inside the simplex, so that the unconstrained optimum fits in it.
    const double cx = 0.27 + 0.06 * u(rng), cy = 0.27 + 0.06 * u(rng);
    const double r = 0.03 + 0.05 * u(rng);
    std::vector<SimplexPoint> pts;
    for (int i = 0; i < 200; ++i) {
      const double a = 2 * std::numbers::pi * u(rng), d = r * std::sqrt(u(rng));
      pts.push_back({cx + d * std::cos(a), cy + d * std::sin(a)});
    }
    const auto got = MinimumEnclosingTriangle(pts);
    for (const auto& p : pts) EXPECT_TRUE(Contains(got, p)) << trial;
    ExpectInSimplex(got);
    const double hull = PolygonArea(ConvexHull(pts));
    // The triangle with sides parallel to the simplex's is one candidate.
    double xmin = 1, ymin = 1, smax = 0;
    for (const auto& p : pts) {
      xmin = std::min(xmin, p[0]);
      ymin = std::min(ymin, p[1]);
      smax = std::max(smax, p[0] + p[1]);
    }
    EXPECT_LE(TriangleArea(got), 0.5 * std::pow(smax - xmin - ymin, 2) * (1 + 1e-12));
    // Every planar convex set has a circumscribed triangle of at most twice its area (Gross
    // 1918), and none smaller than itself.
    EXPECT_GE(TriangleArea(got), hull);
    EXPECT_LE(TriangleArea(got), 2 * hull * (1 + 1e-9)) << trial;
    // Nearly a disc: the smallest triangle around a disc is equilateral, 3 sqrt(3) / pi = 1.654
    // times its area; the hull of 200 points is a little smaller than the disc.
    EXPECT_LE(TriangleArea(got), 3 * std::sqrt(3.0) * r * r * (1 + 1e-9)) << trial;
  }
}

TEST(MinimumEnclosingTriangle, CollinearPointsAreAnError) {
  const std::vector<SimplexPoint> pts = {{0.1, 0.1}, {0.2, 0.2}, {0.3, 0.3}};
  EXPECT_THROW(MinimumEnclosingTriangle(pts), Error);
}

// A w x h layer of the given mixtures, with target colours under the linear model or KM.
struct Layer {
  int width, height;
  std::vector<std::array<double, 3>> mixtures;
  std::vector<double> Targets(const LinearMixing& model) const {
    std::vector<double> t;
    for (const auto& w : mixtures) {
      const auto c = model.Color(w.data());
      t.insert(t.end(), c.begin(), c.end());
    }
    return t;
  }
  std::vector<double> Targets(const KubelkaMunk& km) const {
    std::vector<double> t;
    for (const auto& w : mixtures) {
      const auto c = km.Reflectance(w.data());
      t.insert(t.end(), c.begin(), c.end());
    }
    return t;
  }
};

Layer RandomLayer(int width, int height, std::uint32_t seed, double lo = 0.05, double hi = 0.8) {
  return {width, height, RandomMixtures(width * height, seed, lo, hi)};
}

// Mean and max CIEDE76 between two linear-sRGB rasters.
std::pair<double, double> DeltaE(const std::vector<double>& a, const std::vector<double>& b) {
  double sum = 0, max = 0;
  for (std::size_t p = 0; p < a.size() / 3; ++p) {
    const auto la = color::LinearToLab(color::Vec3<double>{a[3 * p], a[3 * p + 1], a[3 * p + 2]});
    const auto lb = color::LinearToLab(color::Vec3<double>{b[3 * p], b[3 * p + 1], b[3 * p + 2]});
    const double e = color::DeltaE76(la, lb);
    sum += e;
    max = std::max(max, e);
  }
  return {sum / static_cast<double>(a.size() / 3), max};
}

void ExpectThicknessesOnTheSimplex(const SublayerPlan& plan) {
  const int k = plan.strata_count();
  ASSERT_EQ(plan.thickness.size(), plan.pixels() * k);
  for (std::size_t p = 0; p < plan.pixels(); ++p) {
    double sum = 0;
    for (int i = 0; i < k; ++i) {
      EXPECT_GE(plan.thickness[p * k + i], 0) << p;
      sum += plan.thickness[p * k + i];
    }
    EXPECT_NEAR(sum, 1, 1e-12) << p;
  }
  for (std::size_t i = 0; i < plan.strata.rows(); ++i) {
    double sum = 0;
    for (double v : plan.strata.row(i)) {
      EXPECT_GE(v, 0);
      sum += v;
    }
    EXPECT_NEAR(sum, 1, 1e-12);
  }
}

TEST(PlanSublayers, ExactUnderTheLinearModel) {
  const LinearMixing model(kCmy);
  const Layer layer = RandomLayer(16, 12, 11);
  const std::vector<double> target = layer.Targets(model);
  const SublayerPlan plan = PlanSublayers(target, layer.width, layer.height, model);
  EXPECT_EQ(plan.strata_count(), 3);
  EXPECT_EQ(plan.time_factor(), 3);
  EXPECT_EQ(plan.purges(), 2);
  ExpectThicknessesOnTheSimplex(plan);
  const std::vector<double> seen = StrataAppearance(plan, StrataColors(plan, model));
  for (std::size_t i = 0; i < seen.size(); ++i) EXPECT_NEAR(seen[i], target[i], 1e-12);
  EXPECT_LT(DeltaE(seen, target).second, 1e-6);
  // The strata are the corners of a triangle strictly smaller than the mixture simplex.
  std::array<SimplexPoint, 3> tri;
  for (int i = 0; i < 3; ++i) tri[i] = {plan.strata.row(i)[1], plan.strata.row(i)[2]};
  EXPECT_LT(TriangleArea(tri), 0.5);
}

// Weights say which pixels count: the strata enclose only the mixtures of those of weight > 0, so
// uncounted outliers no longer widen the triangle (and still get thicknesses on the simplex).
TEST(PlanSublayers, StrataEncloseOnlyThePixelsThatCount) {
  const LinearMixing model(kCmy);
  Layer layer = RandomLayer(16, 12, 5, 0.25, 0.45);  // mixtures near the centre
  std::vector<float> weight(layer.mixtures.size(), 1.0f);
  for (std::size_t p = 0; p < layer.mixtures.size(); p += 17) {
    layer.mixtures[p] = {0.9, 0.05, 0.05};  // far-off outliers that are not seen
    weight[p] = 0.0f;
  }
  const std::vector<double> target = layer.Targets(model);
  const SublayerPlan all = PlanSublayers(target, layer.width, layer.height, model);
  const SublayerPlan counted = PlanSublayers(target, layer.width, layer.height, model, weight);
  ExpectThicknessesOnTheSimplex(counted);
  auto area = [](const SublayerPlan& plan) {
    std::array<SimplexPoint, 3> tri;
    for (int i = 0; i < 3; ++i) tri[i] = {plan.strata.row(i)[1], plan.strata.row(i)[2]};
    return TriangleArea(tri);
  };
  ASSERT_EQ(all.strata_count(), 3);
  ASSERT_EQ(counted.strata_count(), 3);
  EXPECT_LT(area(counted), 0.5 * area(all));
  // The pixels that count are still reproduced exactly under the linear model.
  const std::vector<double> seen = StrataAppearance(counted, StrataColors(counted, model));
  for (std::size_t p = 0; p < weight.size(); ++p) {
    if (weight[p] == 0) continue;
    for (int c = 0; c < 3; ++c) EXPECT_NEAR(seen[3 * p + c], target[3 * p + c], 1e-9) << p;
  }
  // Uniform weights are the unweighted plan.
  const std::vector<float> ones(weight.size(), 1.0f);
  EXPECT_EQ(PlanSublayers(target, layer.width, layer.height, model, ones).thickness, all.thickness);
  EXPECT_THROW(PlanSublayers(target, layer.width, layer.height, model, std::vector<float>(3, 1.0f)),
               Error);
}

TEST(PlanSublayers, KubelkaMunkShowsTheErrorOfTheLinearAssumption) {
  const KubelkaMunk km(SublayerMaterials(DefaultMaterials()));
  const LinearMixing model(km);
  const Layer layer = RandomLayer(16, 12, 12);
  // Each world's targets are in its own gamut: linear colours of the mixtures, and their true
  // (Kubelka-Munk) colours.
  const std::vector<double> linear_target = layer.Targets(model);
  const std::vector<double> true_target = layer.Targets(km);
  const SublayerPlan linear_plan = PlanSublayers(linear_target, layer.width, layer.height, model);
  const SublayerPlan true_plan = PlanSublayers(true_target, layer.width, layer.height, model);
  ExpectThicknessesOnTheSimplex(true_plan);
  const double linear_error =
      DeltaE(StrataAppearance(linear_plan, StrataColors(linear_plan, model)), linear_target).first;
  const double true_error =
      DeltaE(StrataAppearance(true_plan, StrataColors(true_plan, km)), true_target).first;
  EXPECT_LT(linear_error, 1e-6);
  EXPECT_GT(true_error, 1.0);  // a visible colour shift
  EXPECT_GT(true_error, 1e4 * linear_error);
}

TEST(PlanSublayers, FlatAndTwoColourLayersNeedFewerStrata) {
  const LinearMixing model(kCmy);
  const std::array<double, 3> a = {0.2, 0.5, 0.3}, b = {0.6, 0.1, 0.3};
  const Layer flat = {4, 3, std::vector<std::array<double, 3>>(12, a)};
  const SublayerPlan one = PlanSublayers(flat.Targets(model), 4, 3, model);
  EXPECT_EQ(one.strata_count(), 1);
  EXPECT_EQ(one.purges(), 0);
  ExpectThicknessesOnTheSimplex(one);
  for (int i = 0; i < 3; ++i) EXPECT_NEAR(one.strata.row(0)[i], a[i], 1e-12);

  Layer two = {4, 3, {}};
  for (int p = 0; p < 12; ++p) {
    const double s = (p % 5) / 4.0;  // points on the segment a-b, ends included
    two.mixtures.push_back({a[0] + s * (b[0] - a[0]), a[1] + s * (b[1] - a[1]), 0.3});
  }
  const std::vector<double> target = two.Targets(model);
  const SublayerPlan plan = PlanSublayers(target, 4, 3, model);
  EXPECT_EQ(plan.strata_count(), 2);
  ExpectThicknessesOnTheSimplex(plan);
  const std::vector<double> seen = StrataAppearance(plan, StrataColors(plan, model));
  for (std::size_t i = 0; i < seen.size(); ++i) EXPECT_NEAR(seen[i], target[i], 1e-12);
}

TEST(PlanSublayers, OutOfGamutTargetsAreProjectedAndStillEnclosed) {
  const LinearMixing model(kCmy);
  std::vector<double> target;  // saturated RGB corners, far off the CMY triangle
  for (const color::Vec3<double> c :
       {color::Vec3<double>{1, 0, 0}, {0, 1, 0}, {0, 0, 1}, {1, 1, 1}, {0, 0, 0}, {0.5, 0.2, 0.9}})
    target.insert(target.end(), c.begin(), c.end());
  const SublayerPlan plan = PlanSublayers(target, 3, 2, model);
  ExpectThicknessesOnTheSimplex(plan);
  // The strata reproduce, under the linear model, each pixel's projected mixture exactly.
  const std::vector<double> seen = StrataAppearance(plan, StrataColors(plan, model));
  for (std::size_t p = 0; p < 6; ++p) {
    const auto c = model.Color(plan.linear_mixtures.row(p).data());
    for (int ch = 0; ch < 3; ++ch) EXPECT_NEAR(seen[3 * p + ch], c[ch], 1e-12);
  }
}

TEST(PlanSublayers, StrataArePrintedDarkestFirst) {
  const LinearMixing model(kCmy);
  const Layer layer = RandomLayer(8, 8, 13);
  const SublayerPlan plan = PlanSublayers(layer.Targets(model), 8, 8, model);
  double last = -1;
  for (std::size_t k = 0; k < plan.strata.rows(); ++k) {
    const auto c = model.Color(plan.strata.row(k).data());
    const double y = color::LinearToXyz(c)[1];
    EXPECT_GE(y, last);
    last = y;
  }
}

TEST(PlanSublayers, RejectsBadTargets) {
  const LinearMixing model(kCmy);
  EXPECT_THROW(PlanSublayers(std::vector<double>(9, 0.5), 2, 2, model), Error);
  EXPECT_THROW(PlanSublayers(std::vector<double>(), 0, 0, model), Error);
  std::vector<double> nan(12, 0.5);
  nan[4] = std::nan("");
  EXPECT_THROW(PlanSublayers(nan, 2, 2, model), Error);
}

TEST(PurgeSteps, FlushesTheChamberBelowTheResidual) {
  for (const auto& [xi, n] : {std::pair{0.6, 5}, {0.4, 8}, {0.8, 2}, {1.0, 3}}) {
    NozzleParams nozzle;
    nozzle.xi = xi;
    nozzle.delay = n;
    // Run the chamber recursion: the old mix's share after each step of the new command.
    double old_share = 1;
    int steps = 0;
    for (int t = 0; old_share >= 0.01; ++t, ++steps)
      if (t >= n) old_share *= 1 - xi;
    EXPECT_EQ(PurgeSteps(nozzle), steps) << xi << " " << n;
  }
}

}  // namespace
}  // namespace fusedep

namespace fusedep {
namespace {

// A plan over pure cyan, magenta and yellow strata (in that print order) with the given
// per-pixel thicknesses.
SublayerPlan PurePrimariesPlan(int width, int height,
                               const std::vector<std::array<double, 3>>& thickness) {
  SublayerPlan plan;
  plan.width = width;
  plan.height = height;
  plan.strata = Mixtures(3, 3);
  for (std::size_t i = 0; i < 3; ++i) plan.strata.row(i)[i] = 1;
  for (const auto& h : thickness) plan.thickness.insert(plan.thickness.end(), h.begin(), h.end());
  return plan;
}

TEST(StrataSuperposition, StacksTheStrataInPrintOrderOverTheSubstrate) {
  const Materials cmy = SublayerMaterials(DefaultMaterials());
  const KubelkaMunk km(cmy);
  const Superposition model(km, cmy.optics);
  const SublayerPlan plan = PurePrimariesPlan(2, 1, {{{0.5, 0, 0.5}}, {{1, 0, 0}}});
  const std::vector<double> seen = StrataSuperposition(plan, model, 0.2);
  const double c[3] = {1, 0, 0}, y[3] = {0, 0, 1};
  const LayerCoefficients layers[2] = {model.Coefficients(c), model.Coefficients(y)};
  const double x[2] = {0.1, 0.1};
  const color::Vec3<double> cyan_then_yellow = model.Stack(layers, x);
  const color::Vec3<double> cyan_alone = model.Bead(c, 0.2);
  for (int ch = 0; ch < 3; ++ch) {
    EXPECT_NEAR(seen[ch], cyan_then_yellow[ch], 1e-15);  // zero-thickness magenta changes nothing
    EXPECT_NEAR(seen[3 + ch], cyan_alone[ch], 1e-15);
  }
  // Unlike the linear model, the superposition depends on the order: yellow under cyan is
  // another colour than cyan under yellow.
  const LayerCoefficients swapped[2] = {layers[1], layers[0]};
  EXPECT_GT(color::DeltaE76(color::LinearToLab(model.Stack(swapped, x)),
                            color::LinearToLab(cyan_then_yellow)),
            5);
  EXPECT_THROW(StrataSuperposition(plan, model, 0), Error);
}

TEST(PlanSuperposedThicknesses, ReproducesWhatStacksOfItsStrataMake) {
  const Materials cmy = SublayerMaterials(DefaultMaterials());
  const KubelkaMunk km(cmy);
  const Superposition model(km, cmy.optics);
  const int width = 12, height = 10;
  const double layer = 0.2;
  const auto thickness = RandomMixtures(width * height, 7);
  // The targets: each pixel's stack, computed with the model's Stack directly.
  std::vector<double> targets;
  std::vector<LayerCoefficients> layers;
  for (int i = 0; i < 3; ++i) {
    double w[3] = {0, 0, 0};
    w[i] = 1;
    layers.push_back(model.Coefficients(w));
  }
  for (const auto& h : thickness) {
    const double x[3] = {h[0] * layer, h[1] * layer, h[2] * layer};
    const color::Vec3<double> c = model.Stack(layers, x);
    targets.insert(targets.end(), c.begin(), c.end());
  }
  // Start from other thicknesses; the planner must find stacks of these colours again.
  SublayerPlan plan = PurePrimariesPlan(
      width, height,
      std::vector<std::array<double, 3>>(thickness.size(), {{1.0 / 3, 1.0 / 3, 1.0 / 3}}));
  PlanSuperposedThicknesses(plan, targets, model, layer);
  ExpectThicknessesOnTheSimplex(plan);
  std::set<int> primaries;  // the strata are the same three, possibly reordered
  for (std::size_t k = 0; k < 3; ++k)
    for (int i = 0; i < 3; ++i)
      if (plan.strata.row(k)[i] == 1) primaries.insert(i);
  EXPECT_EQ(primaries.size(), 3u);
  const auto [mean, max] = DeltaE(StrataSuperposition(plan, model, layer), targets);
  EXPECT_LT(mean, 0.05);
  EXPECT_LT(max, 1.0);
}

TEST(PlanSuperposedThicknesses, ClipsAColourNoStackMakesToTheNearestOne) {
  // White is lighter than any stack of CMY over the (greyer) substrate: the planner returns the
  // stack nearest to it in CIELAB, at least as near as each single-stratum stack.
  const Materials cmy = SublayerMaterials(DefaultMaterials());
  const KubelkaMunk km(cmy);
  const Superposition model(km, cmy.optics);
  SublayerPlan plan = PurePrimariesPlan(1, 1, {{{1, 0, 0}}});
  const std::vector<double> white = {1, 1, 1};
  PlanSuperposedThicknesses(plan, white, model, 0.2);
  ExpectThicknessesOnTheSimplex(plan);
  const std::vector<double> seen = StrataSuperposition(plan, model, 0.2);
  const color::Vec3<double> lab =
      color::LinearToLab(color::Vec3<double>{seen[0], seen[1], seen[2]});
  const color::Vec3<double> target = color::LinearToLab(color::Vec3<double>{1, 1, 1});
  // Every single-stratum stack is a candidate: the answer is at least as near as each.
  for (int i = 0; i < 3; ++i) {
    double w[3] = {0, 0, 0};
    w[i] = 1;
    EXPECT_LE(color::DeltaE76(lab, target),
              color::DeltaE76(color::LinearToLab(model.Bead(w, 0.2)), target) + 1e-9);
  }
  EXPECT_THROW(PlanSuperposedThicknesses(plan, std::vector<double>{1, 1}, model, 0.2), Error);
}

}  // namespace
}  // namespace fusedep
