// Scoring a mixed G-code file, whoever wrote it: read the mix in force along the extruded volume
// (file_mixes.h), simulate the chamber with the volume nozzle model, and score what it deposits
// on the visible steps against the colour source (when one is given) and against the file's own
// commanded mixes (how far the lag moves the colour from what the file asked for).
//
// The steps are paint's: the same resampling (resample.h), visibility weights, gamut-mapped
// targets and scoring function (ScorePlan), so scoring the file `paint` wrote reproduces paint's
// figures up to what writing changed: each written mix is its run's mean, within the merge
// tolerance of every step's command, rounded to the printer's mix decimals (docs/score.md).
#pragma once
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "color/gamut.h"
#include "color/kubelka_munk.h"
#include "image/image.h"
#include "paint/color_source.h"
#include "paint/nozzle_units.h"
#include "paint/paint.h"
#include "paint/toolpath.h"
#include "paint/visibility.h"

namespace fusedep {

struct ScoreSettings {
  Visibility visibility = DefaultVisibility();
  double step_volume = 0;  // as PaintSettings::step_volume (0: the same default as paint)
  std::optional<GcodeFlavor> flavor;                   // empty: the file's mix commands say
  GcodeFlavor fallback_flavor = GcodeFlavor::kMarlin;  // for files with T-codes only
  int rrf_tool = 0;                                    // the mixing tool config.g defines (RRF)
  double filament_diameter = 1.75;                     // mm
  int preview_px = 360;
  int threads = 0;
};

struct ScoreResult {
  Image preview;            // columns: target (with a source), commanded, deposit; rows: two views
  std::string plot_svg;     // per-layer visible CIEDE76 against the source and the commands
  std::string deposit_csv;  // one row per step (docs/score.md)
  nlohmann::json metrics;
};

// Scores a file. `source` may be null (then no target and no gamut are needed); with a source,
// `gamut` must be the table of the materials `km` models. Throws Error for a file that sets no
// mix or whose mix commands the firmware would refuse (naming the line), and for bad settings.
ScoreResult ScoreGcode(const Toolpath& path, const ColorSource* source, const GamutMap* gamut,
                       const KubelkaMunk& km, const std::vector<std::string>& material_names,
                       const VolumeNozzle& nozzle, const ScoreSettings& settings,
                       const PaintProgressFn& progress = {});

}  // namespace fusedep
