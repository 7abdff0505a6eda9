// What the training phases share (training.h).
#include "learn/training.h"

#include <fmt/format.h>

#include <utility>

#include "color/gamut.h"
#include "util/error.h"
#include "util/files.h"

namespace fusedep::learn {
namespace {

Materials LoadRunMaterials(const TrainConfig& config) {
  return LoadMaterials(config.materials.empty() ? DefaultMaterialsPath()
                                                : std::filesystem::path(config.materials));
}

TrainConfig Completed(TrainConfig config, const Materials& materials) {
  config.observation.delay = config.Range().delay_max;
  config.observation.materials = materials.size();
  Validate(config);
  return config;
}

}  // namespace

TrainingSetup::TrainingSetup(const TrainConfig& config_in)
    : materials(LoadRunMaterials(config_in)),
      config(Completed(config_in, materials)),
      config_json(TrainConfigToJson(config)),
      km(materials) {
  nozzle.xi = config.xi;
  nozzle.delay = config.delay;
  Validate(nozzle, km.materials());
}

void TrainingSetup::LoadData(const std::function<void(const std::string&)>& stage) {
  stage("gamut table");
  const GamutMap gamut = GamutMap::LoadOrBuild(
      materials, GamutOptions{},
      config.gamut_cache.empty() ? DefaultCacheDir() : std::filesystem::path(config.gamut_cache));
  stage("training images");
  data = Dataset::Build(gamut, config.data_seed, config.procedural_images, config.procedural_size,
                        config.image_folders, config.folder_image_width, config.threads);
  for (std::size_t i = 0; i < data.size(); ++i)
    if (data.image(i).width >= config.crop && data.image(i).height >= config.crop)
      usable.push_back(static_cast<std::int64_t>(i));
  if (usable.empty())
    throw Error(
        fmt::format("no training image is at least {0}x{0} pixels (the crop)", config.crop));
  stage("validation crops");
  validation.assign(static_cast<std::size_t>(config.validation_crops), Crop{});
  for (int v = 0; v < config.validation_crops; ++v) {
    const std::uint64_t s = config.validation_seed * 1000003ull + static_cast<std::uint64_t>(v);
    Dataset one;
    one.Add(MapTrainingImage(gamut,
                             ProceduralImage(s, config.validation_crop, config.validation_crop),
                             fmt::format("validation-{}", s), config.threads));
    one.CutCrop(0, 0, 0, config.validation_crop, config.validation_crop, validation[v]);
    Rng nozzle_rng(s ^ 0x6e6f7a7a6c65ull);  // the crop's nozzle, from its own seed
    validation[v].nozzle = DrawNozzle(nozzle_rng);
  }
  naive = ScoreBaseline(km, validation, Baseline::kNaive);
  shift = ScoreBaseline(km, validation, Baseline::kShift);
  delay = ScoreBaseline(km, validation, Baseline::kDelay);
}

NozzleParams TrainingSetup::DrawNozzle(Rng& rng) const {
  const NozzleRange range = config.Range();
  if (range.Single()) return nozzle;  // no draw: the streams of one-nozzle runs are unchanged
  NozzleParams out = nozzle;
  out.xi = range.xi_min + (range.xi_max - range.xi_min) * rng.Uniform();
  out.delay = rng.Int(range.delay_min, range.delay_max);
  return out;
}

CropPlace SampleCrop(const TrainingSetup& setup, Rng& rng, Crop& out) {
  CropPlace place;
  place.image = setup.usable[rng.Next() % setup.usable.size()];
  const TrainingImage& img = setup.data.image(static_cast<std::size_t>(place.image));
  const int crop = setup.config.crop;
  place.x0 = rng.Int(0, img.width - crop);
  place.y0 = rng.Int(0, img.height - crop);
  setup.data.CutCrop(static_cast<std::size_t>(place.image), place.x0, place.y0, crop, crop, out);
  out.nozzle = setup.DrawNozzle(rng);
  return place;
}

PolicyInfo TrainedPolicyInfo(const TrainingSetup& setup, std::string summary) {
  PolicyInfo info;
  info.observation = setup.config.observation;
  info.network = setup.config.network;
  info.xi = setup.config.xi;
  info.range = setup.config.Range();
  info.mean_command = setup.config.mean_command;
  info.material_names = setup.materials.Names();
  info.config_json = setup.config_json;
  info.summary_json = std::move(summary);
  return info;
}

CurvePanel ValidationPanel(std::string title, std::string x_label, std::string y_label,
                           CurveSeries policy, double naive, double shift, double delay,
                           double x1) {
  auto line = [&](const char* label, const char* color, double y) {
    return CurveSeries{label, color, {0.0, x1}, {y, y}, true};
  };
  return CurvePanel{std::move(title),
                    std::move(x_label),
                    std::move(y_label),
                    {std::move(policy), line("naive", "#7f8c8d", naive),
                     line("shift rule", "#27ae60", shift), line("delay", "#8e44ad", delay)}};
}

void WriteCurveFiles(const std::filesystem::path& dir, const std::string& stem,
                     const std::string& csv, const std::vector<CurvePanel>& panels) {
  WriteFileAtomically(dir / (stem + ".csv"), csv);
  WriteFileAtomically(dir / (stem + ".svg"), CurveSvg(panels));
}

}  // namespace fusedep::learn
