// `fusedep print IMAGE -o DIR`: plan the feed rates for an image, simulate and score the print,
// and write the target, the simulated print, the feed rates, G-code and metrics.
#include <fmt/format.h>
#include <fmt/ranges.h>

#include <chrono>
#include <cmath>
#include <exception>
#include <future>
#include <limits>
#include <nlohmann/json.hpp>
#include <vector>

#include "cli/common.h"
#include "cli/progress.h"
#include "control/controller.h"
#include "fusedep/version.h"
#include "print/feedrates.h"
#include "print/gcode.h"
#include "print/printer.h"
#include "print/simulate.h"
#include "util/error.h"
#include "util/files.h"

namespace fusedep::cli {

namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

double Seconds(Clock::time_point since) {
  return std::chrono::duration<double>(Clock::now() - since).count();
}

// A finite number, or null in JSON (PSNR of identical images is +infinity; SSIM of an image
// smaller than its window is undefined).
nlohmann::json Number(double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(); }

}  // namespace

PreparedTarget PrepareTarget(const Image& source, const GamutMap& gamut,
                             const NozzleParams& nozzle) {
  const GamutMapped mapped = gamut.Map(source);
  PreparedTarget t;
  t.path = std::make_unique<Path>(Path::Serpentine(source.width, source.height));
  const KubelkaMunk& km = gamut.km();
  t.target = QuantizeSrgb(mapped.srgb, source.width, source.height);
  t.job.path = t.path.get();
  t.job.km = &km;
  t.job.nozzle = nozzle;
  t.job.target_lab = t.path->ToPathOrder(mapped.lab, 3);
  t.job.inverse.materials = km.materials();
  t.job.inverse.w = t.path->ToPathOrder(mapped.mixtures.w, km.materials());
  return t;
}

PrintedTarget PrintTarget(const PreparedTarget& t, Controller& controller,
                          const ControllerProgressFn& progress, bool score) {
  PrintedTarget p;
  auto since = Clock::now();
  p.commands = controller.Plan(t.job, progress);
  p.plan_seconds = Seconds(since);
  since = Clock::now();
  const Canvas canvas = Simulate(*t.path, p.commands, *t.job.km, t.job.nozzle, 0, kSrgbOnly);
  p.print = QuantizeSrgb(canvas.srgb, canvas.width, canvas.height);
  p.simulate_seconds = Seconds(since);
  if (score) ScoreTarget(t, p);
  return p;
}

void ScoreTarget(const PreparedTarget& t, PrintedTarget& p) {
  const auto since = Clock::now();
  p.scores = ScoreImages(t.target, p.print);
  p.score_seconds = Seconds(since);
}

PrintResult PrintImage(const PrintArgs& a) {
  const auto start = Clock::now();
  PrintResult r;
  const Image source = LoadTargetImage(a.image, a.width);
  const Materials materials = LoadMaterialsOption(a.common);
  CheckNozzle(a.nozzle, materials);
  const fs::path printer_file = a.printer.empty() ? DefaultPrinterPath() : fs::path(a.printer);
  const PrinterDescription printer = LoadPrinter(printer_file);
  const GcodeFlavor flavor =
      a.gcode_flavor.empty() ? printer.flavor : ParseGcodeFlavor(a.gcode_flavor);
  auto controller = MakeController(a.controller, a.controller_options);
  if (printer.bed_size) {  // fail before the work, not after it
    const double x = printer.origin[0] + source.width * printer.pixel_pitch;
    const double y = printer.origin[1] + source.height * printer.pixel_pitch;
    if (x > (*printer.bed_size)[0] || y > (*printer.bed_size)[1])
      throw Error(fmt::format(
          "{}: a {}x{} px print at {} mm a pixel reaches X{:.1f} Y{:.1f}, outside the {} x {} mm "
          "bed; print smaller (--width) or use a printer file with a smaller pixel_pitch",
          printer_file.string(), source.width, source.height, printer.pixel_pitch, x, y,
          (*printer.bed_size)[0], (*printer.bed_size)[1]));
  }

  nlohmann::json stages;  // wall seconds of each stage, for metrics.json
  auto since = start;     // "load" covers reading the image, materials and printer files
  auto stage = [&stages, &since](const char* name) {
    stages[name] = Seconds(since);
    since = Clock::now();
  };
  stage("load");
  const GamutMap gamut = LoadGamut(materials, a.common);
  stage("gamut_table");
  // The same two stages as `fusedep eval`, so both report the same numbers.
  const PreparedTarget target = PrepareTarget(source, gamut, a.nozzle);
  stage("gamut_map");
  PrintedTarget p = PrintTarget(target, *controller, a.progress, /*score=*/false);
  stages["plan"] = p.plan_seconds;
  stages["simulate"] = p.simulate_seconds;
  since = Clock::now();
  const Path& path = *target.path;
  const Mixtures& commands = p.commands;

  // Everything that can fail on the inputs is checked before anything is written, so that such a
  // failure leaves no output: the G-code layer is validated and planned here (the feed-rate CSV
  // has nothing left to check).
  const GcodeLayer gcode(printer, path, commands, materials.Names(), flavor);
  stage("gcode_plan");

  // The four large outputs are independent: each is written (atomically) by its own task while
  // this thread scores the print; metrics.json, which needs the scores, comes last. The CSV and
  // the G-code go to their files in pieces, never whole in memory. Each task's own seconds are
  // recorded; they overlap, so "outputs" is the wall time of the whole phase.
  const fs::path dir = a.output;
  {
    std::error_code ignored;  // a failure here is reported by the writes themselves
    fs::create_directories(dir, ignored);
  }
  const std::vector<std::string> names = materials.Names();
  auto timed = [](auto&& write) {
    return [write] {
      const auto t0 = Clock::now();
      write();
      return Seconds(t0);
    };
  };
  std::vector<std::pair<const char*, std::future<double>>> tasks;
  auto launch = [&](const char* name, auto&& write) {
    tasks.emplace_back(name, std::async(std::launch::async, timed(write)));
  };
  launch("write_feedrates_csv", [&] {
    WriteTextAtomically(dir / "feedrates.csv", [&](const TextSink& sink) {
      WriteFeedRatesCsv(path, commands, names, sink);
    });
  });
  launch("write_gcode", [&] {
    WriteTextAtomically(dir / "print.gcode", [&](const TextSink& sink) { gcode.Write(sink); });
  });
  launch("write_target_png", [&] { SavePng(dir / "target.png", target.target); });
  launch("write_print_png", [&] { SavePng(dir / "print.png", p.print); });
  std::exception_ptr failure;
  try {
    ScoreTarget(target, p);
  } catch (...) {
    failure = std::current_exception();
  }
  for (auto& [name, task] : tasks) {  // every task is waited for before anything is rethrown
    try {
      stages[name] = task.get();
    } catch (...) {
      if (!failure) failure = std::current_exception();
    }
  }
  if (failure) std::rethrow_exception(failure);
  stages["metrics"] = p.score_seconds;
  stage("outputs");

  r.plan_seconds = p.plan_seconds;
  r.target = target.target;
  r.print = std::move(p.print);
  r.psnr = p.scores.psnr;
  r.ssim = p.scores.ssim;  // NaN (null in JSON) for prints under 11 px
  r.de76 = p.scores.de76;
  r.de2000 = p.scores.de2000;
  r.width = source.width;
  r.height = source.height;
  r.seconds = Seconds(start);  // everything but writing metrics.json itself
  nlohmann::json m;
  m["image"] = a.image;
  m["controller"] = a.controller;
  m["width"] = r.width;
  m["height"] = r.height;
  m["psnr"] = Number(r.psnr);
  m["ssim"] = Number(r.ssim);
  m["de76"] = r.de76;
  m["de2000"] = r.de2000;
  m["seconds"] = r.seconds;
  m["plan_seconds"] = r.plan_seconds;
  m["stage_seconds"] = stages;
  m["nozzle"] = {{"xi", a.nozzle.xi},
                 {"delay", a.nozzle.delay},
                 {"default_mixture", ResolvedDefaultMixture(a.nozzle, materials.size())}};
  m["materials"] = {{"file", materials.source},
                    {"name", materials.name},
                    {"names", materials.Names()},
                    {"hash", fmt::format("{:016x}", materials.hash)}};
  m["printer"] = {{"file", printer_file.string()}, {"gcode_flavor", GcodeFlavorName(flavor)}};
  m["path"] = path.name();
  m["metrics_on"] = "target.png vs print.png (8-bit sRGB / 255)";
  m["fusedep_version"] = kVersion;
  WriteFileAtomically(dir / "metrics.json", m.dump(2) + "\n");
  return r;
}

namespace {

void RunPrint(const PrintArgs& a) {
  ApplyThreads(a.common.threads);
  const PrintResult r = PrintImage(a);
  fmt::print(
      "{}: {} controller, {}x{} px: PSNR {:.2f} dB, SSIM {:.4f}, DeltaE76 {:.2f}, "
      "DeltaE2000 {:.2f} ({:.2f} s)\n",
      a.output, a.controller, r.width, r.height, r.psnr, r.ssim, r.de76, r.de2000, r.seconds);
  fmt::print("  wrote target.png, print.png, feedrates.csv, print.gcode, metrics.json\n");
}

}  // namespace

void RegisterPrintCommand(CLI::App& app) {
  auto args = std::make_shared<PrintArgs>();
  CLI::App* cmd = app.add_subcommand(
      "print", "Plan the feed rates for an image, simulate and score the print, write G-code");
  cmd->add_option("IMAGE", args->image, "Target image (PNG or JPEG)")->required();
  cmd->add_option("-o,--output", args->output, "Output folder")->capture_default_str();
  cmd->add_option("--controller", args->controller,
                  "learned, optimal, delay, naive or sublayer (see README)")
      ->capture_default_str();
  cmd->add_option("--width", args->width, "Print at this width in pixels (default: the image's)")
      ->check(CLI::PositiveNumber);
  cmd->add_option("--printer", args->printer,
                  "Printer description (JSON); default: " + DefaultPrinterPath().string());
  cmd->add_option("--gcode-flavor", args->gcode_flavor,
                  "marlin or rrf: overrides the printer file's gcode_flavor");
  AddNozzleOptions(cmd, args->nozzle);
  AddControllerOptions(cmd, args->controller_options);
  AddCommonOptions(cmd, args->common);
  cmd->callback([args] {
    PrintArgs a = *args;
    // A bar only for controllers that take a while (reported after the first half second).
    std::unique_ptr<ProgressBar> bar;
    const auto started = Clock::now();
    a.progress = [&bar, &a, started](double fraction, const std::string& note) {
      if (!bar && Seconds(started) < 0.5) return;
      if (!bar) bar = std::make_unique<ProgressBar>(a.controller + " controller", 1.0, "");
      bar->Update(fraction, note);
    };
    RunPrint(a);
  });
}

}  // namespace fusedep::cli
