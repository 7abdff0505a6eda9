#include "calib/color_fit.h"

#include <ceres/ceres.h>
#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <memory>
#include <nlohmann/json.hpp>
#include <numeric>
#include <random>

#include "calib/solver_log.h"
#include "color/delta_e.h"
#include "color/kubelka_munk.h"
#include "util/error.h"
#include "util/json.h"

namespace fusedep {

namespace {

using Triple = std::array<double, 3>;

// The K/S ratio of a pure material of reflectance r (Kubelka-Munk), and its inverse.
double RatioOfReflectance(double r) { return (1.0 - r) * (1.0 - r) / (2.0 * r); }

// Bounds of the log parameters, a hair inside the loader's limits so the file loads back.
const double kLogRatioMin = std::log(1e-9);
const double kLogRatioMax = std::log(RatioOfReflectance(kMinReflectance) * (1.0 - 1e-9));
const double kLogScatterMin = std::log(kMinScattering * (1.0 + 1e-9));
const double kLogScatterMax = std::log(kMaxScattering * (1.0 - 1e-9));

// The residual of one swatch: DeltaE2000 of the model's colour from the measured one. Its
// parameter blocks are (log ratio, log scattering) of each material the swatch holds.
class SwatchResidual {
 public:
  SwatchResidual(std::vector<double> fractions, const color::Vec3<double>& lab)
      : w_(std::move(fractions)), lab_(lab) {}

  bool operator()(double const* const* p, double* residual) const {
    color::Vec3<double> r{};
    for (int c = 0; c < 3; ++c) {
      double k = 0, s = 0;
      for (std::size_t i = 0; i < w_.size(); ++i) {
        const double si = std::exp(p[2 * i + 1][c]);
        k += w_[i] * std::exp(p[2 * i][c]) * si;
        s += w_[i] * si;
      }
      r[c] = KubelkaMunk::ReflectanceOfRatio(std::max(k / s, KubelkaMunk::kMinRatio));
    }
    // Three residuals whose norm is DeltaE2000: the Lab difference scaled to that length. The
    // objective is the same as with DeltaE2000 as one residual, but the Jacobian keeps rank
    // near a perfect match, where a single norm-like residual is a cone Gauss-Newton crawls on.
    const color::Vec3<double> lab = color::LinearToLab(r);
    const color::Vec3<double> d{lab[0] - lab_[0], lab[1] - lab_[1], lab[2] - lab_[2]};
    const double norm = std::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
    const double scale = norm > 1e-12 ? color::DeltaE2000(lab, lab_) / norm : 1.0;
    for (int c = 0; c < 3; ++c) residual[c] = scale * d[c];
    return std::isfinite(scale);
  }

 private:
  std::vector<double> w_;
  color::Vec3<double> lab_;
};

std::unique_ptr<ceres::LossFunction> MakeLoss(const ColorFitOptions& o) {
  // Ceres' losses take the scale a (rho ~ s for s << a^2): a is a residual, so DeltaE2000 here.
  if (o.loss == "soft_l1") return std::make_unique<ceres::SoftLOneLoss>(o.loss_scale);
  if (o.loss == "huber") return std::make_unique<ceres::HuberLoss>(o.loss_scale);
  if (o.loss == "cauchy") return std::make_unique<ceres::CauchyLoss>(o.loss_scale);
  return nullptr;
}

// The material whose scattering fixes each channel's scale: the brightest of those mixed.
int ReferenceMaterial(const Materials& start, const std::vector<Swatch>& swatches) {
  std::vector<bool> mixed(start.size(), false);
  for (const Swatch& s : swatches) {
    int held = 0;
    for (double f : s.fractions) held += f > 0;
    if (held < 2) continue;
    for (int i = 0; i < start.size(); ++i) mixed[i] = mixed[i] || s.fractions[i] > 0;
  }
  int best = -1;
  double best_r = -1;
  for (int i = 0; i < start.size(); ++i) {
    const auto& r = start.items[i].reflectance;
    const double mean = (r[0] + r[1] + r[2]) / 3;
    if (mixed[i] && mean > best_r) {
      best = i;
      best_r = mean;
    }
  }
  return best;
}

}  // namespace

void CheckColorFitOptions(const ColorFitOptions& o) {
  if (o.loss != "soft_l1" && o.loss != "huber" && o.loss != "cauchy" && o.loss != "none")
    throw Error(fmt::format("unknown loss '{}' (valid: soft_l1, huber, cauchy, none)", o.loss));
  if (!(o.loss_scale > 0 && o.loss_scale <= kMaxLossScale))
    throw Error(fmt::format("the loss scale must be a number > 0 and at most {}, not {}",
                            kMaxLossScale, o.loss_scale));
  if (o.max_iterations < 1 || o.max_iterations > kMaxFitIterations)
    throw Error(
        fmt::format("iterations must be in [1, {}], not {}", kMaxFitIterations, o.max_iterations));
  if (o.threads < 1 || o.threads > kMaxFitThreads)
    throw Error(fmt::format("threads must be in [1, {}], not {}", kMaxFitThreads, o.threads));
}

ColorFit FitMaterials(const Materials& start, const std::vector<Swatch>& swatches,
                      const ColorFitOptions& options) {
  CheckColorFitOptions(options);
  if (swatches.empty()) throw Error("no swatches to fit the materials to");
  const int n = start.size();
  std::vector<Triple> log_ratio(n), log_scatter(n);
  for (int i = 0; i < n; ++i)
    for (int c = 0; c < 3; ++c) {
      const Material& m = start.items[i];
      log_ratio[i][c] = std::clamp(std::log(std::max(RatioOfReflectance(m.reflectance[c]), 1e-30)),
                                   kLogRatioMin, kLogRatioMax);
      log_scatter[i][c] = std::clamp(std::log(m.scattering[c]), kLogScatterMin, kLogScatterMax);
    }
  ColorFit out;
  out.reference = ReferenceMaterial(start, swatches);
  out.was_fitted.assign(n, false);
  ceres::Problem::Options po;
  po.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  ceres::Problem problem(po);
  const std::unique_ptr<ceres::LossFunction> loss = MakeLoss(options);
  for (const Swatch& s : swatches) {
    std::vector<double> w;
    std::vector<double*> blocks;
    for (int i = 0; i < n; ++i) {
      if (!(s.fractions[i] > 0)) continue;
      w.push_back(s.fractions[i]);
      blocks.push_back(log_ratio[i].data());
      blocks.push_back(log_scatter[i].data());
      out.was_fitted[i] = true;
    }
    auto* cost = new ceres::DynamicNumericDiffCostFunction<SwatchResidual, ceres::CENTRAL>(
        new SwatchResidual(std::move(w), s.lab));
    for (std::size_t b = 0; b < blocks.size(); ++b) cost->AddParameterBlock(3);
    cost->SetNumResiduals(3);
    problem.AddResidualBlock(cost, loss.get(), blocks);
  }
  for (int i = 0; i < n; ++i) {
    if (!out.was_fitted[i]) continue;
    for (int c = 0; c < 3; ++c) {
      problem.SetParameterLowerBound(log_ratio[i].data(), c, kLogRatioMin);
      problem.SetParameterUpperBound(log_ratio[i].data(), c, kLogRatioMax);
      problem.SetParameterLowerBound(log_scatter[i].data(), c, kLogScatterMin);
      problem.SetParameterUpperBound(log_scatter[i].data(), c, kLogScatterMax);
    }
    if (i == out.reference) problem.SetParameterBlockConstant(log_scatter[i].data());
  }
  ceres::Solver::Options so;
  so.linear_solver_type = ceres::DENSE_QR;
  so.max_num_iterations = options.max_iterations;
  so.num_threads = options.threads;
  so.logging_type = ceres::SILENT;
  so.function_tolerance = 1e-7;
  so.parameter_tolerance = 1e-8;
  ceres::Solver::Summary summary;
  QuietSolverLog();
  ceres::Solve(so, &problem, &summary);
  if (!summary.IsSolutionUsable())
    throw Error(fmt::format("the colour fit failed: {}", summary.message));
  out.iterations = summary.num_successful_steps + summary.num_unsuccessful_steps;
  // At the iteration cap the fit may still be creeping along a flat valley (a dark channel that
  // barely moves any colour): it counts as converged when the last 10 iterations lowered the
  // cost by less than 1e-4 of it.
  const auto& it = summary.iterations;
  const bool flat = it.size() > 10 && it[it.size() - 11].cost - it.back().cost <=
                                          1e-4 * std::max(it.back().cost, 1e-12);
  out.converged = summary.termination_type == ceres::CONVERGENCE || flat;
  out.termination = summary.message;
  out.fitted = start;
  for (int i = 0; i < n; ++i) {
    if (!out.was_fitted[i]) continue;
    Material& m = out.fitted.items[i];
    for (int c = 0; c < 3; ++c) {
      m.reflectance[c] = KubelkaMunk::ReflectanceOfRatio(std::exp(log_ratio[i][c]));
      m.scattering[c] = std::exp(log_scatter[i][c]);
      m.absorption[c] = m.scattering[c] * RatioOfReflectance(m.reflectance[c]);
    }
  }
  return out;
}

color::Vec3<double> PredictLab(const Materials& materials, const std::vector<double>& fractions) {
  const KubelkaMunk km(materials);
  return km.Lab(fractions.data());
}

std::vector<double> SwatchErrors(const Materials& materials, const std::vector<Swatch>& swatches) {
  const KubelkaMunk km(materials);
  std::vector<double> out;
  out.reserve(swatches.size());
  for (const Swatch& s : swatches)
    out.push_back(color::DeltaE2000(km.Lab(s.fractions.data()), s.lab));
  return out;
}

ErrorSummary Summarize(std::vector<double> v) {
  ErrorSummary s;
  s.count = static_cast<int>(v.size());
  if (v.empty()) return s;
  std::sort(v.begin(), v.end());
  auto quantile = [&v](double q) {
    const double pos = q * static_cast<double>(v.size() - 1);
    const std::size_t lo = static_cast<std::size_t>(std::floor(pos));
    const std::size_t hi = std::min(lo + 1, v.size() - 1);
    return v[lo] + (pos - static_cast<double>(lo)) * (v[hi] - v[lo]);
  };
  s.median = quantile(0.5);
  s.p95 = quantile(0.95);
  s.max = v.back();
  s.mean = std::accumulate(v.begin(), v.end(), 0.0) / static_cast<double>(v.size());
  return s;
}

nlohmann::json SummaryJson(const ErrorSummary& s) {
  return {
      {"median", s.median}, {"mean", s.mean}, {"p95", s.p95}, {"max", s.max}, {"count", s.count}};
}

CrossValidation CrossValidate(const Materials& start, const std::vector<Swatch>& swatches,
                              int folds, std::uint64_t seed, const ColorFitOptions& options,
                              const ProgressFn& progress) {
  const int count = static_cast<int>(swatches.size());
  if (folds < 2 || folds > count)
    throw Error(
        fmt::format("cross-validation needs 2 to {} folds (one swatch each at least), "
                    "not {}",
                    count, folds));
  CrossValidation cv;
  cv.folds = folds;
  cv.seed = seed;
  // Fisher-Yates with the engine's raw output, so the folds are the same on every platform.
  std::vector<int> order(count);
  std::iota(order.begin(), order.end(), 0);
  std::mt19937_64 rng(seed);
  for (int i = count - 1; i > 0; --i)
    std::swap(order[i], order[static_cast<int>(rng() % static_cast<std::uint64_t>(i + 1))]);
  cv.fold.assign(count, 0);
  for (int k = 0; k < count; ++k) cv.fold[order[k]] = k % folds;
  cv.start_de = SwatchErrors(start, swatches);
  cv.fitted_de.assign(count, 0.0);
  for (int f = 0; f < folds; ++f) {
    std::vector<Swatch> train, held;
    std::vector<int> held_index;
    for (int j = 0; j < count; ++j) {
      if (cv.fold[j] == f) {
        held.push_back(swatches[j]);
        held_index.push_back(j);
      } else {
        train.push_back(swatches[j]);
      }
    }
    const ColorFit fit = FitMaterials(start, train, options);
    const std::vector<double> de = SwatchErrors(fit.fitted, held);
    for (std::size_t k = 0; k < held.size(); ++k) cv.fitted_de[held_index[k]] = de[k];
    if (progress) progress(static_cast<double>(f + 1) / folds);
  }
  cv.fitted = Summarize(cv.fitted_de);
  cv.start = Summarize(cv.start_de);
  return cv;
}

std::string FittedMaterialsJson(const ColorFit& fit, const Materials& start,
                                const SwatchSet& swatches, const nlohmann::json& figures,
                                const nlohmann::json& optics) {
  using nlohmann::json;
  json materials = json::array();
  for (int i = 0; i < fit.fitted.size(); ++i) {
    const Material& m = fit.fitted.items[i];
    json entry = {{"name", m.name},
                  {"reflectance", {m.reflectance[0], m.reflectance[1], m.reflectance[2]}},
                  {"scattering", {m.scattering[0], m.scattering[1], m.scattering[2]}}};
    if (!fit.was_fitted[i]) entry["note"] = "in no swatch: kept from the start file";
    materials.push_back(std::move(entry));
  }
  const double cv_median = figures.value("/cross_validation/fitted/median"_json_pointer, -1.0);
  const double start_median = figures.value("/cross_validation/start/median"_json_pointer, -1.0);
  json doc = {
      {"name", start.name + " (fitted)"},
      {"description",
       "Two-constant Kubelka-Munk materials fitted to measured swatches by fusedep calibrate "
       "colors: reflectance and scattering per material and linear-sRGB channel."},
      {"provenance",
       fmt::format("Fitted by fusedep calibrate colors to {} ({} swatches, FNV-1a 64 hash "
                   "{:016x}) starting from {} (hash {:016x}); robust least squares in "
                   "CIEDE2000. Cross-validated median CIEDE2000 {:.2f} (start {:.2f}). The "
                   "'calibration' block holds the figures.",
                   swatches.source, swatches.swatches.size(), swatches.hash, start.source,
                   start.hash, cv_median, start_median)},
      {"materials", std::move(materials)},
      {"calibration", figures}};
  if (!optics.is_null()) doc["optics"] = optics;
  return DumpJson(doc, 2) + "\n";
}

}  // namespace fusedep
