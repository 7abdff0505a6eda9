// The shared fixture of the controller, simulation and optimal-controller tests: the default
// materials with a small gamut table (grid 17, built once per suite in a temporary cache), and
// print jobs made from an image through that table.
#pragma once
#include <gtest/gtest.h>

#include <filesystem>
#include <memory>
#include <string>

#include "color/gamut.h"
#include "color/kubelka_munk.h"
#include "color/materials.h"
#include "control/controller.h"
#include "control/image_job.h"
#include "image/image.h"
#include "print/path.h"
#include "support/temp_dir.h"

namespace fusedep::testing {

class SmallGamut {
 public:
  static constexpr int kGrid = 17;  // small for test speed; the default is 33

  SmallGamut()
      : materials_(LoadMaterials(DefaultMaterialsPath())),
        km_(materials_),
        gamut_(GamutMap::LoadOrBuild(materials_, Options(), cache_.path())) {}

  const Materials& materials() const { return materials_; }
  const KubelkaMunk& km() const { return km_; }
  const GamutMap& gamut() const { return gamut_; }

 private:
  static GamutOptions Options() {
    GamutOptions options;
    options.grid = kGrid;
    return options;
  }

  TempDir cache_;  // first member: made before the table is built, removed after it is freed
  Materials materials_;
  KubelkaMunk km_;
  GamutMap gamut_;
};

// The fixture of a test suite that shares one SmallGamut: made before the suite's first test,
// freed after its last. Derive the suite's fixture from it.
class SmallGamutTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    small_ = new SmallGamut;
    materials_ = &small_->materials();
    km_ = &small_->km();
    gamut_ = &small_->gamut();
  }
  static void TearDownTestSuite() {
    delete small_;
    small_ = nullptr;
  }

  inline static SmallGamut* small_ = nullptr;
  inline static const Materials* materials_ = nullptr;
  inline static const KubelkaMunk* km_ = nullptr;
  inline static const GamutMap* gamut_ = nullptr;
};

// A print job over an image, with the storage the job borrows: the gamut-mapped image and the
// serpentine path.
struct MappedJob {
  GamutMapped mapped;
  Path path = Path::Serpentine(1, 1);
  Job job;
};

// Gamut-maps `image` and puts the job in path order (targets and inverse mixtures).
inline std::unique_ptr<MappedJob> MapJob(const GamutMap& gamut, const KubelkaMunk& km,
                                         const Image& image, const NozzleParams& nozzle = {}) {
  auto p = std::make_unique<MappedJob>();
  p->mapped = gamut.Map(image);
  p->path = Path::Serpentine(image.width, image.height);
  p->job = ImageJob(p->path, p->mapped, km, nozzle);
  return p;
}

// A bundled sample image (data/samples/NAME.png) resized to `width` px.
inline Image SampleImage(const std::string& name, int width) {
  return ResizeToWidth(
      LoadImage(std::filesystem::path(FUSEDEP_SOURCE_DIR) / "data/samples" / (name + ".png")),
      width);
}

}  // namespace fusedep::testing
