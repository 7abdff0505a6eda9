// Fitting the materials to measured swatches: two-constant Kubelka-Munk (an absorption K and a
// scattering S per material and linear-sRGB channel, color/kubelka_munk.h) by robust least
// squares in CIEDE2000 (Ceres), with k-fold cross-validation against the unfitted start.
//
// Model. A swatch of fractions w has, per channel, R = KM(sum_i w_i K_i / sum_i w_i S_i); its
// predicted colour is CIELAB of that linear-sRGB reflectance (D65). The error of a swatch is
// r = color::DeltaE2000(predicted, measured), and the fit minimises sum_j rho(r_j^2) (Ceres'
// robust loss rho: soft-L1 by default, so a mismeasured swatch pulls like |r| rather than r^2).
// Each swatch gives Ceres three residuals, the Lab difference rescaled to length r: the same
// objective, but a Jacobian of full rank near a perfect match (r alone is a cone there, on which
// Gauss-Newton crawls: 400 iterations against 20 on the synthetic chart of the tests).
//
// Parameters. Per material i and channel c: log a_ic, a_ic = K_ic / S_ic the ratio of the pure
// material (which sets its own colour), and log S_ic. Scaling every K and S of one channel by the
// same factor changes no mixture, so the scale is fixed by holding one reference material's S
// at its start value (the material of highest mean start reflectance among those that appear
// mixed with another; usually the white); the others' S are relative to it. Bounds keep the
// result loadable: a_ic up to that of reflectance kMinReflectance, S_ic in [kMinScattering,
// kMaxScattering]. Materials in no swatch (or in no column of the file) keep their start values.
// Derivatives: central differences (Ceres' numeric differentiation) of the DeltaE2000 residual.
#pragma once
#include <cstdint>
#include <nlohmann/json_fwd.hpp>
#include <string>
#include <vector>

#include "calib/swatches_csv.h"
#include "color/materials.h"
#include "util/files.h"

namespace fusedep {

// Parameters of the fit of `materials` materials that appear in swatches: K/S and S per channel
// (6 each), less the 3 scales fixed by the reference material.
inline int ColorFitParameters(int materials) { return 6 * materials - 3; }
// The folds of `fusedep calibrate colors`' cross-validation unless told otherwise.
inline constexpr int kDefaultColorFolds = 5;
// The bounds of the options (CheckColorFitOptions; the command line checks the same).
inline constexpr double kMaxLossScale = 100;  // DeltaE2000: beyond any difference of two colours
inline constexpr int kMaxFitIterations = 100000;
inline constexpr int kMaxFitThreads = 1024;

struct ColorFitOptions {
  std::string loss = "soft_l1";  // "soft_l1", "huber", "cauchy" or "none" (plain squares)
  double loss_scale = 2.0;       // DeltaE2000 at which the robust loss leaves the quadratic
  int max_iterations = 200;      // Levenberg-Marquardt iterations
  int threads = 1;
};

// Checks the options; throws Error naming the bad one.
void CheckColorFitOptions(const ColorFitOptions& options);

struct ColorFit {
  Materials fitted;              // the start with every fitted material's K and S replaced
  std::vector<bool> was_fitted;  // per material of the file
  int reference = -1;            // the material whose S fixes the scale (-1: none mixed)
  int iterations = 0;
  bool converged = false;   // Ceres converged, or the cost changed < 1e-4 over 10 iterations
  std::string termination;  // Ceres' message
};

// Fits the materials to `swatches` starting from `start`. Throws Error for no swatches.
ColorFit FitMaterials(const Materials& start, const std::vector<Swatch>& swatches,
                      const ColorFitOptions& options);

// The colour the materials predict for a mixture (fractions in the file's order).
color::Vec3<double> PredictLab(const Materials& materials, const std::vector<double>& fractions);

// DeltaE2000 of each swatch's prediction from its measurement.
std::vector<double> SwatchErrors(const Materials& materials, const std::vector<Swatch>& swatches);

struct ErrorSummary {
  double median = 0, mean = 0, p95 = 0, max = 0;
  int count = 0;
};
// Median, mean, 95th percentile (linear interpolation between order statistics) and maximum.
ErrorSummary Summarize(std::vector<double> values);
nlohmann::json SummaryJson(const ErrorSummary& s);

struct CrossValidation {
  int folds = 0;
  std::uint64_t seed = 0;
  std::vector<int> fold;          // of each swatch
  std::vector<double> fitted_de;  // each swatch's DeltaE2000 predicted by the fit without its fold
  std::vector<double> start_de;   // the same for the unfitted start
  ErrorSummary fitted, start;
};

// k-fold cross-validation: swatches are dealt into `folds` folds in an order shuffled by `seed`
// (deterministic); for each fold the materials are fitted on the others and the fold predicted.
// Throws Error unless 2 <= folds <= number of swatches.
CrossValidation CrossValidate(const Materials& start, const std::vector<Swatch>& swatches,
                              int folds, std::uint64_t seed, const ColorFitOptions& options,
                              const ProgressFn& progress = {});

// The fitted materials file (color/materials.h format: reflectance and scattering per material)
// with its provenance: the swatch file and its hash, the start file, the fit's figures; `optics`
// (the start file's "optics" block, or null) is carried over.
std::string FittedMaterialsJson(const ColorFit& fit, const Materials& start,
                                const SwatchSet& swatches, const nlohmann::json& figures,
                                const nlohmann::json& optics);

}  // namespace fusedep
