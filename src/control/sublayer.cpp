// The stratified baseline of Song et al. 2019: linear colour model, minimum enclosing triangle in
// mixture space, barycentric thicknesses, and the appearance of the strata.
#include "control/sublayer.h"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <numbers>
#include <numeric>
#include <string>

#include "color/gamut.h"
#include "util/error.h"

namespace fusedep {

namespace {

constexpr double kPi = std::numbers::pi;
// Grid of side directions added to the hull's own in the triangle search (degrees apart).
constexpr int kGridDirections = 180;
// At most this many hull edge directions join the search (a subsample beyond it); the local
// refinement recovers what the subsample misses.
constexpr int kMaxHullDirections = 240;
// A triangle vertex may lie this far outside the mixture simplex (then clamped onto it).
constexpr double kSimplexSlack = 1e-12;
// Hulls of less area than this (the simplex has 0.5) count as collinear: two strata.
constexpr double kDegenerateArea = 1e-12;
// Levenberg-Marquardt iterations per start of the linear model's inverse.
constexpr int kInvertIterations = 40;
// Nodes per side of the coarse grid that seeds the interior search (and a quarter of the
// samples per edge).
constexpr int kInvertGrid = 12;

using Point = SimplexPoint;

double Cross(const Point& o, const Point& a, const Point& b) {
  return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]);
}

double Dot(const color::Vec3<double>& a, const color::Vec3<double>& b) {
  return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}

color::Vec3<double> Sub(const color::Vec3<double>& a, const color::Vec3<double>& b) {
  return {a[0] - b[0], a[1] - b[1], a[2] - b[2]};
}

bool InSimplex(const Point& p) {
  return p[0] >= -kSimplexSlack && p[1] >= -kSimplexSlack && p[0] + p[1] <= 1 + kSimplexSlack;
}

// Supporting-line geometry over a convex hull: the line with outward normal at angle theta is
// {x : n(theta) . x = Support(theta)}, and every point lies on its inner side.
class Supports {
 public:
  explicit Supports(const std::vector<Point>& hull) : hull_(hull) {}

  double Support(double theta) const {
    const double c = std::cos(theta), s = std::sin(theta);
    double h = -std::numeric_limits<double>::infinity();
    for (const Point& v : hull_) h = std::max(h, c * v[0] + s * v[1]);
    return h;
  }

  // The vertex where the supporting lines (cos, sin, support) i and j meet; false when they are
  // parallel or the vertex leaves the simplex.
  static bool Vertex(double ci, double si, double hi, double cj, double sj, double hj, Point* v) {
    const double det = ci * sj - si * cj;  // sin(theta_j - theta_i)
    if (std::abs(det) < 1e-15) return false;
    *v = {(hi * sj - hj * si) / det, (ci * hj - cj * hi) / det};
    return InSimplex(*v);
  }

  // The triangle bounded by the supporting lines at angles a < b < c (each gap below pi, so
  // the normals positively span the plane and the triangle is bounded); its area, or +infinity
  // when a vertex leaves the simplex.
  static double Area(const double c[3], const double s[3], const double h[3],
                     std::array<Point, 3>* out) {
    std::array<Point, 3> v;
    for (int i = 0; i < 3; ++i) {
      const int j = (i + 1) % 3;
      if (!Vertex(c[i], s[i], h[i], c[j], s[j], h[j], &v[i]))
        return std::numeric_limits<double>::infinity();
    }
    if (out) *out = v;
    return 0.5 * std::abs(Cross(v[0], v[1], v[2]));
  }

  // Area for angles in any order, after checking that they bound a triangle.
  double Evaluate(std::array<double, 3> theta, std::array<Point, 3>* out = nullptr) const {
    for (double& t : theta) t = std::fmod(std::fmod(t, 2 * kPi) + 2 * kPi, 2 * kPi);
    std::sort(theta.begin(), theta.end());
    if (theta[1] - theta[0] >= kPi || theta[2] - theta[1] >= kPi || theta[2] - theta[0] <= kPi)
      return std::numeric_limits<double>::infinity();
    double c[3], s[3], h[3];
    for (int i = 0; i < 3; ++i) {
      c[i] = std::cos(theta[i]);
      s[i] = std::sin(theta[i]);
      h[i] = Support(theta[i]);
    }
    return Area(c, s, h, out);
  }

 private:
  const std::vector<Point>& hull_;
};

}  // namespace

Materials SublayerMaterials(const Materials& all) {
  std::vector<std::string> names(kSublayerPrimaries.begin(), kSublayerPrimaries.end());
  std::vector<std::string> missing;
  for (const std::string& n : names)
    if (all.IndexOf(n) < 0) missing.push_back(n);
  if (!missing.empty())
    throw Error(fmt::format(
        "{}: the sublayer controller prints with cyan, magenta and yellow only (Song et al. "
        "2019 restrict their method to CMY), but this materials file has no {} (it has {}); "
        "give a file with materials named cyan, magenta and yellow",
        all.source, fmt::join(missing, ", "), fmt::join(all.Names(), ", ")));
  return SubsetMaterials(all, names);
}

LinearMixing::LinearMixing(const std::array<color::Vec3<double>, 3>& primaries) : p_(primaries) {}

LinearMixing::LinearMixing(const KubelkaMunk& km) {
  if (km.materials() != 3)
    throw Error(
        fmt::format("the linear colour model takes three primaries, not {}", km.materials()));
  for (int i = 0; i < 3; ++i) {
    double pure[3] = {0, 0, 0};
    pure[i] = 1;
    p_[i] = km.Reflectance(pure);
  }
}

int PurgeSteps(const NozzleParams& nozzle, double residual) {
  if (!(residual > 0 && residual < 1))
    throw Error(fmt::format("purge residual {} is not in (0, 1)", residual));
  const double renewals =
      nozzle.xi >= 1 ? 1.0 : std::ceil(std::log(residual) / std::log(1 - nozzle.xi));
  return nozzle.delay + static_cast<int>(renewals);
}

color::Vec3<double> LinearMixing::Color(const double* w) const {
  color::Vec3<double> c{};
  for (int i = 0; i < 3; ++i)
    for (int ch = 0; ch < 3; ++ch) c[ch] += w[i] * p_[i][ch];
  return c;
}

void LinearMixing::NearestInLinearRgb(const color::Vec3<double>& t, double* w) const {
  // The problem is convex: the unconstrained optimum on the plane of the triangle when it lies
  // inside, else the best point of the three edges (which include the vertices).
  const color::Vec3<double> d1 = Sub(p_[1], p_[0]), d2 = Sub(p_[2], p_[0]), r = Sub(t, p_[0]);
  const double a11 = Dot(d1, d1), a12 = Dot(d1, d2), a22 = Dot(d2, d2);
  const double det = a11 * a22 - a12 * a12;
  if (det > 1e-18 * a11 * a22) {
    const double b1 = Dot(d1, r), b2 = Dot(d2, r);
    const double a = (a22 * b1 - a12 * b2) / det, b = (a11 * b2 - a12 * b1) / det;
    if (a >= 0 && b >= 0 && a + b <= 1) {
      w[0] = 1 - a - b;
      w[1] = a;
      w[2] = b;
      return;
    }
  }
  double best = std::numeric_limits<double>::infinity();
  for (int i = 0; i < 3; ++i) {
    const int j = (i + 1) % 3;
    const color::Vec3<double> e = Sub(p_[j], p_[i]), q = Sub(t, p_[i]);
    const double len = Dot(e, e);
    const double s = len > 0 ? std::clamp(Dot(q, e) / len, 0.0, 1.0) : 0.0;
    const color::Vec3<double> miss = {q[0] - s * e[0], q[1] - s * e[1], q[2] - s * e[2]};
    const double err = Dot(miss, miss);
    if (err < best) {
      best = err;
      w[0] = w[1] = w[2] = 0;
      w[i] = 1 - s;
      w[j] = s;
    }
  }
}

bool LinearMixing::CentralProjection(const color::Vec3<double>& t, double* w) const {
  // Solve P v = t (Cramer's rule), then scale v onto the plane sum = 1.
  const auto& c0 = p_[0];
  const auto& c1 = p_[1];
  const auto& c2 = p_[2];
  auto det3 = [](const color::Vec3<double>& a, const color::Vec3<double>& b,
                 const color::Vec3<double>& c) {
    return a[0] * (b[1] * c[2] - b[2] * c[1]) - b[0] * (a[1] * c[2] - a[2] * c[1]) +
           c[0] * (a[1] * b[2] - a[2] * b[1]);
  };
  const double d = det3(c0, c1, c2);
  if (std::abs(d) < 1e-15) return false;
  double v[3] = {det3(t, c1, c2) / d, det3(c0, t, c2) / d, det3(c0, c1, t) / d};
  const double sum = v[0] + v[1] + v[2];
  if (!(sum > 1e-12)) return false;
  for (int i = 0; i < 3; ++i) w[i] = v[i] / sum;
  if (w[0] < 0 || w[1] < 0 || w[2] < 0) ProjectToSimplex(w, 3);
  return true;
}

namespace {

// LinearMixing::Invert's search of the edge from vertex i to vertex (i + 1) % 3: a dense sample
// refined by golden-section search; offers the best sample and the search's end point.
template <class Energy, class Offer>
void SearchEdge(int i, const Energy& energy, const Offer& offer) {
  constexpr double kGolden = 0.6180339887498949;  // (sqrt 5 - 1) / 2
  const int j = (i + 1) % 3;
  auto at = [&](double s, double* m) {
    m[0] = m[1] = m[2] = 0;
    m[i] = 1 - s;
    m[j] = s;
  };
  double m[3], best_s = 0, best_e = std::numeric_limits<double>::infinity();
  for (int k = 0; k <= kInvertGrid * 4; ++k) {
    const double s = static_cast<double>(k) / (kInvertGrid * 4);
    at(s, m);
    const double e = energy(m);
    if (e < best_e) best_e = e, best_s = s;
  }
  double lo = std::max(0.0, best_s - 1.0 / (kInvertGrid * 4));
  double hi = std::min(1.0, best_s + 1.0 / (kInvertGrid * 4));
  double x1 = hi - kGolden * (hi - lo), x2 = lo + kGolden * (hi - lo);
  at(x1, m);
  double f1 = energy(m);
  at(x2, m);
  double f2 = energy(m);
  for (int it = 0; it < 60 && hi - lo > 1e-13; ++it) {
    if (f1 < f2) {
      hi = x2, x2 = x1, f2 = f1, x1 = hi - kGolden * (hi - lo);
      at(x1, m);
      f1 = energy(m);
    } else {
      lo = x1, x1 = x2, f1 = f2, x2 = lo + kGolden * (hi - lo);
      at(x2, m);
      f2 = energy(m);
    }
  }
  at(best_s, m);
  offer(m);
  at(0.5 * (lo + hi), m);
  offer(m);
}

}  // namespace

void LinearMixing::Invert(const color::Vec3<double>& t, double* w) const {
  // Minimum-DeltaE76 clipping under the linear model, as GamutMap does under Kubelka-Munk:
  // minimise E(w) = |Lab(P w) - Lab(t)|^2 over the simplex. The minimum lies inside the
  // triangle or on an edge, so both are searched: Levenberg-Marquardt on (a, b) = (w_1, w_2)
  // without constraints from the central projection of t (exact when t lies on the triangle)
  // and from the best node of a coarse grid, kept only if it ends inside; and on each edge a
  // dense sample refined by golden-section search. The best of these wins.
  const color::Vec3<double> target = color::LinearToLab(t);
  auto energy = [&](const double* m) {
    const color::Vec3<double> lab = color::LinearToLab(Color(m));
    const double e0 = lab[0] - target[0], e1 = lab[1] - target[1], e2 = lab[2] - target[2];
    return e0 * e0 + e1 * e1 + e2 * e2;
  };
  double best = std::numeric_limits<double>::infinity();
  auto offer = [&](const double* m) {
    const double e = energy(m);
    if (e < best) {
      best = e;
      std::copy(m, m + 3, w);
    }
  };

  // Interior.
  double grid_best = std::numeric_limits<double>::infinity();
  double grid_start[3] = {1.0 / 3, 1.0 / 3, 1.0 / 3};
  for (int i = 0; i <= kInvertGrid; ++i)
    for (int j = 0; i + j <= kInvertGrid; ++j) {
      const double m[3] = {static_cast<double>(kInvertGrid - i - j) / kInvertGrid,
                           static_cast<double>(i) / kInvertGrid,
                           static_cast<double>(j) / kInvertGrid};
      const double e = energy(m);
      if (e < grid_best) {
        grid_best = e;
        std::copy(m, m + 3, grid_start);
      }
    }
  double central[3];
  const color::Vec3<double> d1 = Sub(p_[1], p_[0]), d2 = Sub(p_[2], p_[0]);
  for (const double* start : {CentralProjection(t, central) ? central : grid_start, grid_start}) {
    double m[3] = {start[0], start[1], start[2]};
    double e = energy(m), mu = 1e-3;
    for (int it = 0; it < kInvertIterations && e > 1e-28; ++it) {
      const color::Vec3<double> rgb = Color(m);
      const color::Vec3<double> lab = color::LinearToLab(rgb);
      const auto jl = color::LinearToLabJacobian(rgb);
      double a11 = 0, a12 = 0, a22 = 0, g1 = 0, g2 = 0;
      for (int c = 0; c < 3; ++c) {
        const double ja = jl[c][0] * d1[0] + jl[c][1] * d1[1] + jl[c][2] * d1[2];
        const double jb = jl[c][0] * d2[0] + jl[c][1] * d2[1] + jl[c][2] * d2[2];
        const double r = lab[c] - target[c];
        a11 += ja * ja;
        a12 += ja * jb;
        a22 += jb * jb;
        g1 += ja * r;
        g2 += jb * r;
      }
      bool accepted = false;
      for (int tries = 0; tries < 10; ++tries, mu *= 10) {
        const double b11 = a11 * (1 + mu), b22 = a22 * (1 + mu);
        const double det = b11 * b22 - a12 * a12;
        if (!(det > 0)) continue;
        const double da = -(b22 * g1 - a12 * g2) / det, db = -(b11 * g2 - a12 * g1) / det;
        const double trial[3] = {m[0] - da - db, m[1] + da, m[2] + db};
        // Colours of mixtures off the simplex can leave the cube's positive octant.
        const color::Vec3<double> c = Color(trial);
        if (c[0] < 0 || c[1] < 0 || c[2] < 0) continue;
        const double et = energy(trial);
        if (et < e) {
          const double gain = e - et;
          std::copy(trial, trial + 3, m);
          e = et;
          mu = std::max(mu * 0.1, 1e-12);
          accepted = gain > 1e-15 * (1 + e);
          break;
        }
      }
      if (!accepted) break;
    }
    if (m[0] >= 0 && m[1] >= 0 && m[2] >= 0) offer(m);
  }

  // Edges (vertices included).
  for (int i = 0; i < 3; ++i) SearchEdge(i, energy, offer);
}

std::vector<Point> ConvexHull(std::span<const Point> points) {
  std::vector<Point> p(points.begin(), points.end());
  std::sort(p.begin(), p.end());
  p.erase(std::unique(p.begin(), p.end()), p.end());
  if (p.size() < 3) return p;
  std::vector<Point> hull(2 * p.size());
  std::size_t k = 0;
  for (const Point& q : p) {  // lower hull
    while (k >= 2 && Cross(hull[k - 2], hull[k - 1], q) <= 0) --k;
    hull[k++] = q;
  }
  for (std::size_t i = p.size() - 1, lower = k + 1; i-- > 0;) {  // upper hull
    while (k >= lower && Cross(hull[k - 2], hull[k - 1], p[i]) <= 0) --k;
    hull[k++] = p[i];
  }
  hull.resize(k - 1);  // the last point is the first
  return hull;
}

std::array<Point, 3> MinimumEnclosingTriangle(std::span<const Point> points, int* hull_vertices) {
  const std::vector<Point> hull = ConvexHull(points);
  if (hull_vertices) *hull_vertices = static_cast<int>(hull.size());
  double area = 0;
  for (std::size_t i = 2; i < hull.size(); ++i) area += 0.5 * Cross(hull[0], hull[i - 1], hull[i]);
  if (hull.size() < 3 || area <= 0)
    throw Error("minimum enclosing triangle: the points are collinear (no hull of positive area)");
  const Supports supports(hull);

  // Candidate side directions (outward normals): every hull edge's (each is the flush side of
  // some locally smallest triangle), the simplex's three sides (so the triangle with sides
  // parallel to the simplex's, which always fits inside it, is a candidate) and a grid.
  std::vector<double> theta;
  const std::size_t step = (hull.size() + kMaxHullDirections - 1) / kMaxHullDirections;
  for (std::size_t i = 0; i < hull.size(); i += step) {
    const Point& a = hull[i];
    const Point& b = hull[(i + 1) % hull.size()];
    theta.push_back(std::atan2(-(b[0] - a[0]), b[1] - a[1]));  // (dy, -dx): outward for CCW
  }
  for (double t : {kPi, -kPi / 2, kPi / 4}) theta.push_back(t);  // x >= 0, y >= 0, x + y <= 1
  for (int k = 0; k < kGridDirections; ++k) theta.push_back(2 * kPi * k / kGridDirections);
  for (double& t : theta) t = std::fmod(t + 2 * kPi, 2 * kPi);
  std::sort(theta.begin(), theta.end());
  theta.erase(
      std::unique(theta.begin(), theta.end(), [](double a, double b) { return b - a < 1e-12; }),
      theta.end());
  const std::size_t n = theta.size();
  std::vector<double> cs(n), sn(n), support(n);
  for (std::size_t i = 0; i < n; ++i) {
    cs[i] = std::cos(theta[i]);
    sn[i] = std::sin(theta[i]);
    support[i] = supports.Support(theta[i]);
  }

  double best = std::numeric_limits<double>::infinity();
  std::array<double, 3> best_theta{};
  for (std::size_t i = 0; i < n; ++i) {
    for (std::size_t j = i + 1; j < n && theta[j] - theta[i] < kPi; ++j) {
      Point vij;  // shared by every k: a pair whose vertex leaves the simplex is skipped
      if (!Supports::Vertex(cs[i], sn[i], support[i], cs[j], sn[j], support[j], &vij)) continue;
      for (std::size_t k = j + 1; k < n && theta[k] - theta[j] < kPi; ++k) {
        if (theta[k] - theta[i] <= kPi) continue;
        Point vjk, vki;
        if (!Supports::Vertex(cs[j], sn[j], support[j], cs[k], sn[k], support[k], &vjk) ||
            !Supports::Vertex(cs[k], sn[k], support[k], cs[i], sn[i], support[i], &vki))
          continue;
        const double a = 0.5 * std::abs(Cross(vij, vjk, vki));
        if (a < best) {
          best = a;
          best_theta = {theta[i], theta[j], theta[k]};
        }
      }
    }
  }
  // The simplex-parallel triangle is always feasible, so `best` is finite here.

  // Local refinement: move one angle at a time while the area falls, halving the step.
  for (double delta = 2 * kPi / kGridDirections; delta > 1e-10;) {
    bool improved = false;
    for (int i = 0; i < 3; ++i) {
      for (double sign : {-1.0, 1.0}) {
        std::array<double, 3> trial = best_theta;
        trial[i] += sign * delta;
        const double a = supports.Evaluate(trial);
        if (a < best * (1 - 1e-15)) {
          best = a;
          best_theta = trial;
          improved = true;
        }
      }
    }
    if (!improved) delta /= 2;
  }
  std::array<Point, 3> v;
  if (!std::isfinite(supports.Evaluate(best_theta, &v)))  // cannot happen: best is feasible
    throw Error("minimum enclosing triangle: no feasible triangle found (internal error)");
  for (Point& p : v) {  // onto the simplex (moves a vertex by at most kSimplexSlack)
    p[0] = std::max(p[0], 0.0);
    p[1] = std::max(p[1], 0.0);
    const double sum = p[0] + p[1];
    if (sum > 1) {
      p[0] /= sum;
      p[1] /= sum;
    }
  }
  return v;
}

DistinctColors::DistinctColors(std::span<const double> rgb) : order(rgb.size() / 3) {
  using Rgb = std::array<double, 3>;
  std::iota(order.begin(), order.end(), 0);
  auto colour = [&](std::size_t p) { return Rgb{rgb[3 * p], rgb[3 * p + 1], rgb[3 * p + 2]}; };
  std::sort(order.begin(), order.end(),
            [&](std::size_t x, std::size_t y) { return colour(x) < colour(y); });
  for (std::size_t i = 0; i < order.size(); ++i)
    if (i == 0 || colour(order[i]) != colour(order[i - 1])) first.push_back(i);
}

namespace {

// Step 2: the mixtures the linear model says make each target (into plan.linear_mixtures), solved
// once per distinct colour (in parallel; each solve is independent, so the result does not depend
// on threads); returns each pixel's mixture as a point of the simplex plane.
std::vector<Point> SolveLinearMixtures(std::span<const double> target_linear,
                                       const LinearMixing& model, SublayerPlan& plan) {
  const std::size_t pixels = plan.pixels();
  const DistinctColors distinct(target_linear);
  Mixtures solved(distinct.size(), 3);
  const auto colours = static_cast<std::int64_t>(distinct.size());
#pragma omp parallel for schedule(dynamic, 64)
  for (std::int64_t u = 0; u < colours; ++u) {
    const double* c =
        target_linear.data() + 3 * distinct.order[distinct.first[static_cast<std::size_t>(u)]];
    model.Invert({c[0], c[1], c[2]}, solved.row(static_cast<std::size_t>(u)).data());
  }
  plan.linear_mixtures = Mixtures(pixels, 3);
  std::vector<Point> points(pixels);
  for (std::size_t u = 0; u < distinct.size(); ++u) {
    const auto w = solved.row(u);
    for (std::size_t i = distinct.first[u]; i < distinct.end(u); ++i) {
      const std::size_t p = distinct.order[i];
      std::copy(w.begin(), w.end(), plan.linear_mixtures.row(p).begin());
      points[p] = {w[1], w[2]};
    }
  }
  return points;
}

// Step 3: the smallest simplex containing the points: a triangle, or a segment or a point.
std::vector<Point> EnclosingSimplex(const std::vector<Point>& points, int& hull_vertices) {
  const std::vector<Point> hull = ConvexHull(points);
  double hull_area = 0;
  for (std::size_t i = 2; i < hull.size(); ++i)
    hull_area += 0.5 * Cross(hull[0], hull[i - 1], hull[i]);
  if (hull.size() >= 3 && hull_area > kDegenerateArea) {
    const auto tri = MinimumEnclosingTriangle(points, &hull_vertices);
    return {tri.begin(), tri.end()};
  }
  if (hull.size() < 2) return {hull[0]};
  std::size_t a = 0, b = 1;  // collinear: the hull's two farthest points
  double far = -1;
  for (std::size_t i = 0; i < hull.size(); ++i)
    for (std::size_t j = i + 1; j < hull.size(); ++j) {
      const double d = std::hypot(hull[i][0] - hull[j][0], hull[i][1] - hull[j][1]);
      if (d > far) {
        far = d;
        a = i;
        b = j;
      }
    }
  return {hull[a], hull[b]};
}

// Step 4: the barycentric coordinates of q in the simplex of `vertices` (K values into h),
// clamped at round-off (or, for a point outside, onto the simplex) and renormalised.
void Barycentric(const std::vector<Point>& vertices, const Point& q, double* h) {
  const std::size_t k = vertices.size();
  if (k == 1) {
    h[0] = 1;
  } else if (k == 2) {
    const Point& a = vertices[0];
    const Point& b = vertices[1];
    const double dx = b[0] - a[0], dy = b[1] - a[1];
    const double s =
        std::clamp(((q[0] - a[0]) * dx + (q[1] - a[1]) * dy) / (dx * dx + dy * dy), 0.0, 1.0);
    h[0] = 1 - s;
    h[1] = s;
  } else {
    const Point &a = vertices[0], &b = vertices[1], &c = vertices[2];
    const double d = Cross(a, b, c);
    h[1] = Cross(a, q, c) / d;
    h[2] = Cross(a, b, q) / d;
    h[0] = 1 - h[1] - h[2];
    double sum = 0;
    for (std::size_t i = 0; i < 3; ++i) sum += (h[i] = std::max(h[i], 0.0));
    for (std::size_t i = 0; i < 3; ++i) h[i] /= sum;
  }
}

// The strata mixtures, printed darkest first (by the linear model's luminance): the linear model
// does not depend on the order; the superposition model does (docs/sublayer.md). Fills
// plan.strata and reorders plan.thickness to match.
void OrderStrata(const std::vector<Point>& vertices, const LinearMixing& model,
                 SublayerPlan& plan) {
  const std::size_t k = vertices.size();
  std::vector<std::array<double, 3>> mix(k);
  for (std::size_t i = 0; i < k; ++i)
    mix[i] = {1 - vertices[i][0] - vertices[i][1], vertices[i][0], vertices[i][1]};
  auto luminance = [&](const std::array<double, 3>& w) {
    const color::Vec3<double> c = model.Color(w.data());
    return color::kLinearSrgbToXyz[1][0] * c[0] + color::kLinearSrgbToXyz[1][1] * c[1] +
           color::kLinearSrgbToXyz[1][2] * c[2];
  };
  std::vector<std::size_t> print_order(k);
  std::iota(print_order.begin(), print_order.end(), 0);
  std::stable_sort(print_order.begin(), print_order.end(), [&](std::size_t x, std::size_t y) {
    return luminance(mix[x]) < luminance(mix[y]);
  });
  plan.strata = Mixtures(k, 3);
  for (std::size_t i = 0; i < k; ++i)
    for (int m = 0; m < 3; ++m) plan.strata.row(i)[m] = std::max(mix[print_order[i]][m], 0.0);
  std::vector<double> reordered(plan.thickness.size());
  for (std::size_t p = 0; p < plan.pixels(); ++p)
    for (std::size_t i = 0; i < k; ++i)
      reordered[p * k + i] = plan.thickness[p * k + print_order[i]];
  plan.thickness = std::move(reordered);
}

}  // namespace

SublayerPlan PlanSublayers(std::span<const double> target_linear, int width, int height,
                           const LinearMixing& model, std::span<const float> weight) {
  if (width <= 0 || height <= 0)
    throw Error(fmt::format("sublayer plan: empty layer ({} x {} px)", width, height));
  SublayerPlan plan;
  plan.width = width;
  plan.height = height;
  const std::size_t pixels = plan.pixels();
  if (target_linear.size() != pixels * 3)
    throw Error(fmt::format("sublayer plan: {} target values for {} x {} px (need {})",
                            target_linear.size(), width, height, pixels * 3));
  for (std::size_t i = 0; i < target_linear.size(); ++i)
    if (!std::isfinite(target_linear[i]))
      throw Error(fmt::format("sublayer plan: non-finite target colour at pixel {}", i / 3));
  if (!weight.empty() && weight.size() != pixels)
    throw Error(fmt::format("sublayer plan: {} weights for {} px", weight.size(), pixels));

  const std::vector<Point> points = SolveLinearMixtures(target_linear, model, plan);
  // The strata enclose the mixtures of the pixels that count (all of them when none does).
  std::vector<Point> counted;
  for (std::size_t p = 0; p < weight.size(); ++p)
    if (weight[p] > 0.0f) counted.push_back(points[p]);
  const bool all = weight.empty() || counted.empty() || counted.size() == pixels;
  const std::vector<Point> vertices = EnclosingSimplex(all ? points : counted, plan.hull_vertices);
  const std::size_t k = vertices.size();
  plan.thickness.assign(pixels * k, 0.0);
  for (std::size_t p = 0; p < pixels; ++p)
    Barycentric(vertices, points[p], plan.thickness.data() + p * k);
  OrderStrata(vertices, model, plan);
  return plan;
}

std::vector<double> StrataColors(const SublayerPlan& plan, const KubelkaMunk& km) {
  if (km.materials() != 3)
    throw Error(fmt::format("sublayer strata: a {}-material model for CMY strata", km.materials()));
  std::vector<double> out(plan.strata.rows() * 3);
  for (std::size_t k = 0; k < plan.strata.rows(); ++k) {
    const color::Vec3<double> c = km.Reflectance(plan.strata.row(k).data());
    std::copy(c.begin(), c.end(), out.begin() + 3 * k);
  }
  return out;
}

std::vector<double> StrataColors(const SublayerPlan& plan, const LinearMixing& model) {
  std::vector<double> out(plan.strata.rows() * 3);
  for (std::size_t k = 0; k < plan.strata.rows(); ++k) {
    const color::Vec3<double> c = model.Color(plan.strata.row(k).data());
    std::copy(c.begin(), c.end(), out.begin() + 3 * k);
  }
  return out;
}

std::vector<double> StrataAppearance(const SublayerPlan& plan,
                                     std::span<const double> strata_colors) {
  const std::size_t k = plan.strata.rows();
  if (strata_colors.size() != k * 3)
    throw Error(fmt::format("sublayer appearance: {} colour values for {} strata",
                            strata_colors.size(), k));
  std::vector<double> out(plan.pixels() * 3, 0.0);
  for (std::size_t p = 0; p < plan.pixels(); ++p)
    for (std::size_t i = 0; i < k; ++i)
      for (int c = 0; c < 3; ++c)
        out[3 * p + c] += plan.thickness[p * k + i] * strata_colors[3 * i + c];
  return out;
}

}  // namespace fusedep
