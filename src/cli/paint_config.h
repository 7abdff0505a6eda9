// `fusedep paint`'s options, and the options file that carries them when paint runs as a slicer's
// post-processing script (--config FILE or $FUSEDEP_PAINT_CONFIG), so that the slicer's script
// line stays short.
//
// The file is a JSON object; every key is optional and is the long option of the same name (with
// '_' for '-'): "color" (a source, or an array of sources and NAME=SOURCE entries), "planner",
// "compare", "nozzle", "printer" (a file, or a profile's name), "materials", "flavor",
// "marlin_mixing", "no_start_purge" (true or false), "visibility" (an array of feature=weight),
// "step_volume", "merge_tolerance", "preview_size", "output" (a folder for preview.png,
// layers.svg and metrics.json), "backup" (true: keep the slicer's file as FILE.bak), "threads",
// "cache_dir", and "controller" (the planners' options tree, ControllerOptions, used when no
// planner option is on the command line). An option on the command line wins over the file's.
// Relative paths (files, the output folder, and the FILE of image: and mesh: sources) are
// relative to the options file's folder. Unknown keys and bad values are errors naming the key.
#pragma once
#include <filesystem>
#include <functional>
#include <string>
#include <vector>

#include "control/controller.h"
#include "run/common.h"

namespace fusedep::cli {

struct PaintArgs {
  std::string gcode;
  std::vector<std::string> color;
  std::string output;
  std::string planner = "delay";
  std::string compare;
  std::string nozzle;
  std::string printer;
  std::string flavor;
  std::string marlin_mixing;  // --marlin-mixing: overrides the printer's Marlin mixing mode
  std::vector<std::string> visibility;
  double step_volume = 0;
  double merge_tolerance = -1;
  int preview_px = 360;
  bool no_start_purge = false;
  bool in_place = false;  // replace the G-code file (post-processing)
  bool backup = false;    // with in_place: keep the original as FILE.bak
  std::string config;     // the options file (--config, else $FUSEDEP_PAINT_CONFIG)
  ControllerOptions controller_options;
  run::CommonOptions common;
};

// The environment variable that names the options file when --config is not given.
inline constexpr const char* kPaintConfigEnv = "FUSEDEP_PAINT_CONFIG";

// Fills the options that were not given on the command line (`given("--planner")` says whether
// one was) from the options file. Throws Error naming the file and the key.
void ApplyPaintConfig(const std::filesystem::path& file,
                      const std::function<bool(const std::string& option)>& given, PaintArgs& args);

}  // namespace fusedep::cli
