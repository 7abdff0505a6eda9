// The stratified baseline of Song et al. 2019 ("Colored fused filament fabrication", ACM TOG
// 38(5); the paper's section VI.D): a layer printed as a few strata of constant mixture whose
// per-pixel thicknesses make the colour, planned under a linear colour model over CMY.
//
// The method (docs/sublayer.md has the derivation and the gaps we filled):
//   1. Linear colour model: a mixture w of the primaries has the linear-sRGB colour
//      P w = sum_i w_i R_i, R_i the reflectance of pure primary i (LinearMixing).
//   2. Each target colour t (already mapped into the CMY gamut of the true model) becomes the
//      mixture the linear model says makes it: w(t) = argmin over the simplex of |P w - t|^2,
//      exact for a colour on the linear model's triangle, the nearest point of it otherwise.
//   3. The strata mixtures are the vertices of the smallest triangle (2-simplex) inside the
//      mixture simplex that contains every w(t) of the layer (MinimumEnclosingTriangle), or of a
//      segment or a point when the mixtures are collinear or all equal: K = 3, 2 or 1 strata.
//   4. Pixel p's stratum thicknesses, as fractions of the layer height, are the barycentric
//      coordinates of w(t_p) in that simplex: h_k(p) >= 0, sum_k h_k(p) = 1.
// Under the linear model the strata, seen together, average to sum_k h_k P s_k = P w(t): every
// colour on the model's triangle is reproduced exactly. The real appearance (StrataSuperposition)
// is the strata superposed: each a translucent layer of its mixture and thickness, seen through
// the ones above it, over the substrate (color/superposition.h). It differs from the linear
// model's picture because neither mixing nor stacking is linear: the colour shift the paper
// describes. PlanSuperposedThicknesses is a variant that keeps the strata and re-plans the
// thicknesses under the superposition model itself.
//
// The plan is not a command sequence: it does not fit Controller::Plan -> Simulate (its planner,
// control/sublayer_planner.h, returns a StratifiedPlan), and the
// nozzle's delay does not matter (each stratum has one mixture; the chamber is purged between
// strata). Its costs: K passes over the layer (print time x K) and K - 1 purges.
#pragma once
#include <array>
#include <span>
#include <vector>

#include "color/color_space.h"
#include "color/kubelka_munk.h"
#include "color/materials.h"
#include "color/mixture.h"
#include "color/superposition.h"
#include "print/nozzle.h"

namespace fusedep {

// The primaries the method prints with, in this order (Song et al. restrict it to CMY).
inline constexpr std::array<const char*, 3> kSublayerPrimaries = {"cyan", "magenta", "yellow"};

// The CMY subset (in kSublayerPrimaries order) of a materials file, e.g. of the default CMYKW
// one. Throws Error naming the file and what it lacks when any of the three is missing.
Materials SublayerMaterials(const Materials& all);

// Song et al.'s linear colour model over three primaries: colour(w) = P w in linear sRGB.
class LinearMixing {
 public:
  // From the primaries' linear-sRGB reflectances (columns of P).
  explicit LinearMixing(const std::array<color::Vec3<double>, 3>& primaries);
  // The primaries of a three-material Kubelka-Munk model: the colours of the pure materials
  // (which are their files' reflectances).
  explicit LinearMixing(const KubelkaMunk& km);

  color::Vec3<double> Color(const double* w) const;
  // The mixture on the simplex whose linear colour is nearest to `linear_rgb` in CIELAB
  // (minimum-DeltaE76 clipping, the rule GamutMap applies under Kubelka-Munk), by projected
  // Levenberg-Marquardt from three starts; exact for a colour on the triangle P w. Writes 3
  // values into w.
  void Invert(const color::Vec3<double>& linear_rgb, double* w) const;
  // The point of the triangle nearest to `linear_rgb` in linear sRGB (Euclidean least squares).
  void NearestInLinearRgb(const color::Vec3<double>& linear_rgb, double* w) const;
  // The central projection: v with P v = linear_rgb scaled to sum 1 (the barycentric
  // coordinates of the ray from black through the colour where it meets the triangle's plane),
  // projected onto the simplex; false when the ray misses the plane.
  bool CentralProjection(const color::Vec3<double>& linear_rgb, double* w) const;

 private:
  std::array<color::Vec3<double>, 3> p_;
};

// Path steps of flow a purge needs between strata: after a change of command, the nozzle
// (DESIGN.md eq. 2) shows nothing of it for n steps, then renews a fraction xi of the chamber a
// step, so the old mix falls below `residual` after n + ceil(ln residual / ln(1 - xi)) steps.
int PurgeSteps(const NozzleParams& nozzle, double residual = 0.01);

// A point of the mixture simplex of three materials in the plane coordinates (w_1, w_2); w_0 is
// 1 - w_1 - w_2.
using SimplexPoint = std::array<double, 2>;

// The smallest triangle found that contains `points` with its vertices in the mixture simplex
// (x >= 0, y >= 0, x + y <= 1). Approximate but always enclosing: the sides lie on supporting
// lines of the points' convex hull, chosen by a search over every triple of directions from the
// hull's edge normals, the simplex's side normals and a 2-degree grid, then refined by a local
// search on the three angles (sublayer.cpp; docs/sublayer.md states the accuracy). Needs a hull
// of positive area (three non-collinear points). `hull_vertices`, when not null, receives the
// hull's vertex count.
std::array<SimplexPoint, 3> MinimumEnclosingTriangle(std::span<const SimplexPoint> points,
                                                     int* hull_vertices = nullptr);

// The convex hull of points (counter-clockwise, no collinear vertices; Andrew's monotone chain).
std::vector<SimplexPoint> ConvexHull(std::span<const SimplexPoint> points);

// A stratified plan for one layer of width x height pixels.
struct SublayerPlan {
  int width = 0, height = 0;
  Mixtures strata;                // K x 3 (kSublayerPrimaries order), printed first to last
  std::vector<double> thickness;  // raster order, pixels x K: fractions of the layer height
  Mixtures linear_mixtures;       // raster order, pixels x 3: w(t) of each target (step 2)
  int hull_vertices = 0;          // of the mixtures' convex hull (0 when K < 3)

  int strata_count() const { return static_cast<int>(strata.rows()); }
  std::size_t pixels() const { return static_cast<std::size_t>(width) * height; }
  // Print time relative to one pass over the layer, and the purges between strata.
  int time_factor() const { return strata_count(); }
  int purges() const { return strata_count() - 1; }
};

// Plans a layer from its target colours (raster order, width x height x 3, linear sRGB) under
// the linear model. `weight` (raster order, one per pixel, or empty: every pixel counts) says
// which pixels count: the strata enclose the mixtures of those of weight > 0 only, and the others
// get the nearest thicknesses the strata allow. Throws Error for an empty or mis-sized target or
// weights, or non-finite values.
SublayerPlan PlanSublayers(std::span<const double> target_linear, int width, int height,
                           const LinearMixing& model, std::span<const float> weight = {});

// The linear-sRGB colour of each stratum under the true model (Kubelka-Munk of its mixture) or
// under the linear one: K x 3.
std::vector<double> StrataColors(const SublayerPlan& plan, const KubelkaMunk& km);
std::vector<double> StrataColors(const SublayerPlan& plan, const LinearMixing& model);

// What the plan looks like under the linear model: per pixel sum_k h_k(p) colour_k, raster
// order, pixels x 3, linear sRGB. `strata_colors` is K x 3 (StrataColors).
std::vector<double> StrataAppearance(const SublayerPlan& plan,
                                     std::span<const double> strata_colors);

// What the plan looks like superposed (color/superposition.h): pixel p shows its stack, the first
// stratum printed on the substrate, stratum k h_k(p) x layer_height_mm thick. Raster order,
// pixels x 3, linear sRGB. `model` is over the plan's three materials.
std::vector<double> StrataSuperposition(const SublayerPlan& plan, const Superposition& model,
                                        double layer_height_mm);

// The variant planned under the superposition model: keeps plan.strata (their mixtures), puts
// them in the print order whose stacks fit the targets best, and replaces every pixel's
// thicknesses by the point h of the K-simplex whose stack is nearest to its target (linear sRGB,
// raster order, pixels x 3) in CIELAB: the nearest node of a grid over the simplex, refined by
// projected Levenberg-Marquardt. Minimum-DeltaE76 clipping, as GamutMap does for mixtures.
void PlanSuperposedThicknesses(SublayerPlan& plan, std::span<const double> target_linear,
                               const Superposition& model, double layer_height_mm);

// The distinct colours of a raster (pixels x 3): `order` lists the pixels sorted by colour, and
// `first[u]` is the index into `order` where distinct colour u begins (its pixels run to
// first[u + 1], or to the end). Lets a per-colour solve run once per colour.
struct DistinctColors {
  std::vector<std::size_t> order, first;
  explicit DistinctColors(std::span<const double> rgb);
  std::size_t size() const { return first.size(); }
  std::size_t end(std::size_t u) const {
    return u + 1 < first.size() ? first[u + 1] : order.size();
  }
};

}  // namespace fusedep
