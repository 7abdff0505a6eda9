// What the two training phases (imitate.cpp, ppo.cpp) share: the run's printer, data and
// validation set, set up once; the crop sampler; the policy files' info; the curve files. No
// LibTorch. Internal to the learn layer.
#pragma once
#include <cstdint>
#include <filesystem>
#include <functional>
#include <string>
#include <vector>

#include "color/kubelka_munk.h"
#include "color/materials.h"
#include "learn/config.h"
#include "learn/curve.h"
#include "learn/data.h"
#include "learn/policy.h"
#include "learn/rng.h"
#include "learn/scoring.h"
#include "print/nozzle.h"

namespace fusedep::learn {

// The printer, data and validation set of a run.
struct TrainingSetup {
  // Loads the materials and validates the configuration (its materials count and the
  // observation's delay filled in); throws Error for either.
  explicit TrainingSetup(const TrainConfig& config_in);

  // Builds (or loads) the gamut table, the training images and the validation crops and scores
  // the naive and shift-rule baselines on them, calling `stage` before each long step. Throws
  // Error when no image is large enough for a crop.
  void LoadData(const std::function<void(const std::string&)>& stage);

  Materials materials;
  TrainConfig config;
  std::string config_json;  // TrainConfigToJson(config): config.json and every checkpoint
  KubelkaMunk km;
  NozzleParams nozzle;
  Dataset data;
  std::vector<std::int64_t> usable;  // images at least a crop in size
  std::vector<Crop> validation;      // each with its nozzle (DrawNozzle from the crop's seed)
  Score naive, shift, delay;         // the baselines on the validation crops

  // A nozzle of the configured range (TrainConfig::Range): `nozzle` itself without drawing when
  // the range is one nozzle, else xi uniform and the delay a uniform integer (two draws).
  NozzleParams DrawNozzle(Rng& rng) const;
};

// Where a training crop was cut from.
struct CropPlace {
  std::int64_t image = 0;
  std::int32_t x0 = 0, y0 = 0;
};

// Draws a crop of the configured size (an image among the usable ones, then its corner: three
// draws from `rng`, in that order, then its nozzle: DrawNozzle) and cuts it into `out`.
CropPlace SampleCrop(const TrainingSetup& setup, Rng& rng, Crop& out);

// The info of a policy file written by training, with `summary` (JSON text) as its summary.
PolicyInfo TrainedPolicyInfo(const TrainingSetup& setup, std::string summary);

// A panel of a validation metric against training progress: the policy's series and the naive,
// shift-rule and delay baselines as dashed lines from x = 0 to `x1`.
CurvePanel ValidationPanel(std::string title, std::string x_label, std::string y_label,
                           CurveSeries policy, double naive, double shift, double delay, double x1);

// Writes a curve's two files into `dir` atomically: STEM.csv (`csv`) and STEM.svg (the panels).
void WriteCurveFiles(const std::filesystem::path& dir, const std::string& stem,
                     const std::string& csv, const std::vector<CurvePanel>& panels);

}  // namespace fusedep::learn
