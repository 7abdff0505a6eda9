// The print job (run/print_job.h): inputs, stages, the plan's outputs, metrics.json.
#include "run/print_job.h"

#include <fmt/format.h>

#include <chrono>
#include <cmath>
#include <exception>
#include <functional>
#include <future>
#include <nlohmann/json.hpp>
#include <optional>
#include <utility>

#include "control/sublayer_planner.h"
#include "fusedep/version.h"
#include "print/feedrates.h"
#include "print/gcode.h"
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

// Wall seconds of each stage, for metrics.json's stage_seconds.
struct Stages {
  nlohmann::json json;
  Clock::time_point since;
  // Records the time since the last mark under `name`, and starts the next stage.
  void Mark(const char* name) {
    json[name] = SecondsSince(since);
    since = Clock::now();
  }
};

// Everything read before any work: a bad file or option fails here.
struct PrintInputs {
  Image source;
  Materials materials;
  fs::path printer_file;
  PrinterDescription printer;
  GcodeFlavor flavor = GcodeFlavor::kMarlin;
  std::unique_ptr<Planner> planner;
};

PrintInputs LoadInputs(const PrintOptions& a) {
  PrintInputs in;
  in.source = LoadTargetImage(a.image, a.width);
  in.printer_file = PrinterPathOption(a.printer);
  in.printer = LoadPrinter(in.printer_file);
  ApplyMarlinMixing(in.printer, a.marlin_mixing);
  in.materials = LoadMaterialsFor(a.common.materials, in.printer);
  CheckNozzle(a.nozzle, in.materials);
  in.flavor = a.gcode_flavor.empty() ? in.printer.flavor : ParseGcodeFlavor(a.gcode_flavor);
  in.planner = MakePlanner(a.planner, a.planner_options);
  // Fail before the work, not after it: the bed, and G-code fields that would overflow.
  CheckPrintFits(in.printer, in.source.width, in.source.height, in.printer_file.string());
  return in;
}

// The thickness data of a sublayer plan: `row,col,stratum1,...` in raster order, each value a
// fraction of the layer height in the shortest form that reads back to the same double.
std::string ThicknessCsv(const SublayerPlan& plan) {
  const std::size_t k = plan.strata.rows();
  std::string csv = "row,col";
  for (std::size_t i = 0; i < k; ++i) csv += fmt::format(",stratum{}", i + 1);
  csv += "\n";
  for (int r = 0; r < plan.height; ++r)
    for (int c = 0; c < plan.width; ++c) {
      const std::size_t p = static_cast<std::size_t>(r) * plan.width + c;
      csv += fmt::format("{},{}", r, c);
      for (std::size_t i = 0; i < k; ++i) csv += fmt::format(",{}", plan.thickness[p * k + i]);
      csv += "\n";
    }
  return csv;
}

// strata.json: what each pass prints, and where the thicknesses are.
nlohmann::json StrataJson(const StratifiedPlan& s, const nlohmann::json& d,
                          const PrinterDescription& printer) {
  nlohmann::json j;
  j["method"] =
      "sublayer: the stratified baseline of Song et al. 2019 (docs/sublayer.md); each stratum "
      "is one pass over the layer with one constant mix, printed in this order";
  j["materials"] = std::vector<std::string>(kSublayerPrimaries.begin(), kSublayerPrimaries.end());
  j["width"] = s.plan.width;
  j["height"] = s.plan.height;
  j["layer_height_mm"] = printer.layer_height;
  j["thickness_file"] = "thickness.csv";
  j["thickness_units"] = "fraction of the layer height; the strata of a pixel sum to 1";
  j["strata"] = d["strata_mixtures"];
  j["time_factor"] = d["time_factor"];
  j["purges"] = d["purges"];
  j["purge_steps"] = d["purge_steps"];
  j["planning_model"] = d["planning_model"]["name"];
  j["superposition_model"] = {
      {"note",
       "each stratum a layer of its mix, h x layer_height_mm thick, the first printed on the "
       "substrate (docs/sublayer.md)"},
      {"scattering_per_mm", s.optics.scattering_per_mm},
      {"substrate_reflectance", s.optics.substrate}};
  return j;
}

// A large output written by its own task.
struct Write {
  const char* stage;  // its key in stage_seconds
  std::function<void()> run;
};

// What a print writes besides target.png, print.png and metrics.json.
struct PlanOutputs {
  std::vector<std::pair<std::string, std::string>> files;  // small files: name, content
  std::vector<Write> writes;                               // the large outputs
  std::optional<GcodeLayer> layer;  // a command sequence's G-code, validated and planned
};

// A stratified plan's files (strata.json, thickness.csv, print.gcode, all small) and its
// metrics.json fields.
void StrataOutputs(const PrintOptions& a, const PrintInputs& in, const PreparedTarget& target,
                   const PrintedTarget& p, PlanOutputs& out, nlohmann::json& m, PrintResult& r) {
  const StratifiedPlan& s = *p.plan.strata;
  const nlohmann::json d = StrataDetails(s, *p.strata, a.nozzle);
  r.strata_note = d["cmy_gamut"]["note"];
  r.strata = s.plan.strata_count();
  // The G-code drives every input of the printer's materials (black and white at 0 for the
  // CMYKW default), as the printer's mixing extruder expects one factor per input.
  Mixtures strata(s.plan.strata.rows(), in.materials.size());
  for (std::size_t k = 0; k < strata.rows(); ++k)
    for (int i = 0; i < 3; ++i)
      strata.row(k)[in.materials.IndexOf(kSublayerPrimaries[i])] = s.plan.strata.row(k)[i];
  const std::string gcode = WriteStrataGcode(in.printer, *target.path, strata, s.plan.thickness,
                                             in.materials.Names(), in.flavor, PurgeSteps(a.nozzle));
  out.files = {{"strata.json", DumpJson(StrataJson(s, d, in.printer), 2) + "\n"},
               {"thickness.csv", ThicknessCsv(s.plan)},
               {"print.gcode", gcode}};
  m["time_factor"] = d["time_factor"];
  m["purges"] = d["purges"];
  m["note"] = d["cmy_gamut"]["note"];
  m["sublayer"] = d;
}

// A command sequence's files: the feed rates and the G-code go to their files in pieces, never
// whole in memory (the G-code layer is validated and planned here, before anything is written;
// the CSV has nothing left to check).
void CommandOutputs(const fs::path& dir, const PrintInputs& in, const PreparedTarget& target,
                    const PrintedTarget& p, PlanOutputs& out, PrintResult& r) {
  const Path& path = *target.path;
  const Mixtures& commands = p.plan.commands;
  const std::vector<std::string> names = in.materials.Names();
  out.layer.emplace(in.printer, path, commands, names, in.flavor);
  out.writes.push_back({"write_feedrates_csv", [&dir, &path, &commands, names] {
                          WriteTextAtomically(dir / "feedrates.csv", [&](const TextSink& sink) {
                            WriteFeedRatesCsv(path, commands, names, sink);
                          });
                        }});
  const GcodeLayer* layer = &*out.layer;
  out.writes.push_back({"write_gcode", [&dir, layer] {
                          WriteTextAtomically(dir / "print.gcode",
                                              [&](const TextSink& sink) { layer->Write(sink); });
                        }});
  r.files = {"feedrates.csv", "print.gcode"};
}

// Runs the writes concurrently, each atomically, while this thread runs `meanwhile` (may be
// empty); records each write's seconds in `stages`; rethrows the first failure after every task
// has finished.
void RunWrites(std::vector<Write>& writes, const std::function<void()>& meanwhile,
               nlohmann::json& stages) {
  std::vector<std::pair<std::string, std::future<double>>> tasks;
  for (Write& write : writes)
    tasks.emplace_back(write.stage, std::async(std::launch::async, [&write] {
                         const auto t0 = Clock::now();
                         write.run();
                         return SecondsSince(t0);
                       }));
  std::exception_ptr failure;
  if (meanwhile) {
    try {
      meanwhile();
    } catch (...) {
      failure = std::current_exception();
    }
  }
  for (auto& [name, task] : tasks) {  // every task is waited for before anything is rethrown
    try {
      stages[name] = task.get();
    } catch (...) {
      if (!failure) failure = std::current_exception();
    }
  }
  if (failure) std::rethrow_exception(failure);
}

// metrics.json's description of the run: image, planner, size, scores, times and what it was
// printed with.
void DescribeRun(const PrintOptions& a, const PrintResult& r, const nlohmann::json& stages,
                 const PrintInputs& in, const Path& path, nlohmann::json& m) {
  m["image"] = a.image;
  m["controller"] = a.planner;
  in.planner->Describe(m);
  m["width"] = r.width;
  m["height"] = r.height;
  m["psnr"] = FiniteOrNull(r.psnr);
  m["ssim"] = FiniteOrNull(r.ssim);
  m["de76"] = r.de76;
  m["de2000"] = r.de2000;
  m["seconds"] = r.seconds;
  m["plan_seconds"] = r.plan_seconds;
  m["stage_seconds"] = stages;
  m["nozzle"] = {{"xi", a.nozzle.xi},
                 {"delay", a.nozzle.delay},
                 {"default_mixture", ResolvedDefaultMixture(a.nozzle, in.materials.size())}};
  const Materials& materials = in.materials;
  m["materials"] = {{"file", materials.source},
                    {"name", materials.name},
                    {"names", materials.Names()},
                    {"hash", fmt::format("{:016x}", materials.hash)},
                    {"beads", materials.optics.translucent_beads ? "translucent" : "opaque"}};
  m["printer"] = {{"file", in.printer_file.string()}, {"gcode_flavor", GcodeFlavorName(in.flavor)}};
  m["path"] = path.name();
  m["metrics_on"] = "target.png vs print.png (8-bit sRGB / 255)";
  m["fusedep_version"] = kVersion;
}

// The planner's progress as the task "plan".
ControllerProgressFn PlanProgress(const std::string& planner, const Callbacks& callbacks) {
  if (!callbacks.progress) return {};
  return [&callbacks, planner](double fraction, const std::string& note) {
    callbacks.Progress({"plan", planner + " controller", fraction, 1.0, "", note, false});
  };
}

}  // namespace

PrintResult RunPrint(const PrintOptions& a, const Callbacks& callbacks) {
  const auto start = Clock::now();
  PrintResult r;
  PrintInputs in = LoadInputs(a);
  Stages stages{{}, start};  // "load" covers reading the image, materials and printer files
  stages.Mark("load");
  // The planner loads what it needs (e.g. another gamut table) and refuses materials it cannot
  // plan for, before the work.
  in.planner->Prepare(MakePlanContext(in.materials, in.printer.layer_height, a.common, callbacks,
                                      [&stages](const std::string& name, double seconds) {
                                        stages.json[name] = seconds;
                                        stages.since = Clock::now();
                                      }));
  const GamutMap gamut = LoadGamut(in.materials, a.common, callbacks);
  stages.Mark("gamut_table");
  // The same two stages as the eval job, so both report the same numbers.
  const std::unique_ptr<PreparedTarget> target = PrepareTarget(
      std::move(in.source), gamut, a.nozzle, in.materials.optics, in.printer.layer_height);
  stages.Mark("gamut_map");
  r.width = target->path->width();
  r.height = target->path->height();
  // Everything that can fail on the inputs is checked before anything is written, so that such a
  // failure leaves no output. Then the large outputs are written concurrently, each atomically
  // (temporary name, then rename) by its own task, while this thread scores the print; the small
  // files, metrics.json last, follow; all are renamed at the caller's commit.
  PrintedTarget printed =
      PrintTarget(*target, *in.planner, PlanProgress(a.planner, callbacks), /*score=*/false);
  for (const std::string& w : printed.plan.warnings) callbacks.Warning(w);
  r.warnings = printed.plan.warnings;
  r.plan_seconds = printed.plan_seconds;
  nlohmann::json m;
  PlanOutputs out;
  const fs::path dir = a.output;
  const bool strata = printed.plan.strata != nullptr;
  stages.since = Clock::now();
  if (strata) {
    StrataOutputs(a, in, *target, printed, out, m, r);
    stages.Mark("csv_gcode");
  } else {
    CommandOutputs(dir, in, *target, printed, out, r);
    stages.Mark("gcode_plan");
  }
  out.writes.push_back({"write_target_png", [&] { SavePng(dir / "target.png", target->target); }});
  if (strata)
    out.writes.push_back({"write_target_cmy_png", [&] {
                            SavePng(dir / "target-cmy.png", printed.plan.strata->cmy_target);
                          }});
  out.writes.push_back({"write_print_png", [&] { SavePng(dir / "print.png", printed.print); }});
  {
    std::error_code ignored;  // a failure here is reported by the writes themselves
    fs::create_directories(dir, ignored);
  }
  std::function<void()> score;
  if (!strata) score = [&] { ScoreTarget(*target, printed); };
  RunWrites(out.writes, score, stages.json);
  if (!strata) stages.Mark("outputs");  // the concurrent phase, wall time; each write_* overlaps it

  stages.json["plan"] = r.plan_seconds;
  stages.json["simulate"] = printed.simulate_seconds;
  stages.json["metrics"] = printed.score_seconds;
  r.scores = printed.scores;
  r.target = target->target;
  r.print = std::move(printed.print);
  r.psnr = r.scores.psnr;
  r.ssim = r.scores.ssim;  // NaN (null in JSON) for prints under 11 px
  r.de76 = r.scores.de76;
  r.de2000 = r.scores.de2000;
  r.seconds = SecondsSince(start);  // everything but writing the small files and metrics.json
  DescribeRun(a, r, stages.json, in, *target->path, m);
  out.files.emplace_back("metrics.json", DumpJson(m, 2) + "\n");
  for (const auto& [name, content] : out.files) WriteFileAtomically(dir / name, content);
  for (const auto& [name, content] : out.files) r.files.push_back(name);
  return r;
}

}  // namespace fusedep::run
