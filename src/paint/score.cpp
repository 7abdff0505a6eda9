// Scoring a mixed G-code file: its mixes along the volume, simulated and scored (score.h).
#include "paint/score.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <iterator>
#include <numbers>

#include "color/color_space.h"
#include "paint/file_mixes.h"
#include "paint/preview.h"
#include "paint/resample.h"
#include "print/nozzle.h"
#include "util/clock.h"
#include "util/error.h"
#include "util/json.h"

namespace fusedep {

namespace {

// The colour source of a score without one: the steps' colours are then not used.
class NoSource : public ColorSource {
 public:
  std::array<double, 3> At(const std::array<double, 3>&) const override { return {0.5, 0.5, 0.5}; }
  std::array<double, 3> View() const override { return {0, -1, 0}; }
};

// The commands' own colours: CIELAB (the commanded job's targets) and sRGB (the preview).
void CommandColors(const KubelkaMunk& km, const Mixtures& u, std::vector<float>& lab,
                   std::vector<float>& srgb) {
  std::vector<double> l(u.rows() * 3);
  km.Lab(std::span<const double>(u.w), std::span<double>(l));
  lab.assign(l.begin(), l.end());
  srgb.resize(l.size());
  for (std::size_t t = 0; t < u.rows(); ++t) {
    const auto c = color::LabToSrgb(color::Vec3<double>{l[t * 3], l[t * 3 + 1], l[t * 3 + 2]});
    for (int i = 0; i < 3; ++i) srgb[t * 3 + i] = static_cast<float>(c[i]);
  }
}

std::string DepositCsv(const PaintSteps& steps, const Mixtures& u, const Mixtures& chamber,
                       const std::vector<std::string>& names, const PaintScore& commanded,
                       const PaintScore* source) {
  std::string out = "step,layer,x,y,z,weight";
  for (const std::string& n : names) out += ",cmd_" + n;
  for (const std::string& n : names) out += ",dep_" + n;
  out += ",deposit_r,deposit_g,deposit_b,de76_commanded";
  out += source ? ",de76_source\n" : "\n";
  auto it = std::back_inserter(out);
  for (std::size_t t = 0; t < u.rows(); ++t) {
    fmt::format_to(it, "{},{},{:.3f},{:.3f},{:.3f},{:.4g}", t, steps.layer[t], steps.point[t * 3],
                   steps.point[t * 3 + 1], steps.point[t * 3 + 2], steps.weight[t]);
    for (double v : u.row(t)) fmt::format_to(it, ",{:.6f}", v);
    for (double v : chamber.row(t)) fmt::format_to(it, ",{:.6f}", v);
    for (int i = 0; i < 3; ++i) fmt::format_to(it, ",{:.4f}", commanded.deposit_srgb[t * 3 + i]);
    fmt::format_to(it, ",{:.4f}", commanded.step_de76[t]);
    if (source) fmt::format_to(it, ",{:.4f}", source->step_de76[t]);
    out += '\n';
  }
  return out;
}

nlohmann::json Metrics(const Toolpath& path, const PaintSteps& steps, const FileMixes& mixes,
                       const std::vector<std::string>& names, const VolumeNozzle& nozzle,
                       const NozzleParams& step_nozzle, const PaintScore& commanded,
                       const PaintScore* source, std::int64_t steps_without_mix, int layers) {
  nlohmann::json j = source ? VisibleErrorJson(*source) : VisibleErrorJson(PaintScore{});
  if (!source)
    for (auto& [key, value] : j.items()) value = nullptr;
  j["commanded"] = VisibleErrorJson(commanded);
  j["flavor"] = GcodeFlavorName(mixes.flavor);
  j["mix_commands"] = MixCommandNames(mixes.seen);
  j["mix_lines"] = mixes.mix_lines;
  j["mix_changes"] = mixes.flow.size();
  AddStepFields(j, steps, nozzle, step_nozzle);
  j["steps_without_mix"] = steps_without_mix;
  j["moves"] = path.moves.size();
  j["layers"] = layers;
  std::vector<double> filament(names.size(), 0.0);
  const std::size_t n = names.size();
  for (std::size_t k = 0; k < path.moves.size(); ++k) {
    const std::int32_t r = mixes.move[k];
    for (std::size_t i = 0; i < n; ++i)
      filament[i] +=
          path.moves[k].deposit *
          (r >= 0 ? mixes.mixes.row(static_cast<std::size_t>(r))[i]
                  : (step_nozzle.default_mixture.empty() ? 1.0 / static_cast<double>(n)
                                                         : step_nozzle.default_mixture[i]));
  }
  nlohmann::json f = nlohmann::json::object();
  for (std::size_t i = 0; i < n; ++i) f[names[i]] = filament[i];
  j["filament_mm"] = f;
  j["print_seconds"] = PrintSeconds(path);
  return j;
}

}  // namespace

ScoreResult ScoreGcode(const Toolpath& path_in, const ColorSource* source, const GamutMap* gamut,
                       const KubelkaMunk& km, const std::vector<std::string>& names,
                       const VolumeNozzle& nozzle, const ScoreSettings& settings,
                       const PaintProgressFn& progress) {
  const auto started = Clock::now();
  auto report = [&](const std::string& stage, double f) {
    if (progress) progress(stage, f);
  };
  const int n = km.materials();
  if (static_cast<int>(names.size()) != n)
    throw Error("score: material names do not match the materials");
  if (source && !gamut) throw Error("score: a colour source needs the gamut table");
  const FileMixes mixes =
      ReadFileMixes(path_in, {n, settings.flavor, settings.fallback_flavor, settings.rrf_tool});
  const Toolpath scaled = mixes.AnyFlowChange() ? ScaleDeposits(path_in, mixes) : Toolpath{};
  const Toolpath& path = mixes.AnyFlowChange() ? scaled : path_in;

  const double dv = StepVolume(
      nozzle, settings.step_volume > 0 ? settings.step_volume : nozzle.mixing_volume / 10.0);
  const NozzleParams step_nozzle = StepNozzle(nozzle, dv);
  Validate(step_nozzle, n);
  const double area =
      0.25 * std::numbers::pi * settings.filament_diameter * settings.filament_diameter;
  const NoSource none;
  report("resample", 0);
  const PaintSteps steps = Resample(path, area, dv, settings.visibility, source ? *source : none,
                                    [&](double f) { report("resample", f); });
  std::vector<double> default_mix = step_nozzle.default_mixture;
  if (default_mix.empty()) default_mix.assign(static_cast<std::size_t>(n), 1.0 / n);
  std::int64_t without = 0;
  const Mixtures u =
      StepMixes(path, steps.cumulative, dv, steps.count, mixes, default_mix, &without);
  const int layers = static_cast<int>(std::max<std::size_t>(path.layer_z.size(), 1));

  Job job;
  job.km = &km;
  job.nozzle = step_nozzle;
  job.weight = steps.weight;
  std::vector<float> commanded_srgb;
  CommandColors(km, u, job.target_lab, commanded_srgb);
  PaintScore commanded = ScorePlan(job, steps, u, "against the commanded mixes", layers);
  std::optional<PaintScore> from_source;
  std::vector<float> target_srgb;
  if (source) {
    report("gamut", 0);
    GamutMapped mapped = MapStepTargets(steps, *gamut, settings.threads);
    job.target_lab = std::move(mapped.lab);
    target_srgb = std::move(mapped.srgb);
    from_source = ScorePlan(job, steps, u, "against the colour source", layers);
  }

  report("preview", 0);
  ScoreResult r;
  std::vector<const std::vector<float>*> columns;
  std::vector<std::string> labels;
  if (source) {
    columns.push_back(&target_srgb);
    labels.push_back("target (colour source)");
  }
  columns.push_back(&commanded_srgb);
  labels.push_back("commanded by the file");
  columns.push_back(&commanded.deposit_srgb);
  labels.push_back("simulated deposit");
  const std::array<double, 3> view = source ? source->View() : none.View();
  r.preview = WithColumnLabels(
      RenderPreview(path, steps, {view, kObliqueView}, columns, settings.preview_px),
      settings.preview_px, labels);
  auto line = [](const PaintScore& s) {  // what the plot draws of a score
    PaintScore p;
    p.planner = s.planner;
    p.de76_mean = s.de76_mean;
    p.layer_de76 = s.layer_de76;
    return p;
  };
  std::vector<PaintScore> plotted;
  if (from_source) plotted.push_back(line(*from_source));
  plotted.push_back(line(commanded));
  r.plot_svg = LayerPlotSvg(plotted);
  const Mixtures chamber = NozzleForward(step_nozzle, u);
  r.deposit_csv =
      DepositCsv(steps, u, chamber, names, commanded, from_source ? &*from_source : nullptr);
  r.metrics = Metrics(path, steps, mixes, names, nozzle, step_nozzle, commanded,
                      from_source ? &*from_source : nullptr, without, layers);
  r.metrics["seconds"] = SecondsSince(started);
  return r;
}

}  // namespace fusedep
