// The print stages print and eval share: prepare an image, plan, simulate or render, score.
#include "run/pipeline.h"

#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <cmath>

#include "color/color_space.h"
#include "color/delta_e.h"
#include "control/image_job.h"
#include "print/simulate.h"
#include "util/clock.h"
#include "util/json.h"

namespace fusedep::run {
namespace {

// The three values of pixel p of a raster (pixels x 3).
template <class T>
color::Vec3<double> PixelAt(const std::vector<T>& raster, std::size_t p) {
  return {raster[3 * p], raster[3 * p + 1], raster[3 * p + 2]};
}

// The strata superposed, each seen through the ones above it (linear sRGB, raster order).
std::vector<double> RenderStrata(const StratifiedPlan& s) {
  return StrataSuperposition(s.plan, s.superposition, s.settings.layer_height_mm);
}

// The stratified plan's scores against the CMY target and under both models; `seen` is
// RenderStrata's picture.
StrataScores ScoreStrata(const StratifiedPlan& s, const std::vector<double>& seen,
                         const Image& print) {
  StrataScores r;
  r.cmy_scores = ScoreImages(s.cmy_target, print);
  // The linear model's picture of the plan: under it the strata make exactly P w(t).
  const std::vector<double> seen_linear = StrataAppearance(s.plan, StrataColors(s.plan, s.linear));
  double error_sum = 0, shift_sum = 0, linear_sum = 0, superposed_sum = 0;
  const std::size_t pixels = s.plan.pixels();
  for (std::size_t p = 0; p < pixels; ++p) {
    const color::Vec3<double> believed =
        color::LinearToLab(s.linear.Color(s.plan.linear_mixtures.row(p).data()));
    const color::Vec3<double> got = color::LinearToLab(PixelAt(seen_linear, p));
    const color::Vec3<double> wanted = PixelAt(s.cmy_lab, p);
    const double e = color::DeltaE76(believed, got);
    r.linear_error_max = std::max(r.linear_error_max, e);
    error_sum += e;
    shift_sum += color::DeltaE76(believed, wanted);
    linear_sum += color::DeltaE76(got, wanted);
    superposed_sum += color::DeltaE76(color::LinearToLab(PixelAt(seen, p)), wanted);
  }
  const auto n = static_cast<double>(pixels);
  r.linear_error_mean = error_sum / n;
  r.linear_shift_mean = shift_sum / n;
  r.superposition_de76_mean = superposed_sum / n;
  r.planning_de76_mean = s.settings.superposed ? r.superposition_de76_mean : linear_sum / n;
  return r;
}

}  // namespace

std::unique_ptr<PreparedTarget> PrepareTarget(Image source, const GamutMap& gamut,
                                              const NozzleParams& nozzle, const LayerOptics& optics,
                                              double layer_height_mm) {
  const GamutMapped mapped = gamut.Map(source);
  auto t = std::make_unique<PreparedTarget>();
  t->path = std::make_unique<Path>(Path::Serpentine(source.width, source.height));
  const KubelkaMunk& km = gamut.km();
  t->target = QuantizeSrgb(mapped.srgb, source.width, source.height);
  t->job = ImageJob(*t->path, mapped, km, nozzle);
  if (optics.translucent_beads) {
    t->translucent = std::make_unique<Superposition>(km, optics);
    t->layer_height_mm = layer_height_mm;
  }
  t->source = std::move(source);
  t->image = {&t->source, t->path.get()};
  return t;
}

PrintedTarget PrintTarget(const PreparedTarget& t, Planner& planner,
                          const ControllerProgressFn& progress, bool score) {
  PrintedTarget p;
  auto since = Clock::now();
  p.plan = planner.PlanPrint({&t.job, &t.image, progress});
  p.plan_seconds = SecondsSince(since);
  since = Clock::now();
  if (p.plan.strata) {
    const std::vector<double> seen = RenderStrata(*p.plan.strata);
    std::vector<float> srgb(seen.size());
    for (std::size_t i = 0; i < seen.size(); ++i)
      srgb[i] = static_cast<float>(color::LinearToSrgb(std::max(seen[i], 0.0)));
    p.print = QuantizeSrgb(srgb, t.path->width(), t.path->height());
    p.simulate_seconds = SecondsSince(since);
    since = Clock::now();
    p.scores = ScoreImages(t.target, p.print);
    p.strata = ScoreStrata(*p.plan.strata, seen, p.print);
    p.score_seconds = SecondsSince(since);
    return p;
  }
  p.print = QuantizeSrgb(SimulatedSrgb(*t.path, p.plan.commands, *t.job.km, t.job.nozzle, t.view()),
                         t.path->width(), t.path->height());
  p.simulate_seconds = SecondsSince(since);
  if (score) ScoreTarget(t, p);
  return p;
}

void ScoreTarget(const PreparedTarget& t, PrintedTarget& p) {
  const auto since = Clock::now();
  p.scores = ScoreImages(t.target, p.print);
  p.score_seconds = SecondsSince(since);
}

nlohmann::json StrataDetails(const StratifiedPlan& s, const StrataScores& scores,
                             const NozzleParams& nozzle) {
  const SublayerPlan& plan = s.plan;
  const std::size_t k = plan.strata.rows();
  nlohmann::json strata = nlohmann::json::array();
  for (std::size_t i = 0; i < k; ++i) {
    double mean = 0;
    for (std::size_t p = 0; p < plan.pixels(); ++p) mean += plan.thickness[p * k + i];
    nlohmann::json mix;
    for (int m = 0; m < 3; ++m) mix[kSublayerPrimaries[m]] = plan.strata.row(i)[m];
    strata.push_back({{"mix", mix}, {"mean_thickness", mean / static_cast<double>(plan.pixels())}});
  }
  const auto pixels = static_cast<double>(plan.pixels());
  const bool superposed = s.settings.superposed;
  nlohmann::json d;
  d["strata"] = k;
  d["time_factor"] = plan.time_factor();
  d["purges"] = plan.purges();
  d["purge_steps"] = PurgeSteps(nozzle);
  d["strata_mixtures"] = strata;
  d["hull_vertices"] = plan.hull_vertices;
  d["cmy_gamut"] = {
      {"out_of_gamut_pixels", s.out_of_gamut},
      {"pixels", plan.pixels()},
      {"fraction", static_cast<double>(s.out_of_gamut) / pixels},
      {"threshold_de76", kOutOfGamutDeltaE},
      {"note", fmt::format("the image was mapped into the CMY gamut first (minimum-DeltaE "
                           "clipping with cyan, magenta and yellow alone): {} of {} px ({:.1f} "
                           "%) were outside it by more than DeltaE76 {}",
                           s.out_of_gamut, plan.pixels(), 100.0 * s.out_of_gamut / pixels,
                           kOutOfGamutDeltaE)}};
  d["vs_cmy_target"] = ScoresJson(scores.cmy_scores);
  // The reproduction check is the linear plan's; the superposed variant moves the thicknesses.
  const auto linear_only = [&](double v) {
    return superposed ? nlohmann::json() : nlohmann::json(v);
  };
  d["linear_model"] = {{"reproduction_de76_max", linear_only(scores.linear_error_max)},
                       {"reproduction_de76_mean", linear_only(scores.linear_error_mean)},
                       {"target_shift_de76_mean", scores.linear_shift_mean}};
  d["planning_model"] = {
      {"name", superposed ? "superposition" : "linear"},
      {"de76_mean_vs_cmy_target", scores.planning_de76_mean},
      {"note",
       superposed ? "thicknesses planned under the superposition model: its error is the print's"
                  : "Song et al.'s linear model: the strata averaged by thickness in linear sRGB"}};
  d["superposition_model"] = {{"de76_mean_vs_cmy_target", scores.superposition_de76_mean},
                              {"layer_height_mm", s.settings.layer_height_mm},
                              {"scattering_per_mm", s.optics.scattering_per_mm},
                              {"substrate", s.optics.substrate_name},
                              {"substrate_reflectance", s.optics.substrate}};
  return d;
}

PlanContext MakePlanContext(const Materials& materials, double layer_height_mm,
                            const CommonOptions& options, const Callbacks& callbacks,
                            std::function<void(const std::string&, double)> stage) {
  PlanContext c;
  c.materials = &materials;
  c.layer_height_mm = layer_height_mm;
  c.load_gamut = [options, callbacks](const Materials& m) {
    return std::make_shared<const GamutMap>(LoadGamut(m, options, callbacks));
  };
  c.stage = std::move(stage);
  return c;
}

}  // namespace fusedep::run
