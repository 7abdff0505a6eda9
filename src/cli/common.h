// Options and steps the fusedep subcommands share: option checks, the common options, the
// planners' options, and how a job's reports are shown on the terminal.
#pragma once
#include <CLI/CLI.hpp>
#include <chrono>
#include <filesystem>
#include <map>
#include <memory>
#include <string>

#include "cli/progress.h"
#include "color/gamut.h"
#include "color/materials.h"
#include "control/controller.h"
#include "image/image.h"
#include "print/nozzle.h"
#include "run/common.h"

namespace fusedep::cli {

using run::CheckNozzle;
using run::CommonOptions;
using run::DefaultPrinterPath;
using run::LoadMaterialsOption;
using run::LoadTargetImage;

// Option checks with short, exact messages (CLI11's PositiveNumber states its range with the
// limits of a double): a size in pixels, in [1, kMaxImageSide]; a path that is not empty (an
// empty -o would write into the working directory).
CLI::Validator PixelSize();
CLI::Validator NonEmptyPath();

// Number options. CLI11's own checks let "nan" through (the option then kept its default without
// a word), stated the range of a double in 309 digits and called a word "not in range". These
// read the value whole with std::from_chars (a finite decimal number: no nan, inf, hex or text
// after it) and check its bounds, and say in one line what it must be, e.g. "--step-volume: must
// be a number > 0 and at most 10000 (mm^3), not 'nan'". `unit` (may be empty) is shown in
// brackets.
// A number in [lo, hi], or (lo, hi] with lo_open.
CLI::Validator NumberIn(double lo, double hi, const std::string& unit, bool lo_open = false);
// A number in (0, most].
CLI::Validator PositiveNumber(double most, const std::string& unit);
// A whole number in [lo, hi] (decimal digits with an optional '-': "-1" for an unsigned option
// is refused, not wrapped to 2^64 - 1).
CLI::Validator IntegerIn(std::int64_t lo, std::int64_t hi);

// The most worker threads an option may ask for (--threads of every command).
inline constexpr int kMaxThreads = 1024;

// Creates an output folder (and its parents): util/files.h's CreateOutputFolder, which throws
// Error naming it when it is a file or cannot be created.
void MakeFolder(const std::filesystem::path& dir);

// Adds --materials, --cache-dir, --threads and --lut-grid to a subcommand.
void AddCommonOptions(CLI::App* cmd, CommonOptions& options);

// Adds --xi, --delay and --default-mixture (the nozzle model, DESIGN.md eq. 2).
void AddNozzleOptions(CLI::App* cmd, NozzleParams& nozzle);

// Sets the worker thread count for OpenMP (and, where linked, LibTorch) from --threads.
int ApplyThreads(int threads);

// Adds the planners' options (--policy, --delay-feedback, and those of optimal: --horizon,
// --iterations, --tolerance, --solver) to a subcommand; they fill the one options tree.
void AddControllerOptions(CLI::App* cmd, ControllerOptions& options);

// Shows a job's reports on stderr: a progress bar per task (the planner's only once it has run
// for half a second), messages as they are, warnings prefixed "warning: ".
class TerminalReport {
 public:
  TerminalReport();
  // Callbacks that draw into this report; it must outlive the job they are given to.
  run::Callbacks callbacks();

 private:
  void Progress(const run::ProgressEvent& e);

  std::map<std::string, std::unique_ptr<ProgressBar>> bars_;
  std::chrono::steady_clock::time_point started_;
};

// The gamut table for these materials: from the cache, or built with a progress bar.
GamutMap LoadGamut(const Materials& materials, const CommonOptions& options);

// The planner `fusedep print` uses when none is named: the one that wins the evaluation (mean
// PSNR and SSIM over data/eval at 256 px; README, "Which planner"), in every build.
inline constexpr const char* kDefaultController = "optimal";

// Registration of each subcommand (one file each).
void RegisterGamutCommand(CLI::App& app);
void RegisterSimulateCommand(CLI::App& app);
void RegisterPrintCommand(CLI::App& app);
void RegisterEvalCommand(CLI::App& app);
void RegisterPaintCommand(CLI::App& app);
void RegisterScoreCommand(CLI::App& app);
void RegisterCalibrateCommand(CLI::App& app);
// The parts of `fusedep calibrate` (one file each), called by RegisterCalibrateCommand: the
// nozzle (plate, render, fit: cli/calibrate_nozzle.cpp) and the colours (swatches, colors:
// cli/calibrate_colors.cpp).
void RegisterCalibrateNozzle(CLI::App& calibrate);
void RegisterCalibrateColors(CLI::App& calibrate);
#ifdef FUSEDEP_HAS_LEARN
void RegisterTrainCommand(CLI::App& app);
#endif

}  // namespace fusedep::cli
