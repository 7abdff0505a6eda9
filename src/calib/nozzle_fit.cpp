// Fitting the nozzle's step response to the measured line profiles with Ceres, and the fit's
// outputs: the nozzle file, its figures, the report plot (see scan_fit.h).
#include <ceres/ceres.h>
#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <nlohmann/json.hpp>
#include <opencv2/imgproc.hpp>

#include "calib/scan_fit.h"
#include "calib/solver_log.h"
#include "util/error.h"
#include "util/json.h"

namespace fusedep {

namespace {

constexpr double kHuber = 0.1;  // mixture fraction: residuals beyond it count linearly

// The step response h(y) of either model at y = x - delay.
template <class T>
T Step(bool ramp, const T& y, const T& width) {
  using std::exp;
  if (!(y > T(0))) return T(0);
  if (ramp) return y < width ? y / width : T(1);
  return T(1) - exp(-y / width);
}

struct ProfileResidual {
  double x, x2, f, weight;
  bool ramp;
  template <class T>
  bool operator()(const T* delay, const T* width, T* r) const {
    r[0] = T(weight) * (T(f) - (Step(ramp, T(x) - delay[0], width[0]) -
                                Step(ramp, T(x - x2) - delay[0], width[0])));
    return true;
  }
};

struct Point {
  double x, x2, f, weight;
  int line;
};

std::vector<Point> Points(const std::vector<LineProfile>& profiles, const PlateLayout& layout) {
  std::vector<Point> out;
  const double a = layout.BeadArea();
  for (const LineProfile& p : profiles) {
    const PlateLine& line = layout.lines[static_cast<std::size_t>(p.line)];
    for (std::size_t i = 0; i < p.s.size(); ++i)
      out.push_back(
          {(p.s[i] - line.step_ab) * a, (line.step_ba - line.step_ab) * a, p.f[i], 1.0, p.line});
  }
  return out;
}

double Model(bool ramp, const Point& p, double delay, double width) {
  return ramp ? RampProfile(p.x, p.x2, delay, width) : ExponentialProfile(p.x, p.x2, delay, width);
}

// The best (delay, width) of a grid over the volumes the plate resolves.
std::pair<double, double> GridStart(const std::vector<Point>& pts, bool ramp, double lag) {
  double best = 1e300, bd = 0, bw = lag / 10;
  for (int i = 0; i <= 40; ++i)
    for (int j = 0; j <= 40; ++j) {
      const double d = 1.2 * lag * i / 40;
      const double w = lag * 1.5 * std::pow(1e-3, 1.0 - j / 40.0);
      double cost = 0;
      for (const Point& p : pts) cost += std::pow(p.weight * (p.f - Model(ramp, p, d, w)), 2);
      if (cost < best) best = cost, bd = d, bw = w;
    }
  return {bd, bw};
}

std::string Hex(std::uint64_t v) { return fmt::format("{:016x}", v); }

nlohmann::json ModelJson(const ModelFit& m) {
  const bool ramp = m.model == "ramp";
  nlohmann::json j{{"model", m.model},
                   {"rms", FiniteOrNull(m.rms)},
                   {"samples", m.samples},
                   {"converged", m.converged},
                   {"line_rms", nlohmann::json::array()}};
  for (double r : m.line_rms) j["line_rms"].push_back(FiniteOrNull(r));
  j[ramp ? "delay_volume" : "dead_volume"] = {{"value", FiniteOrNull(m.delay.value)},
                                              {"sigma", FiniteOrNull(m.delay.sigma)}};
  j[ramp ? "ramp_volume" : "mixing_volume"] = {{"value", FiniteOrNull(m.width.value)},
                                               {"sigma", FiniteOrNull(m.width.sigma)}};
  return j;
}

}  // namespace

double ExponentialProfile(double x, double x2, double dead, double mixing) {
  return Step(false, x - dead, mixing) - Step(false, x - x2 - dead, mixing);
}

double RampProfile(double x, double x2, double delay, double ramp) {
  return Step(true, x - delay, ramp) - Step(true, x - x2 - delay, ramp);
}

namespace {

double TableWeight(const std::vector<double>& table, double f) {
  if (table.empty()) return 1;
  const double at = std::clamp(f, 0.0, 1.0) * (table.size() - 1);
  const auto i = std::min(static_cast<std::size_t>(at), table.size() - 2);
  return table[i] + (at - i) * (table[i + 1] - table[i]);
}

// Levenberg-Marquardt with the Huber loss from (delay, width); the summary of the solve.
ceres::Solver::Summary Solve(const std::vector<Point>& pts, bool ramp, double lag, double& delay,
                             double& width, ceres::Problem& problem) {
  for (const Point& p : pts)
    problem.AddResidualBlock(new ceres::AutoDiffCostFunction<ProfileResidual, 1, 1, 1>(
                                 new ProfileResidual{p.x, p.x2, p.f, p.weight, ramp}),
                             new ceres::HuberLoss(kHuber), &delay, &width);
  problem.SetParameterLowerBound(&delay, 0, 0.0);
  problem.SetParameterLowerBound(&width, 0, 1e-6 * lag);
  ceres::Solver::Options options;
  options.linear_solver_type = ceres::DENSE_QR;
  options.max_num_iterations = 200;
  options.num_threads = 1;
  options.logging_type = ceres::SILENT;
  ceres::Solver::Summary summary;
  QuietSolverLog();
  ceres::Solve(options, &problem, &summary);
  return summary;
}

}  // namespace

ModelFit FitProfiles(const std::vector<LineProfile>& profiles, const PlateLayout& layout,
                     const std::string& model) {
  const bool ramp = model == "ramp";
  std::vector<Point> pts = Points(profiles, layout);
  if (pts.size() < 10) throw Error("too few samples along the test lines to fit the nozzle");
  auto [delay, width] = GridStart(pts, ramp, layout.lag_volume);
  {
    ceres::Problem first;  // unweighted: where the modelled fractions are
    Solve(pts, ramp, layout.lag_volume, delay, width, first);
  }
  std::vector<const std::vector<double>*> tables(layout.lines.size(), nullptr);
  for (const LineProfile& p : profiles) tables[static_cast<std::size_t>(p.line)] = &p.weight;
  for (Point& p : pts)
    p.weight = TableWeight(*tables[static_cast<std::size_t>(p.line)], Model(ramp, p, delay, width));
  ceres::Problem problem;
  const ceres::Solver::Summary summary = Solve(pts, ramp, layout.lag_volume, delay, width, problem);
  ModelFit fit;
  fit.model = ramp ? "ramp" : "exponential";
  fit.converged = summary.termination_type == ceres::CONVERGENCE;
  fit.samples = static_cast<int>(pts.size());
  fit.delay.value = delay;
  fit.width.value = width;
  double sum = 0;
  std::vector<double> line_sum(layout.lines.size(), 0.0), line_n(layout.lines.size(), 0.0);
  for (const Point& p : pts) {
    const double r = p.weight * (p.f - Model(ramp, p, delay, width));
    sum += r * r;
    line_sum[static_cast<std::size_t>(p.line)] += r * r;
    line_n[static_cast<std::size_t>(p.line)] += 1;
  }
  fit.rms = std::sqrt(sum / pts.size());
  for (std::size_t i = 0; i < line_sum.size(); ++i)
    fit.line_rms.push_back(line_n[i] > 0 ? std::sqrt(line_sum[i] / line_n[i]) : std::nan(""));
  ceres::Covariance::Options co;
  co.algorithm_type = ceres::DENSE_SVD;
  co.null_space_rank = -1;
  ceres::Covariance covariance(co);
  const std::vector<std::pair<const double*, const double*>> blocks{{&delay, &delay},
                                                                    {&width, &width}};
  const double variance = 2 * summary.final_cost / std::max<double>(1.0, pts.size() - 2.0);
  if (covariance.Compute(blocks, &problem)) {
    double cd = 0, cw = 0;
    covariance.GetCovarianceBlock(&delay, &delay, &cd);
    covariance.GetCovarianceBlock(&width, &width, &cw);
    fit.delay.sigma = std::sqrt(std::max(0.0, cd * variance));
    fit.width.sigma = std::sqrt(std::max(0.0, cw * variance));
  } else {
    fit.delay.sigma = fit.width.sigma = std::nan("");
  }
  return fit;
}

void JudgeNozzleFit(NozzleFit& fit, const PlateLayout& layout) {
  fit.better = fit.ramp.rms < fit.exponential.rms ? "ramp" : "exponential";
  fit.warnings.clear();
  const double lag = fit.exponential.delay.value + 6 * fit.exponential.width.value;
  if (lag > layout.lag_volume)
    fit.warnings.push_back(fmt::format(
        "the fitted lag (dead + 6 mixing volume = {:.1f} mm^3) exceeds the {:.1f} mm^3 this plate "
        "resolves: its reference segments may not be pure; print a plate with --lag-volume {:.0f}",
        lag, layout.lag_volume, std::ceil(1.5 * lag)));
  if (!fit.exponential.converged || !fit.ramp.converged)
    fit.warnings.push_back("a fit stopped before converging");
}

NozzleFit FitNozzleScan(const Image& scan, const PlateLayout& layout, const Materials& materials) {
  NozzleFit fit;
  fit.registration = RegisterScan(scan, layout);
  fit.profiles = SampleProfiles(scan, fit.registration, layout, materials);
  fit.exponential = FitProfiles(fit.profiles, layout, "exponential");
  fit.ramp = FitProfiles(fit.profiles, layout, "ramp");
  JudgeNozzleFit(fit, layout);
  return fit;
}

nlohmann::json FitFiguresJson(const NozzleFit& fit) {
  nlohmann::json j;
  j["exponential"] = ModelJson(fit.exponential);
  j["ramp"] = ModelJson(fit.ramp);
  j["better"] = fit.better;
  j["markers_found"] = fit.registration.ids;
  j["mirrored"] = fit.registration.mirrored;
  j["registration_rms_mm"] = FiniteOrNull(fit.registration.rms_px / fit.registration.px_per_mm);
  j["scan_px_per_mm"] = FiniteOrNull(fit.registration.px_per_mm);
  j["warnings"] = fit.warnings;
  return j;
}

nlohmann::json FittedNozzleJson(const NozzleFit& fit, const std::string& scan_name,
                                std::uint64_t scan_hash, const std::string& layout_name) {
  const ModelFit& e = fit.exponential;
  const ModelFit& r = fit.ramp;
  nlohmann::json j;
  j["name"] = "fitted from " + scan_name;
  j["notes"] = {
      "Fitted by fusedep calibrate fit from a scan of the nozzle test plate "
      "(docs/calibrate-nozzle.md).",
      fmt::format("dead_volume {:.3f} +- {:.3f} mm^3, mixing_volume {:.3f} +- {:.3f} mm^3 (1 sigma "
                  "from the Jacobian), RMS residual {:.4f} in mixture fraction over {} samples",
                  e.delay.value, e.delay.sigma, e.width.value, e.width.sigma, e.rms, e.samples),
      fmt::format("delay plus linear ramp: delay {:.3f} mm^3, ramp {:.3f} mm^3, RMS {:.4f}; the "
                  "{} model fits better",
                  r.delay.value, r.width.value, r.rms, fit.better)};
  j["mixing_volume"] = e.width.value;
  j["dead_volume"] = e.delay.value;
  j["provenance"] = {{"scan", scan_name},
                     {"scan_fnv1a64", Hex(scan_hash)},
                     {"layout", layout_name},
                     {"fit", FitFiguresJson(fit)}};
  return j;
}

std::string FitReportSvg(const NozzleFit& fit, const PlateLayout& layout) {
  const int panel_w = 640, panel_h = 170, pad = 40;
  const int height = static_cast<int>(fit.profiles.size()) * (panel_h + pad) + pad;
  std::string svg = fmt::format(
      "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{}\" height=\"{}\" "
      "font-family=\"sans-serif\" font-size=\"12\">\n<rect width=\"100%\" height=\"100%\" "
      "fill=\"white\"/>\n",
      panel_w + 2 * pad, height);
  svg += fmt::format(
      "<text x=\"{}\" y=\"18\">measured (dots), eq. 2 V_dead {:.2f} V_mix {:.2f} mm^3 (red, RMS "
      "{:.3f}), ramp (blue dashed, RMS {:.3f})</text>\n",
      pad, fit.exponential.delay.value, fit.exponential.width.value, fit.exponential.rms,
      fit.ramp.rms);
  for (std::size_t k = 0; k < fit.profiles.size(); ++k) {
    const LineProfile& p = fit.profiles[k];
    const PlateLine& line = layout.lines[static_cast<std::size_t>(p.line)];
    const double s0 = line.step_ab - layout.reference_length, s1 = line.length;
    const int top = pad + static_cast<int>(k) * (panel_h + pad);
    auto X = [&](double s) { return pad + (s - s0) / (s1 - s0) * panel_w; };
    auto Y = [&](double f) { return top + (1.2 - std::clamp(f, -0.2, 1.2)) / 1.4 * panel_h; };
    svg += fmt::format(
        "<rect x=\"{}\" y=\"{}\" width=\"{}\" height=\"{}\" fill=\"none\" stroke=\"#888\"/>\n"
        "<text x=\"{}\" y=\"{}\">line {}: fraction of {} ({} to {} at {:.0f} mm, back at {:.0f} "
        "mm)</text>\n",
        pad, top, panel_w, panel_h, pad, top - 6, p.line + 1, layout.materials[line.b],
        layout.materials[line.a], layout.materials[line.b], line.step_ab, line.step_ba);
    for (double f : {0.0, 1.0})
      svg +=
          fmt::format("<line x1=\"{}\" x2=\"{}\" y1=\"{:.1f}\" y2=\"{:.1f}\" stroke=\"#ddd\"/>\n",
                      pad, pad + panel_w, Y(f), Y(f));
    for (std::size_t i = 0; i < p.s.size(); i += 2)
      svg += fmt::format("<circle cx=\"{:.1f}\" cy=\"{:.1f}\" r=\"1.2\" fill=\"#444\"/>\n",
                         X(p.s[i]), Y(p.f[i]));
    const double a = layout.BeadArea(), x2 = (line.step_ba - line.step_ab) * a;
    for (int m = 0; m < 2; ++m) {
      std::string pts;
      for (int i = 0; i <= 400; ++i) {
        const double s = s0 + (s1 - s0) * i / 400, x = (s - line.step_ab) * a;
        const double f = m == 0 ? ExponentialProfile(x, x2, fit.exponential.delay.value,
                                                     fit.exponential.width.value)
                                : RampProfile(x, x2, fit.ramp.delay.value, fit.ramp.width.value);
        pts += fmt::format("{:.1f},{:.1f} ", X(s), Y(f));
      }
      svg += fmt::format(
          "<polyline points=\"{}\" fill=\"none\" stroke=\"{}\" stroke-width=\"1.5\"{}/>\n", pts,
          m == 0 ? "#d62728" : "#1f77b4", m == 0 ? "" : " stroke-dasharray=\"5,3\"");
    }
    svg += fmt::format("<text x=\"{}\" y=\"{}\">path position (mm)</text>\n", pad + panel_w - 110,
                       top + panel_h + 14);
  }
  return svg + "</svg>\n";
}

Image RegistrationImage(const Image& scan, const NozzleFit& fit, const PlateLayout& layout) {
  cv::Mat img(scan.height, scan.width, CV_8UC3);
  std::copy(scan.rgb.begin(), scan.rgb.end(), img.data);
  const ScanRegistration& r = fit.registration;
  const int thick = std::max(1, static_cast<int>(r.px_per_mm * 0.3));
  for (const auto& c : r.corners)
    for (int k = 0; k < 4; ++k) cv::line(img, c[k], c[(k + 1) % 4], cv::Scalar(255, 0, 0), thick);
  for (const LineProfile& p : fit.profiles) {
    const PlateStroke& s = layout.strokes[static_cast<std::size_t>(
        layout.lines[static_cast<std::size_t>(p.line)].stroke)];
    for (double at : p.s) {
      const cv::Point2d q = r.ToImage(s.At(at));
      cv::circle(img, q, std::max(1, thick / 2), cv::Scalar(0, 255, 0), cv::FILLED);
    }
  }
  Image out = scan;
  std::copy(img.data, img.data + out.rgb.size(), out.rgb.begin());
  return out;
}

}  // namespace fusedep
