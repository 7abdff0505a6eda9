// The eval job (run/eval_job.h): planners, images, one print per pair, the report's files.
#include "run/eval_job.h"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <algorithm>
#include <cctype>
#include <chrono>
#include <filesystem>
#include <memory>
#include <new>
#include <nlohmann/json.hpp>
#include <optional>
#include <set>

#include "control/sublayer.h"
#include "eval/figures.h"
#include "eval/metrics.h"
#include "print/printer.h"
#include "print/simulate.h"
#include "run/pipeline.h"
#include "util/clock.h"
#include "util/error.h"
#include "util/files.h"
#include "util/json.h"

namespace fusedep::run {
namespace {

namespace fs = std::filesystem;

std::string Trim(const std::string& s) {
  const auto b = s.find_first_not_of(" \t");
  if (b == std::string::npos) return "";
  return s.substr(b, s.find_last_not_of(" \t") - b + 1);
}

// Files of an images folder that are documentation, not images: skipped without a report.
bool IsDocumentation(const std::string& filename) {
  std::string lower = filename;
  for (char& c : lower) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  for (const char* prefix : {"license", "licence", "readme"})
    if (lower.rfind(prefix, 0) == 0) return true;
  return false;
}

// A name for file names and anchors: letters, digits, '-' and '_' kept, the rest '_'; made
// unique by a numeric suffix.
std::string UniqueName(const fs::path& file, std::set<std::string>& taken) {
  std::string base = file.stem().string();
  for (char& c : base)
    if (!std::isalnum(static_cast<unsigned char>(c)) && c != '-' && c != '_') c = '_';
  if (base.empty()) base = "image";
  std::string name = base;
  for (int k = 2; taken.count(name); ++k) name = fmt::format("{}-{}", base, k);
  taken.insert(name);
  return name;
}

// LoadImage's messages start with the path; a report line names the file once.
std::string Reason(const std::string& message, const fs::path& file) {
  const std::string prefix = file.string() + ": ";
  return message.rfind(prefix, 0) == 0 ? message.substr(prefix.size()) : message;
}

struct EvalImage {
  fs::path file;
  std::string name;
  Image source;  // resized to --width
};

struct EvalPlanner {
  std::string name;
  std::unique_ptr<Planner> planner;  // prepared
};

std::vector<float> UnitFloat(const Image& img) {
  std::vector<float> out(img.rgb.size());
  for (std::size_t i = 0; i < out.size(); ++i) out[i] = img.rgb[i] / 255.0f;
  return out;
}

// What every image of an evaluation is printed with.
struct EvalContext {
  const EvalOptions& options;
  const Callbacks& callbacks;
  std::vector<EvalPlanner> planners;
  double layer_height_mm = 0;  // the printer's
  LayerOptics optics;          // the materials'
};

// The planners asked for, each made and prepared: a typo fails before any work; one this build
// cannot make, or that cannot plan for these materials, is reported and counted in `skipped`.
std::vector<EvalPlanner> MakeEvalPlanners(const EvalOptions& a, const Materials& materials,
                                          double layer_height_mm, const Callbacks& callbacks,
                                          EvalReport& report, int& skipped) {
  std::vector<EvalPlanner> planners;
  for (const std::string& name : ParsePlannerList(a.planners)) {
    try {
      std::unique_ptr<Planner> planner = MakePlanner(name, a.planner_options);
      planner->Prepare(MakePlanContext(materials, layer_height_mm, a.common, callbacks));
      planners.push_back({name, std::move(planner)});
      report.controllers.push_back(name);
    } catch (const Error& e) {
      if (!IsKnownPlanner(name)) throw;
      callbacks.Message(fmt::format("eval: controller '{}' skipped: {}", name, e.what()));
      report.unavailable_controllers.push_back({name, e.what()});
      ++skipped;
    }
  }
  if (planners.empty())
    throw Error(fmt::format("none of the controllers {} is available in this build (available: {})",
                            a.planners, fmt::join(PlannerNames(), ", ")));
  return planners;
}

// The images: every file of the folder but hidden and documentation files, in name order, each
// resized to --width; files that are not colour images are reported and counted in `skipped`.
std::vector<EvalImage> LoadEvalImages(const EvalOptions& a, const Callbacks& callbacks,
                                      EvalReport& report, int& skipped) {
  const fs::path images_dir = a.images;
  std::vector<fs::path> files;
  for (const fs::directory_entry& e : fs::directory_iterator(images_dir)) {
    const std::string filename = e.path().filename().string();
    if (filename.empty() || filename[0] == '.' || IsDocumentation(filename)) continue;
    if (e.is_directory()) continue;
    files.push_back(e.path());
  }
  std::sort(files.begin(), files.end());
  std::vector<EvalImage> images;
  std::set<std::string> taken;
  for (const fs::path& file : files) {
    try {
      ImageInfo info;
      Image img = LoadImage(file, &info);
      if (info.channels < 3)
        throw Error(
            fmt::format("{}: grey-scale image ({} channel{}); the evaluation prints colour "
                        "images",
                        file.string(), info.channels, info.channels == 1 ? "" : "s"));
      if (a.width > 0) img = ResizeToWidth(img, a.width);  // as LoadTargetImage
      images.push_back({file, UniqueName(file, taken), std::move(img)});
    } catch (const Error& e) {
      const std::string reason = Reason(e.what(), file);
      callbacks.Message(fmt::format("eval: skipped {}: {}", file.string(), reason));
      report.skipped_files.push_back({file.filename().string(), reason});
      ++skipped;
    }
  }
  if (images.empty())
    throw Error(fmt::format("{}: no colour images to evaluate ({} file{} skipped)",
                            images_dir.string(), files.size(), files.size() == 1 ? "" : "s"));
  return images;
}

// --cmy-copies: after each image, its copy mapped into the CMY gamut (named NAME-cmy), whose
// colours cyan, magenta and yellow alone can make.
void AddCmyCopies(std::vector<EvalImage>& images, const GamutMap& cmy_gamut) {
  std::vector<EvalImage> with;
  std::set<std::string> taken;
  for (const EvalImage& image : images) taken.insert(image.name);
  for (EvalImage& image : images) {
    const GamutMapped mapped = cmy_gamut.Map(image.source);
    EvalImage copy{image.file, image.name + "-cmy",
                   QuantizeSrgb(mapped.srgb, image.source.width, image.source.height)};
    for (int k = 2; taken.count(copy.name); ++k)
      copy.name = fmt::format("{}-cmy-{}", image.name, k);
    taken.insert(copy.name);
    with.push_back(std::move(image));
    with.push_back(std::move(copy));
  }
  images = std::move(with);
}

// The prints' panels and error maps of one image, for its figures.
struct ImagePanels {
  std::vector<Panel> panels;
  std::vector<ErrorPanel> errors;
};

// Draws the strip with insets of the target's busiest window, and the error maps.
void DrawFigures(const EvalOptions& a, const Image& target, const std::string& name,
                 const ImagePanels& p, ImageEval& result) {
  const fs::path out = a.output;
  const int side = a.inset > 0 ? a.inset : std::max(4, std::min(result.width, result.height) / 5);
  const Region region = HighFrequencyRegion(target, side);
  result.strip_figure = "figures/" + name + "-strip.png";
  SavePng(out / result.strip_figure, ComparisonStrip(p.panels, region));
  if (p.errors.empty()) return;
  std::vector<float> all;
  for (const ErrorPanel& e : p.errors) all.insert(all.end(), e.values.begin(), e.values.end());
  result.error_scale = ErrorScaleMax(all);
  result.error_figure = "figures/" + name + "-error.png";
  SavePng(out / result.error_figure,
          ErrorStrip(p.errors, result.width, result.height, result.error_scale));
}

// One print of the image by one planner, scored against both targets.
ControllerRun PrintOne(const EvalContext& ctx, const EvalPlanner& c, const PreparedTarget& target,
                       const std::optional<Image>& cmy_target, double done, double total,
                       const std::string& note, Image& print) {
  const auto start = Clock::now();
  ControllerRun run;
  run.controller = c.name;
  PrintedTarget p = PrintTarget(target, *c.planner, [&](double fraction, const std::string&) {
    ctx.callbacks.Progress(
        {"eval", "eval", done + std::clamp(fraction, 0.0, 1.0), total, "prints", note, false});
  });
  for (const std::string& w : p.plan.warnings) ctx.callbacks.Warning(w);
  run.scores = p.scores;  // a stratified plan is scored against the same target as every row
  run.plan_seconds = p.plan_seconds;
  if (p.plan.strata) {
    run.details = StrataDetails(*p.plan.strata, *p.strata, ctx.options.nozzle);
    run.time_factor = p.plan.strata->plan.time_factor();
    run.purges = p.plan.strata->plan.purges();
  }
  print = std::move(p.print);
  run.seconds = SecondsSince(start);  // the CMY score below is not part of the planner's time
  if (cmy_target) run.cmy_scores = ScoreImages(*cmy_target, print);
  return run;
}

// Prints one image with every planner, scores the prints against both targets, and draws the
// figures into the output folder. `done` counts the prints so far, for the progress.
ImageEval EvaluateImage(const EvalContext& ctx, EvalImage& image, const GamutMap& gamut,
                        const GamutMap* cmy_gamut, double total, double& done) {
  const EvalOptions& a = ctx.options;
  ImageEval result;
  result.name = image.name;
  result.file = image.file.string();
  result.width = image.source.width;
  result.height = image.source.height;
  std::optional<Image> cmy_target;
  if (cmy_gamut)
    cmy_target = QuantizeSrgb(cmy_gamut->Map(image.source).srgb, result.width, result.height);
  const std::unique_ptr<PreparedTarget> target =
      PrepareTarget(std::move(image.source), gamut, a.nozzle, ctx.optics, ctx.layer_height_mm);
  image.source = Image{};
  const std::vector<float> target_f = UnitFloat(target->target);
  ImagePanels figures{{{"target", target->target}}, {}};
  for (const EvalPlanner& c : ctx.planners) {
    const std::string note = image.name + " / " + c.name;
    ctx.callbacks.Progress({"eval", "eval", done, total, "prints", note, false});
    try {
      Image print;
      result.runs.push_back(PrintOne(ctx, c, *target, cmy_target, done, total, note, print));
      figures.errors.push_back({c.name, DeltaE76Map(target_f, UnitFloat(print))});
      figures.panels.push_back({c.name, std::move(print)});
    } catch (const std::bad_alloc&) {
      throw;
    } catch (const std::exception& e) {  // Error, or one from a planner's library
      ctx.callbacks.Message(
          fmt::format("eval: {} failed on {}: {}", c.name, image.file.string(), e.what()));
      result.failures.push_back({c.name, e.what()});
    }
    done += 1;
    ctx.callbacks.Progress({"eval", "eval", done, total, "prints", note, false});
  }
  DrawFigures(a, target->target, image.name, figures, result);
  return result;
}

// Writes results.json, table.md, index.html and the training curve; returns table.md.
std::string WriteEvalReport(const EvalOptions& a, EvalReport& report, const fs::path& curve) {
  const fs::path out = a.output;
  if (!curve.empty()) {
    report.curve_figure = "training-curve.svg";
    report.run_dir = a.run;
    WriteFileAtomically(out / report.curve_figure, ReadFile(curve, kMaxJsonFileBytes));
  }
  const std::string table = TableMarkdown(report);
  WriteFileAtomically(out / "results.json", DumpJson(ResultsJson(report), 2) + "\n");
  WriteFileAtomically(out / "table.md", table);
  WriteFileAtomically(out / "index.html", ReportHtml(report));
  return table;
}

// How the evaluation was run, as results.json records it.
nlohmann::json EvalSettings(const EvalOptions& a, const Materials& materials,
                            const fs::path& printer_file) {
  // results.json keeps the options it has always recorded (the optimal options, now in the same
  // tree, are left out so that its format does not change).
  nlohmann::json options = ToJson(a.planner_options);
  options.erase("optimal");
  return {
      {"images", a.images},
      {"width", a.width},
      {"inset", a.inset},
      {"lut_grid", a.common.lut_grid},
      {"cmy_copies", a.cmy_copies},
      {"printer", printer_file.string()},
      {"materials",
       {{"file", materials.source},
        {"name", materials.name},
        {"hash", fmt::format("{:016x}", materials.hash)},
        {"beads", materials.optics.translucent_beads ? "translucent" : "opaque"}}},
      {"nozzle",
       {{"xi", a.nozzle.xi},
        {"delay", a.nozzle.delay},
        {"default_mixture", ResolvedDefaultMixture(a.nozzle, materials.size())}}},
      {"controller_options", options},
  };
}

// The training run's curve.svg (--run), or empty.
fs::path CurveOf(const EvalOptions& a) {
  if (a.run.empty()) return {};
  const fs::path curve = fs::path(a.run) / "curve.svg";
  if (!fs::is_regular_file(curve))
    throw Error(fmt::format("--run {}: no curve.svg in it (is it a training run folder?)", a.run));
  return curve;
}

}  // namespace

std::vector<std::string> ParsePlannerList(const std::string& list) {
  std::vector<std::string> names;
  std::size_t start = 0;
  while (start <= list.size()) {
    const std::size_t comma = std::min(list.find(',', start), list.size());
    const std::string name = Trim(list.substr(start, comma - start));
    if (name.empty()) throw Error(fmt::format("--controllers '{}': empty controller name", list));
    if (std::find(names.begin(), names.end(), name) != names.end())
      throw Error(fmt::format("--controllers '{}': '{}' is listed twice", list, name));
    names.push_back(name);
    start = comma + 1;
  }
  return names;
}

EvalResult RunEval(const EvalOptions& a, const Callbacks& callbacks) {
  const fs::path out = a.output;
  if (!fs::is_directory(a.images)) throw Error(fmt::format("--images {}: not a folder", a.images));
  const fs::path curve = CurveOf(a);
  const PrinterDescription printer = LoadPrinterOption(a.printer);
  const Materials materials = LoadMaterialsFor(a.common.materials, printer);
  CheckNozzle(a.nozzle, materials);

  EvalResult result;
  EvalReport& report = result.report;
  report.width = a.width;
  int& skipped = result.skipped;
  const double layer_height_mm = printer.layer_height;
  EvalContext ctx{a, callbacks,
                  MakeEvalPlanners(a, materials, layer_height_mm, callbacks, report, skipped),
                  layer_height_mm, materials.optics};
  bool has_cmy = true;
  for (const char* name : kSublayerPrimaries) has_cmy = has_cmy && materials.IndexOf(name) >= 0;
  if (a.cmy_copies && !has_cmy)
    throw Error(fmt::format("--cmy-copies: {} has no cyan, magenta and yellow to map into",
                            materials.source));
  std::vector<EvalImage> images = LoadEvalImages(a, callbacks, report, skipped);

  const GamutMap gamut = LoadGamut(materials, a.common, callbacks);
  std::optional<GamutMap> cmy_gamut;
  if (has_cmy) cmy_gamut.emplace(LoadGamut(SublayerMaterials(materials), a.common, callbacks));
  if (a.cmy_copies) AddCmyCopies(images, *cmy_gamut);
  report.settings = EvalSettings(a, materials, printer.file);
  fs::create_directories(out / "figures");

  const double total = static_cast<double>(images.size() * ctx.planners.size());
  double done = 0;
  for (EvalImage& image : images) {
    report.images.push_back(
        EvaluateImage(ctx, image, gamut, cmy_gamut ? &*cmy_gamut : nullptr, total, done));
    skipped += static_cast<int>(report.images.back().failures.size());
  }
  callbacks.Progress({"eval", "eval", done, total, "prints", "", true});
  result.table = WriteEvalReport(a, report, curve);
  for (const ImageEval& image : report.images)
    result.figures += !image.strip_figure.empty() + !image.error_figure.empty();
  return result;
}

}  // namespace fusedep::run
