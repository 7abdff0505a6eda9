// Options and steps the fusedep subcommands share: materials, gamut table, threads, images.
#pragma once
#include <CLI/CLI.hpp>
#include <cstdint>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>

#include "color/gamut.h"
#include "color/materials.h"
#include "control/controller.h"
#include "control/optimal.h"
#include "control/sublayer.h"
#include "eval/report.h"
#include "image/image.h"
#include "print/bead_appearance.h"
#include "print/nozzle.h"
#include "print/path.h"

namespace fusedep::cli {

struct CommonOptions {
  std::string materials;  // empty: the default materials file
  std::string cache_dir;  // empty: DefaultCacheDir()
  int threads = 0;        // 0: all cores
  int lut_grid = GamutOptions{}.grid;
};

// Option checks with short, exact messages (CLI11's PositiveNumber states its range with the
// limits of a double): a size in pixels, in [1, kMaxImageSide]; a path that is not empty (an
// empty -o would write into the working directory).
CLI::Validator PixelSize();
CLI::Validator NonEmptyPath();

// Adds --materials, --cache-dir, --threads and --lut-grid to a subcommand.
void AddCommonOptions(CLI::App* cmd, CommonOptions& options);

// Adds --xi, --delay and --default-mixture (the nozzle model, DESIGN.md eq. 2).
void AddNozzleOptions(CLI::App* cmd, NozzleParams& nozzle);
// Validates the nozzle options against the materials (Error naming the bad option).
void CheckNozzle(const NozzleParams& nozzle, const Materials& materials);

// Sets the worker thread count for OpenMP (and, where linked, LibTorch) from --threads.
int ApplyThreads(int threads);

Materials LoadMaterialsOption(const CommonOptions& options);

// The gamut table for these materials: from the cache, or built with a progress bar.
GamutMap LoadGamut(const Materials& materials, const CommonOptions& options);

// Loads an image and, when width > 0, resizes it to that width.
Image LoadTargetImage(const std::string& path, int width);

// The default printer description, data/printers/mixing-5.json.
std::filesystem::path DefaultPrinterPath();

// Adds the options of the controllers (--policy, --delay-feedback, and those of optimal:
// --horizon, --iterations, --tolerance, --solver) to a subcommand.
void AddControllerOptions(CLI::App* cmd, ControllerOptions& options);

// The optimal controller's options as parsed from the command line; "optimal" is registered
// (RegisterCliControllers) with a factory that reads them when the controller is made.
OptimalOptions& CliOptimalOptions();
void RegisterCliControllers();

// The controller `fusedep print` uses when none is named: the shipped learned policy
// (models/default-policy.pt), or `delay` in a build without LibTorch (-DFUSEDEP_LEARN=OFF).
#ifdef FUSEDEP_HAS_LEARN
inline constexpr const char* kDefaultController = "learned";
#else
inline constexpr const char* kDefaultController = "delay";
#endif

// `fusedep print`: its arguments, and what it computed.
struct PrintArgs {
  std::string image;
  std::string output = "out";
  std::string controller = kDefaultController;
  int width = 0;
  std::string printer;       // empty: DefaultPrinterPath()
  std::string gcode_flavor;  // empty: the printer file's
  NozzleParams nozzle;
  ControllerOptions controller_options;
  CommonOptions common;
  ControllerProgressFn progress;
};
struct PrintResult {
  int width = 0, height = 0;
  double psnr = 0, ssim = 0, de76 = 0, de2000 = 0;
  Scores scores;
  double seconds = 0, plan_seconds = 0;
  Image target, print;             // target.png and print.png
  std::vector<std::string> files;  // the other files written, in order
  int strata = 0;                  // sublayer: the number of strata (0 for other controllers)
  std::string sublayer_note;       // sublayer: how many pixels were out of the CMY gamut
};
// Runs the whole print job and writes its outputs into a.output (each file atomically, after
// everything has been computed). Metrics compare target.png with print.png.
PrintResult PrintImage(const PrintArgs& a);

// The print pipeline in two stages, which `print` and `eval` share so that both compute the same
// numbers: PrepareTarget once per image, PrintTarget once per controller.
struct PreparedTarget {
  std::unique_ptr<Path> path;  // the serpentine over the image (on the heap: job points to it)
  Image target;                // target.png: the gamut-mapped image, 8-bit sRGB
  // The controllers' job: the path, the gamut map's Kubelka-Munk model (the map must outlive
  // it), the nozzle, and in path order the gamut-mapped colours and their inverse mixtures.
  Job job;
  // How the print is seen: opaque beads, or translucent ones of the layer height (null: opaque).
  std::unique_ptr<Superposition> translucent;
  double layer_height_mm = 0;
  BeadView view() const { return {translucent.get(), layer_height_mm}; }
};
// Gamut-maps an image (already at its print size) and puts it in path order. The beads are seen
// translucent, layer_height_mm thick over the substrate, when `optics` says so.
PreparedTarget PrepareTarget(const Image& source, const GamutMap& gamut, const NozzleParams& nozzle,
                             const LayerOptics& optics, double layer_height_mm);

struct PrintedTarget {
  Mixtures commands;  // the controller's feed rates, path order
  Image print;        // print.png: the simulated deposit, 8-bit sRGB
  Scores scores;      // print vs target (ScoreImages)
  double plan_seconds = 0, simulate_seconds = 0, score_seconds = 0;
};
// Plans the target with a controller, simulates the print and, unless `score` is false (the
// caller then calls ScoreTarget itself, e.g. while it writes the other outputs), scores it
// against the target.
PrintedTarget PrintTarget(const PreparedTarget& target, Controller& controller,
                          const ControllerProgressFn& progress = {}, bool score = true);
// Fills printed.scores and printed.score_seconds.
void ScoreTarget(const PreparedTarget& target, PrintedTarget& printed);

// The stratified baseline (control/sublayer.h) in the same pipeline: it is not a Controller (its
// plan is strata and thicknesses, not a command sequence), so `print` and `eval` call this for
// the controller name kSublayerController instead of PrintTarget.
inline constexpr const char* kSublayerController = "sublayer";
// Its variant with the thicknesses planned under the superposition model
// (PlanSuperposedThicknesses).
inline constexpr const char* kSublayerSuperposedController = "sublayer-superposed";
bool IsSublayerController(const std::string& name);
// How a sublayer print is planned and seen.
struct SublayerSettings {
  bool superposed = false;       // plan the thicknesses under the superposition model
  double layer_height_mm = 0.2;  // the printer's layer height: the strata's total
};
SublayerSettings SublayerSettingsFor(const std::string& controller, double layer_height_mm);
// A colour the CMY gamut map moves by more than this (mean CIEDE76 units) was out of the gamut.
inline constexpr double kOutOfGamutDeltaE = 1.0;
struct SublayerPrinted {
  SublayerPlan plan;
  Image cmy_target;               // target-cmy.png: the image mapped into the CMY gamut
  Image print;                    // print.png: the strata superposed (StrataSuperposition)
  Scores scores;                  // print vs the target all controllers are scored against
  Scores cmy_scores;              // print vs cmy_target
  std::int64_t out_of_gamut = 0;  // pixels the CMY gamut map moved by > kOutOfGamutDeltaE
  SublayerSettings settings;
  LayerOptics optics;  // the CMY materials' (scattering per mm, substrate)
  // CIEDE76 of the strata seen under the linear model against the linear model's colour of each
  // pixel's mixture w(t): the linear plan's own accuracy, zero up to round-off (not for the
  // superposed variant, which moves the thicknesses).
  double linear_error_max = 0, linear_error_mean = 0;
  // Mean CIEDE76 between the CMY target and the linear model's colour of w(t): how far the
  // linear model's idea of the target is from the true one.
  double linear_shift_mean = 0;
  // Mean CIEDE76 against the CMY target (before 8-bit rounding) of the print as the model it was
  // planned with sees it (the linear one, or the superposition one for the variant), and as the
  // superposition model sees it.
  double planning_de76_mean = 0, superposition_de76_mean = 0;
  double plan_seconds = 0, simulate_seconds = 0, score_seconds = 0;
  // The costs and diagnostics, as metrics.json and results.json report them.
  nlohmann::json Details(const NozzleParams& nozzle) const;
};
// Maps `source` (at its print size) into the CMY gamut of `cmy_gamut` (a GamutMap of
// SublayerMaterials), plans the strata, renders them superposed and scores the print against
// `target` (target.png of PrepareTarget) and against the CMY target.
SublayerPrinted PrintSublayer(const Image& source, const GamutMap& cmy_gamut, const Image& target,
                              const LayerOptics& optics, const SublayerSettings& settings);

// Registration of each subcommand (one file each).
void RegisterGamutCommand(CLI::App& app);
void RegisterSimulateCommand(CLI::App& app);
void RegisterPrintCommand(CLI::App& app);
void RegisterEvalCommand(CLI::App& app);
void RegisterPaintCommand(CLI::App& app);
#ifdef FUSEDEP_HAS_LEARN
void RegisterTrainCommand(CLI::App& app);
void RegisterLearnedController();  // adds "learned" to the controller registry
#endif

}  // namespace fusedep::cli
