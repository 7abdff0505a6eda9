// The paint pipeline (paint.h).
#include "paint/paint.h"

#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <tuple>

#include "color/color_space.h"
#include "color/delta_e.h"
#include "fusedep/version.h"
#include "image/image.h"
#include "paint/preview.h"
#include "paint/slicer_markers.h"
#include "print/nozzle.h"
#include "util/clock.h"
#include "util/error.h"
#include "util/json.h"

namespace fusedep {

namespace {

// The weighted median and 95th percentile of (value, weight) pairs: the smallest value whose
// cumulative weight reaches q of the total (NaN for none).
std::pair<double, double> WeightedMedianP95(std::vector<std::pair<float, float>> v) {
  if (v.empty()) return {std::nan(""), std::nan("")};
  std::sort(v.begin(), v.end());
  double total = 0;
  for (const auto& p : v) total += p.second;
  auto at = [&](double q) {
    double acc = 0;
    for (const auto& p : v) {
      acc += p.second;
      if (acc >= q * total) return static_cast<double>(p.first);
    }
    return static_cast<double>(v.back().first);
  };
  return {at(0.5), at(0.95)};
}

nlohmann::json ScoreJson(const PaintScore& s) {
  nlohmann::json layers = nlohmann::json::array();
  for (double v : s.layer_de76) layers.push_back(FiniteOrNull(v));
  nlohmann::json j = VisibleErrorJson(s);
  j["planner"] = s.planner;
  j["layer_de76"] = std::move(layers);
  j["plan_seconds"] = s.plan_seconds;
  return j;
}

nlohmann::json PurgeJson(const StartPurge& p, bool enabled) {
  nlohmann::json j = {{"enabled", enabled},
                      {"hidden_volume_mm3", p.hidden_volume},
                      {"needed_volume_mm3", p.needed_volume},
                      {"added_volume_mm3", p.added_volume}};
  if (p.before_line >= 0) {
    j["rows"] = p.rows;
    j["x_mm"] = {p.x0, p.x1};
    j["y_mm"] = {p.y0, p.y1};
  }
  return j;
}

std::string Header(const std::vector<std::string>& names, const VolumeNozzle& nozzle,
                   const NozzleParams& step, const PaintSettings& s, std::int64_t steps,
                   std::uint32_t several_tools) {
  std::string h =
      fmt::format("; painted by fusedep {} (fusedep paint), planner {}\n", kVersion, s.planner);
  for (std::size_t i = 0; i < names.size(); ++i)
    h += fmt::format("; mix channel {}: {}\n", i + 1, names[i]);
  h += fmt::format(
      "; nozzle: mixing volume {} mm^3, dead volume {} mm^3; {} steps of {:.5g} mm^3 (xi {:.5g}, "
      "delay {} steps)\n",
      nozzle.mixing_volume, nozzle.dead_volume, steps, s.step_volume, step.xi, step.delay);
  if (several_tools) {
    std::string tools;
    for (int t = 0; t < 32; ++t)
      if (several_tools >> t & 1u) tools += fmt::format("{}T{}", tools.empty() ? "" : " ", t);
    h += fmt::format(
        "; one extruder prints the tools {}: tool changes and their temperatures rewritten\n",
        tools);
  }
  h += fmt::format("; mixes merged under tolerance {}, {} decimals; mix commands via {}\n",
                   s.merge_tolerance, s.dialect.decimals,
                   s.dialect.flavor == GcodeFlavor::kRrf
                       ? fmt::format("M567 P{}", s.dialect.rrf_tool)
                       : std::string(MarlinMixingName(s.dialect.marlin_mixing)));
  return h;
}

}  // namespace

// In one image of at most 4096 px a row (GamutMap::Map is parallel).
GamutMapped MapStepTargets(const PaintSteps& steps, const GamutMap& gamut, int threads) {
  const auto t_count = static_cast<std::size_t>(steps.count);
  Image img;
  img.width = static_cast<int>(std::min<std::size_t>(t_count, 4096));
  img.height = static_cast<int>((t_count + img.width - 1) / img.width);
  img.rgb.assign(img.Pixels() * 3, 255);
  for (std::size_t i = 0; i < t_count * 3; ++i)
    img.rgb[i] = static_cast<std::uint8_t>(
        std::lround(std::clamp(color::LinearToSrgb(double(steps.linear_rgb[i])), 0.0, 1.0) * 255));
  GamutMapped m = gamut.Map(img, threads);
  m.lab.resize(t_count * 3);
  m.srgb.resize(t_count * 3);
  m.mixtures.w.resize(t_count * static_cast<std::size_t>(m.mixtures.materials));
  return m;
}

double PrintSeconds(const Toolpath& path) {
  double s = 0;
  for (const ToolpathMove& m : path.moves) {
    double len = std::hypot(m.to[0] - m.from[0], m.to[1] - m.from[1], m.to[2] - m.from[2]);
    if (len == 0) len = std::abs(m.e);
    if (m.feed > 0) s += len / (m.feed / 60.0);
  }
  return s;
}

nlohmann::json VisibleErrorJson(const PaintScore& s) {
  return {{"de76_mean", FiniteOrNull(s.de76_mean)},
          {"de76_median", FiniteOrNull(s.de76_median)},
          {"de76_p95", FiniteOrNull(s.de76_p95)},
          {"de2000_mean", FiniteOrNull(s.de2000_mean)},
          {"de2000_median", FiniteOrNull(s.de2000_median)},
          {"de2000_p95", FiniteOrNull(s.de2000_p95)}};
}

void AddStepFields(nlohmann::json& j, const PaintSteps& steps, const VolumeNozzle& nozzle,
                   const NozzleParams& step_nozzle) {
  j["visible_steps"] =
      std::count_if(steps.weight.begin(), steps.weight.end(), [](float w) { return w > 0; });
  j["steps"] = steps.count;
  j["step_volume_mm3"] = steps.step_volume;
  j["nozzle"] = {{"name", nozzle.name},
                 {"mixing_volume_mm3", nozzle.mixing_volume},
                 {"dead_volume_mm3", nozzle.dead_volume},
                 {"xi", step_nozzle.xi},
                 {"delay_steps", step_nozzle.delay}};
}

Job MakePaintJob(const PaintSteps& steps, std::vector<float> target_lab, Mixtures inverse,
                 const KubelkaMunk& km, const NozzleParams& nozzle) {
  Job job;
  job.target_lab = std::move(target_lab);
  job.inverse = std::move(inverse);
  job.weight = steps.weight;  // hidden steps (weight 0) are free for the planner to use
  job.km = &km;
  job.nozzle = nozzle;
  return job;
}

PaintScore ScorePlan(const Job& job, const PaintSteps& steps, Mixtures commands,
                     std::string planner, int layers) {
  PaintScore s;
  s.planner = std::move(planner);
  const Mixtures m = NozzleForward(job.nozzle, commands);
  const auto t_count = static_cast<std::size_t>(steps.count);
  std::vector<double> lab(t_count * 3);
  job.km->Lab(std::span<const double>(m.w), std::span<double>(lab));
  s.deposit_srgb.resize(t_count * 3);
  s.step_de76.resize(t_count);
  std::vector<std::pair<float, float>> e76, e2000;
  std::vector<double> layer_sum(static_cast<std::size_t>(layers), 0.0), layer_w(layer_sum);
  double w_total = 0, sum76 = 0, sum2000 = 0;
  for (std::size_t t = 0; t < t_count; ++t) {
    const color::Vec3<double> got{lab[t * 3], lab[t * 3 + 1], lab[t * 3 + 2]};
    const auto srgb = color::LabToSrgb(got);
    for (int i = 0; i < 3; ++i) s.deposit_srgb[t * 3 + i] = static_cast<float>(srgb[i]);
    const color::Vec3<double> want{job.target_lab[t * 3], job.target_lab[t * 3 + 1],
                                   job.target_lab[t * 3 + 2]};
    const double d76 = color::DeltaE76(got, want);
    s.step_de76[t] = static_cast<float>(d76);
    const double w = steps.weight[t];
    if (!(w > 0)) continue;
    const double d2000 = color::DeltaE2000(got, want);
    e76.push_back({static_cast<float>(d76), static_cast<float>(w)});
    e2000.push_back({static_cast<float>(d2000), static_cast<float>(w)});
    w_total += w;
    sum76 += w * d76;
    sum2000 += w * d2000;
    const int layer = steps.layer[t];
    if (layer >= 0 && layer < layers) {
      layer_sum[static_cast<std::size_t>(layer)] += w * d76;
      layer_w[static_cast<std::size_t>(layer)] += w;
    }
  }
  s.de76_mean = w_total > 0 ? sum76 / w_total : std::nan("");
  s.de2000_mean = w_total > 0 ? sum2000 / w_total : std::nan("");
  std::tie(s.de76_median, s.de76_p95) = WeightedMedianP95(std::move(e76));
  std::tie(s.de2000_median, s.de2000_p95) = WeightedMedianP95(std::move(e2000));
  for (std::size_t l = 0; l < layer_sum.size(); ++l)
    s.layer_de76.push_back(layer_w[l] > 0 ? layer_sum[l] / layer_w[l] : std::nan(""));
  s.commands = std::move(commands);
  return s;
}

namespace {

nlohmann::json BoxJson(const Box& b) {
  return {
      {"lo", {b.lo[0], b.lo[1], b.lo[2]}}, {"hi", {b.hi[0], b.hi[1], b.hi[2]}}, {"floor", b.floor}};
}

// What the frames were and where each one's colour came from.
nlohmann::json FramesJson(const ObjectFrames& frames, const std::vector<std::string>& specs) {
  nlohmann::json out = nlohmann::json::array();
  for (std::size_t f = 0; f < frames.frames.size(); ++f) {
    nlohmann::json j = BoxJson(frames.frames[f].box);
    j["name"] = frames.frames[f].name;
    j["color"] = f < specs.size() ? specs[f] : std::string();
    j["moves"] = frames.frames[f].moves;
    out.push_back(j);
  }
  return out;
}

struct PaintRun {
  const Toolpath& path;
  const ObjectFrames& frames;
  const std::vector<const ColorSource*>& sources;
  const std::vector<std::string>& specs;
};

nlohmann::json Metrics(const PaintRun& run, const std::vector<PaintScore>& scores,
                       const PaintSteps& steps, const VolumeNozzle& nozzle,
                       const NozzleParams& step_nozzle, const PaintWriteStats& stats,
                       const std::vector<std::string>& material_names, int layers) {
  nlohmann::json j = ScoreJson(scores[0]);
  AddStepFields(j, steps, nozzle, step_nozzle);
  j["moves"] = run.path.moves.size();
  j["moves_split"] = stats.moves_split;
  j["moves_added"] = stats.moves_added;
  j["mix_changes"] = stats.mix_changes;
  nlohmann::json filament = nlohmann::json::object();
  for (std::size_t i = 0; i < material_names.size(); ++i)
    filament[material_names[i]] = stats.filament_mm[i];
  j["filament_mm"] = filament;
  j["print_seconds"] = PrintSeconds(run.path);
  j["layers"] = layers;
  j["frames"] = FramesJson(run.frames, run.specs);
  j["tools"] = {{"used", run.path.ToolsUsed()},
                {"one_extruder", UsesSeveralTools(run.path)},
                {"tool_changes_removed", stats.tool_changes},
                {"temperature_lines_rewritten", stats.tool_lines}};
  nlohmann::json base = nlohmann::json::array();
  for (std::size_t k = 1; k < scores.size(); ++k) base.push_back(ScoreJson(scores[k]));
  j["baselines"] = base;
  return j;
}

PaintResult PaintFrames(const PaintRun& given, const GamutMap& gamut,
                        const std::vector<std::string>& material_names, const VolumeNozzle& nozzle,
                        const PaintSettings& settings_in, const PaintProgressFn& progress) {
  const auto started = Clock::now();
  // The planned start: where a purge line is added the rest runs on the file with it. The purge
  // is skirt, not the object's extrusion, so the frames of the file with it have the same boxes;
  // only their moves are renumbered.
  StartPurgeOptions purge_options = settings_in.start_purge;
  purge_options.filament_diameter = settings_in.filament_diameter;
  const StartPurge purge =
      PlanStartPurge(given.path, settings_in.visibility, nozzle, purge_options);
  Toolpath purged;
  ObjectFrames purged_frames;
  if (purge.before_line >= 0) {
    purged = ReadToolpath(WithStartPurge(given.path, purge));
    purged_frames = FindObjectFrames(purged);
    if (purged_frames.frames.size() != given.frames.frames.size())
      throw Error("paint: internal error: the start purge changed the object frames");
  }
  const bool with_purge = purge.before_line >= 0;
  const PaintRun run{with_purge ? purged : given.path, with_purge ? purged_frames : given.frames,
                     given.sources, given.specs};
  auto report = [&](const std::string& stage, double f) {
    if (progress) progress(stage, f);
  };
  const Toolpath& path = run.path;
  PaintSettings settings = settings_in;
  const KubelkaMunk& km = gamut.km();
  if (static_cast<int>(material_names.size()) != km.materials())
    throw Error("paint: material names do not match the materials");
  settings.step_volume = StepVolume(
      nozzle, settings.step_volume > 0 ? settings.step_volume : nozzle.mixing_volume / 10.0);
  const NozzleParams step_nozzle = StepNozzle(nozzle, settings.step_volume);
  Validate(step_nozzle, km.materials());
  const double area =
      0.25 * std::numbers::pi * settings.filament_diameter * settings.filament_diameter;
  report("resample", 0);
  PaintSteps steps =
      Resample(path, area, settings.step_volume, settings.visibility,
               MoveColors{&run.frames, run.sources}, [&](double f) { report("resample", f); });
  if (std::none_of(steps.weight.begin(), steps.weight.end(), [](float w) { return w > 0; }))
    throw Error(
        "paint: no step is seen: every extruding move is of a feature with visibility 0 (only "
        "infill or inner walls, or every --visibility set to 0), so there is nothing to plan a "
        "colour for; give a feature a weight, e.g. --visibility infill=1");
  report("gamut", 0);
  GamutMapped mapped = MapStepTargets(steps, gamut, settings.threads);
  std::vector<float> target_srgb = mapped.srgb;
  const Job job =
      MakePaintJob(steps, std::move(mapped.lab), std::move(mapped.mixtures), km, step_nozzle);
  const int layers = static_cast<int>(std::max<std::size_t>(path.layer_z.size(), 1));

  std::vector<std::string> planners{settings.planner};
  for (const std::string& b : settings.baselines)
    if (std::find(planners.begin(), planners.end(), b) == planners.end()) planners.push_back(b);
  std::vector<PaintScore> scores;
  for (const std::string& name : planners) {
    auto controller = MakeController(name, settings.controller);
    const auto t0 = Clock::now();
    Mixtures u =
        controller->Plan(job, [&](double f, const std::string&) { report(name + " planner", f); });
    const double plan_seconds = SecondsSince(t0);
    scores.push_back(ScorePlan(job, steps, std::move(u), name, layers));
    scores.back().plan_seconds = plan_seconds;
  }

  report("write", 0);
  PaintResult r;
  PaintWriterOptions wo;
  wo.dialect = settings.dialect;
  wo.merge_tolerance = settings.merge_tolerance;
  wo.material_names = material_names;
  wo.one_extruder = UsesSeveralTools(path);
  wo.header = Header(material_names, nozzle, step_nozzle, settings, steps.count,
                     wo.one_extruder ? path.ToolsUsed() : 0);
  PaintWriteStats stats;
  r.gcode = WritePaintedGcode(path, steps.cumulative, settings.step_volume, scores[0].commands, wo,
                              &stats, [&](double f) { report("write", f); });
  report("preview", 0);
  const auto view = run.sources.front()->View();
  r.preview =
      RenderPreview(path, steps, {view, kObliqueView}, {&target_srgb, &scores[0].deposit_srgb},
                    settings.preview_px, &run.frames);
  r.plot_svg = LayerPlotSvg(scores);
  r.metrics = Metrics(run, scores, steps, nozzle, step_nozzle, stats, material_names, layers);
  // What the written file feeds: each step's run mix (merged, rounded); `fusedep score` of
  // painted.gcode reproduces these figures (docs/score.md).
  const PaintScore written = ScorePlan(
      job, steps,
      WrittenMixes(scores[0].commands, settings.merge_tolerance, settings.dialect.decimals),
      settings.planner, layers);
  r.metrics["written"] = VisibleErrorJson(written);
  r.metrics["start_purge"] = PurgeJson(purge, purge_options.enabled);
  r.warnings = run.frames.warnings;
  for (std::size_t f = 0; f < run.sources.size(); ++f)
    if (std::find(run.sources.begin(), run.sources.begin() + static_cast<long>(f),
                  run.sources[f]) == run.sources.begin() + static_cast<long>(f))
      for (const std::string& w : run.sources[f]->Warnings()) r.warnings.push_back(w);
  r.metrics["warnings"] = r.warnings;
  r.metrics["seconds"] = SecondsSince(started);
  return r;
}

}  // namespace

bool UsesSeveralTools(const Toolpath& path) {
  const std::uint32_t used = path.ToolsUsed();
  return (used & (used - 1)) != 0;
}

PaintColors MakePaintColors(const Toolpath& path, const std::vector<std::string>& color_entries) {
  PaintColors c;
  c.frames = FindObjectFrames(path);
  c.specs = FrameColorSpecs(c.frames, color_entries);
  ToolContext tools{ToolColorsOf(path.text), path.ToolsUsed()};
  for (std::size_t f = 0; f < c.frames.frames.size(); ++f)
    c.sources.push_back(MakeColorSource(c.specs[f], c.frames.frames[f].box, tools));
  return c;
}

PaintResult Paint(const Toolpath& path, const PaintColors& colors, const GamutMap& gamut,
                  const std::vector<std::string>& material_names, const VolumeNozzle& nozzle,
                  const PaintSettings& settings, const PaintProgressFn& progress) {
  std::vector<const ColorSource*> sources;
  for (const auto& s : colors.sources) sources.push_back(s.get());
  return PaintFrames({path, colors.frames, sources, colors.specs}, gamut, material_names, nozzle,
                     settings, progress);
}

PaintResult Paint(const Toolpath& path, const ColorSource& source, const GamutMap& gamut,
                  const std::vector<std::string>& material_names, const VolumeNozzle& nozzle,
                  const PaintSettings& settings, const PaintProgressFn& progress) {
  const ObjectFrames frames = FindObjectFrames(path);
  const std::vector<const ColorSource*> sources(frames.frames.size(), &source);
  const std::vector<std::string> specs;
  return PaintFrames({path, frames, sources, specs}, gamut, material_names, nozzle, settings,
                     progress);
}

std::string LayerPlotSvg(const std::vector<PaintScore>& scores) {
  constexpr int kW = 640, kH = 360, kL = 56, kR = 16, kT = 28, kB = 40;
  std::size_t layers = 0;
  double top = 1;
  for (const PaintScore& s : scores) {
    layers = std::max(layers, s.layer_de76.size());
    for (double v : s.layer_de76)
      if (std::isfinite(v)) top = std::max(top, v);
  }
  top *= 1.1;
  const char* palette[] = {"#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e"};
  auto x = [&](std::size_t l) {
    return kL + (kW - kL - kR) * (layers > 1 ? double(l) / double(layers - 1) : 0.5);
  };
  auto y = [&](double v) { return kT + (kH - kT - kB) * (1 - v / top); };
  std::string svg = fmt::format(
      "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{}\" height=\"{}\" "
      "font-family=\"sans-serif\" font-size=\"12\">\n<rect width=\"100%\" height=\"100%\" "
      "fill=\"white\"/>\n<text x=\"{}\" y=\"18\">mean CIEDE76 of the visible steps per "
      "layer</text>\n"
      "<line x1=\"{}\" y1=\"{}\" x2=\"{}\" y2=\"{}\" stroke=\"black\"/>\n"
      "<line x1=\"{}\" y1=\"{}\" x2=\"{}\" y2=\"{}\" stroke=\"black\"/>\n"
      "<text x=\"{}\" y=\"{}\" text-anchor=\"middle\">layer (0 to {})</text>\n"
      "<text x=\"4\" y=\"{}\">{:.1f}</text><text x=\"4\" y=\"{}\">0</text>\n",
      kW, kH, kL, kL, kT, kL, kH - kB, kL, kH - kB, kW - kR, kH - kB, (kL + kW - kR) / 2, kH - 10,
      layers ? layers - 1 : 0, kT + 4, top, kH - kB);
  for (std::size_t k = 0; k < scores.size(); ++k) {
    std::string points;
    for (std::size_t l = 0; l < scores[k].layer_de76.size(); ++l) {
      const double v = scores[k].layer_de76[l];
      if (!std::isfinite(v)) continue;
      points += fmt::format("{:.1f},{:.1f} ", x(l), y(v));
    }
    const char* c = palette[k % std::size(palette)];
    svg += fmt::format(
        "<polyline fill=\"none\" stroke=\"{}\" stroke-width=\"1.5\" points=\"{}\"/>\n", c, points);
    svg += fmt::format("<text x=\"{}\" y=\"{}\" fill=\"{}\">{} (mean {:.2f})</text>\n", kW - 200,
                       kT + 16 * (k + 1), c, scores[k].planner, scores[k].de76_mean);
  }
  svg += "</svg>\n";
  return svg;
}

}  // namespace fusedep
