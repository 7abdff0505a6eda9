// The sublayer planners: CMY gamut map, strata under the linear (or superposition) model.
#include "control/sublayer_planner.h"

#include <fmt/format.h>

#include <chrono>

#include "color/color_space.h"
#include "color/delta_e.h"
#include "color/gamut.h"
#include "color/materials.h"
#include "print/path.h"
#include "print/simulate.h"
#include "util/error.h"

namespace fusedep {
namespace {

class SublayerPlanner : public Planner {
 public:
  explicit SublayerPlanner(bool superposed) : superposed_(superposed) {}
  std::string name() const override { return superposed_ ? "sublayer-superposed" : "sublayer"; }

  void Prepare(const PlanContext& context) override {
    if (!context.materials) throw Error(fmt::format("planner '{}': no materials", name()));
    const Materials cmy = SublayerMaterials(*context.materials);  // Error without C, M, Y
    optics_ = cmy.optics;
    layer_height_mm_ = context.layer_height_mm;
    const auto since = std::chrono::steady_clock::now();
    gamut_ = context.load_gamut(cmy);
    if (context.stage)
      context.stage(
          "cmy_gamut_table",
          std::chrono::duration<double>(std::chrono::steady_clock::now() - since).count());
  }

  PrintPlan PlanPrint(const PlanInput& input) override {
    if (!input.job) throw Error(fmt::format("planner '{}': no job", name()));
    Validate(*input.job);
    if (!input.image || !input.image->image || !input.image->path)
      throw Error(
          fmt::format("planner '{}' plans the pixels of an image; this job has none", name()));
    if (!gamut_) throw Error(fmt::format("planner '{}': not prepared", name()));
    const Image& source = *input.image->image;
    const Path& path = *input.image->path;
    if (path.steps() != input.job->steps() || path.width() != source.width ||
        path.height() != source.height)
      throw Error(fmt::format("planner '{}': the image and the job disagree in size", name()));
    if (input.progress) input.progress(0.0, "");
    const KubelkaMunk& km = gamut_->km();
    auto strata = std::make_shared<StratifiedPlan>(StratifiedPlan{{},
                                                                  {},
                                                                  {},
                                                                  0,
                                                                  {superposed_, layer_height_mm_},
                                                                  optics_,
                                                                  Superposition(km, optics_),
                                                                  LinearMixing(km)});
    const Mixtures mixtures = MapIntoCmy(source, *strata);
    const std::vector<float> weight = path.ToRasterOrder(input.job->weight, 1);
    std::vector<double> target_linear(source.Pixels() * 3);
    km.Reflectance(std::span<const double>(mixtures.w), std::span<double>(target_linear));
    // The plan, under the method's own linear model; the variant then re-plans the thicknesses
    // under the superposition model.
    strata->plan =
        PlanSublayers(target_linear, source.width, source.height, strata->linear, weight);
    if (superposed_)
      PlanSuperposedThicknesses(strata->plan, target_linear, strata->superposition,
                                layer_height_mm_);
    if (input.progress) input.progress(1.0, "");
    PrintPlan plan;
    plan.strata = std::move(strata);
    return plan;
  }

 private:
  // The CMY target: each colour mapped into the true (Kubelka-Munk) CMY gamut first; counts the
  // pixels that were out of it. Returns the CMY mixtures (raster order).
  Mixtures MapIntoCmy(const Image& source, StratifiedPlan& s) const {
    GamutMapped mapped = gamut_->Map(source);
    s.cmy_target = QuantizeSrgb(mapped.srgb, source.width, source.height);
    for (std::size_t p = 0; p < source.Pixels(); ++p) {
      const color::Vec3<double> given = color::SrgbToLab(color::Vec3<double>{
          source.rgb[3 * p] / 255.0, source.rgb[3 * p + 1] / 255.0, source.rgb[3 * p + 2] / 255.0});
      const color::Vec3<double> got{mapped.lab[3 * p], mapped.lab[3 * p + 1],
                                    mapped.lab[3 * p + 2]};
      if (color::DeltaE76(given, got) > kOutOfGamutDeltaE) ++s.out_of_gamut;
    }
    s.cmy_lab = std::move(mapped.lab);
    return std::move(mapped.mixtures);
  }

  bool superposed_;
  std::shared_ptr<const GamutMap> gamut_;
  LayerOptics optics_;
  double layer_height_mm_ = 0;
};

}  // namespace

std::unique_ptr<Planner> MakeSublayerPlanner(const ControllerOptions&) {
  return std::make_unique<SublayerPlanner>(false);
}

std::unique_ptr<Planner> MakeSuperposedSublayerPlanner(const ControllerOptions&) {
  return std::make_unique<SublayerPlanner>(true);
}

}  // namespace fusedep
