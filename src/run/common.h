// What the pipelines share: the options every job takes, how a job reports to its front-end, and
// the loading steps (materials, gamut table, image, printer).
#pragma once
#include <filesystem>
#include <functional>
#include <memory>
#include <string>

#include "color/gamut.h"
#include "color/materials.h"
#include "image/image.h"
#include "print/nozzle.h"

namespace fusedep::run {

struct CommonOptions {
  std::string materials;  // empty: the default materials file
  std::string cache_dir;  // empty: DefaultCacheDir()
  int threads = 0;        // 0: all cores
  int lut_grid = GamutOptions{}.grid;
};

// One report of a long task's progress, for a front-end to draw (a bar, a log line).
struct ProgressEvent {
  std::string task;   // a stable key: "gamut table", "plan", "eval"
  std::string label;  // what to call it, e.g. "delay controller"
  double done = 0, total = 1;
  std::string unit;       // of done and total ("nodes", "prints"; empty: a fraction)
  std::string note;       // may be empty
  bool finished = false;  // the last report of this task
};

// How a job reports while it runs. The library never prints: every line for the user comes
// through here. Any of them may be empty. Calls come from the job's thread, except `progress`
// of planners that work in parallel, whose calls are serialised.
struct Callbacks {
  std::function<void(const ProgressEvent&)> progress;
  std::function<void(const std::string&)> message;  // a line of information
  std::function<void(const std::string&)> warning;  // a line the user should act on

  void Progress(const ProgressEvent& e) const {
    if (progress) progress(e);
  }
  void Message(const std::string& line) const {
    if (message) message(line);
  }
  void Warning(const std::string& line) const {
    if (warning) warning(line);
  }
};

Materials LoadMaterialsOption(const CommonOptions& options);
// Validates the nozzle options against the materials (Error naming the bad option).
void CheckNozzle(const NozzleParams& nozzle, const Materials& materials);
// The gamut table for these materials: from the cache, or built (reported as the task
// "gamut table"); a rebuilt or unusable cache is a warning.
GamutMap LoadGamut(const Materials& materials, const CommonOptions& options,
                   const Callbacks& callbacks);
// Loads an image and, when width > 0, resizes it to that width.
Image LoadTargetImage(const std::string& path, int width);
// The default printer description, data/printers/mixing-5.json.
std::filesystem::path DefaultPrinterPath();
// The printer file a --printer value names: the default when empty; data/printers/VALUE.json when
// VALUE is a bare name (no '/', no ".json") and no file VALUE exists; else VALUE as a path.
std::filesystem::path PrinterPath(const std::string& value);

}  // namespace fusedep::run
