// Known-value regression figures of what users get: every planner's PSNR and SSIM on fixed
// procedural images, the sublayer baseline's (a block of its own), and the shipped policy's
// quality on a fixed validation set, each re-run from the command line (one `fusedep eval` per
// block) with the arguments recorded in tests/data/regression/expected.json. The pinned figures
// were re-scored by scikit-image from the PNGs kept beside them. Regenerate after an intended
// change with
//     make regression-figures         (scripts/make-regression-figures.py; --only BLOCK)
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "eval/metrics.h"
#include "image/image.h"
#include "support/run_cli.h"
#include "support/temp_dir.h"

namespace fusedep {
namespace {

using std::filesystem::path;
using testing::Quote;

const path kSource = FUSEDEP_SOURCE_DIR;
const path kFixtures = kSource / "tests" / "data" / "regression";

// A planner's figures may move by this much before the test calls it a change: the prints are
// deterministic, so on one machine they repeat exactly; the slack covers another compiler or
// CPU flipping a few 8-bit values. A real regression (a lost dB, a broken planner) is far above.
constexpr double kPsnrSlack = 0.02;  // dB
constexpr double kSsimSlack = 2e-4;
constexpr double kDeltaESlack = 0.01;
constexpr double kOracleSlack = 1e-6;  // fusedep's metrics against scikit-image's, same PNGs

nlohmann::json Expected() {
  std::ifstream in(kFixtures / "expected.json");
  return nlohmann::json::parse(in);
}

std::vector<float> ToFloat(const Image& img) {
  std::vector<float> out(img.rgb.size());
  for (std::size_t i = 0; i < out.size(); ++i) out[i] = img.rgb[i] / 255.0f;
  return out;
}

std::string Args(const nlohmann::json& args) {
  std::string s;
  for (const auto& a : args) s += Quote(a.get<std::string>()) + " ";
  return s;
}

class CliRegressionTest : public ::testing::Test {
 protected:
  // Runs fusedep from the source folder (the recorded arguments name files relative to it).
  testing::CliResult Run(const std::string& args) const {
    return testing::RunFusedep(args, "cd " + Quote(kSource.string()) + " && FUSEDEP_CACHE_DIR=" +
                                         Quote((dir_ / "cache").string()));
  }

  // Re-runs a block's evaluation (every image with every planner of the block, in one `fusedep
  // eval`, whose figures equal `fusedep print`'s) and compares the figures with the pinned ones.
  void ExpectBlockReproduced(const nlohmann::json& block) const {
    const nlohmann::json& pinned = block["figures"];
    ASSERT_FALSE(pinned.empty());
    const path out = dir_ / "eval";
    // Without the learning layer, eval reports `learned` as unavailable and scores the others.
    bool uses_learned = false;
    for (const auto& [image, planners] : pinned.items())
      uses_learned |= planners.contains("learned");
    const bool skip_learned = uses_learned && !testing::FusedepHasLearned();
    const auto r = Run(Args(block["eval_args"]) + "-o " + Quote(out.string()));
    if (skip_learned) {
      ASSERT_EQ(r.status, 3) << r.output;
      ASSERT_NE(r.output.find(testing::kLearnedUnavailable), std::string::npos) << r.output;
    } else {
      ASSERT_EQ(r.status, 0) << r.output;
    }
    std::ifstream in(out / "results.json");
    const nlohmann::json results = nlohmann::json::parse(in);
    std::size_t compared = 0;
    for (const auto& entry : results["images"]) {
      const std::string image = entry["name"];
      for (const auto& [planner, got] : entry["results"].items()) {
        SCOPED_TRACE(image + " " + planner);
        ASSERT_TRUE(pinned.contains(image) && pinned[image].contains(planner));
        const nlohmann::json& want = pinned[image][planner];
        EXPECT_NEAR(got["psnr"].get<double>(), want["psnr"].get<double>(), kPsnrSlack);
        EXPECT_NEAR(got["ssim"].get<double>(), want["ssim"].get<double>(), kSsimSlack);
        EXPECT_NEAR(got["de76"].get<double>(), want["de76"].get<double>(), kDeltaESlack);
        ++compared;
      }
    }
    std::size_t expected = 0;
    for (const auto& [image, planners] : pinned.items())
      expected += planners.size() - (skip_learned && planners.contains("learned") ? 1 : 0);
    EXPECT_EQ(compared, expected);
  }

  // The pinned figures are fusedep's scores of the kept PNGs, and scikit-image scored the same
  // PNGs the same.
  static void ExpectBlockAgreesWithScikitImage(const nlohmann::json& block) {
    ASSERT_FALSE(block["figures"].empty());
    for (const auto& [image, planners] : block["figures"].items())
      for (const auto& [planner, pinned] : planners.items()) {
        SCOPED_TRACE(image + " " + planner);
        const Image target = LoadImage((kFixtures / pinned["target"].get<std::string>()).string());
        const Image print = LoadImage((kFixtures / pinned["print"].get<std::string>()).string());
        const std::vector<float> a = ToFloat(target), b = ToFloat(print);
        const double psnr = Psnr(a, b), ssim = Ssim(a, b, target.width, target.height);
        EXPECT_NEAR(psnr, pinned["skimage_psnr"].get<double>(), kOracleSlack);
        EXPECT_NEAR(ssim, pinned["skimage_ssim"].get<double>(), kOracleSlack);
        EXPECT_NEAR(psnr, pinned["psnr"].get<double>(), kOracleSlack);
        EXPECT_NEAR(ssim, pinned["ssim"].get<double>(), kOracleSlack);
      }
  }

  testing::TempDir dir_;
};

TEST_F(CliRegressionTest, EveryPlannerReproducesItsPinnedFigures) {
  const nlohmann::json e = Expected();
  ASSERT_EQ(e["planners"]["figures"].size(), 3u) << "bars, rings, ramp";
  for (const auto& [image, planners] : e["planners"]["figures"].items())
    for (const char* p : {"naive", "delay", "optimal", "learned"})
      EXPECT_TRUE(planners.contains(p)) << image << " " << p;
  ExpectBlockReproduced(e["planners"]);
}

TEST_F(CliRegressionTest, PinnedPlannerFiguresAreScikitImagesScores) {
  ExpectBlockAgreesWithScikitImage(Expected()["planners"]);
}

// The sublayer baseline's figures, kept apart: its appearance model is developed on its own, and
// `scripts/make-regression-figures.py --only sublayer` regenerates just this block.
TEST_F(CliRegressionTest, SublayerReproducesItsPinnedFigures) {
  const nlohmann::json e = Expected();
  ExpectBlockReproduced(e["sublayer"]);
  ExpectBlockAgreesWithScikitImage(e["sublayer"]);
}

// The shipped policy on a fixed validation set (the bundled samples at 40 px, through `eval`):
// its mean figures are pinned, and it stays well ahead of the naive baseline.
TEST_F(CliRegressionTest, ShippedPolicyKeepsItsQualityOnTheValidationSet) {
  const nlohmann::json pinned = Expected()["validation"];
  const path out = dir_ / "validation";
  const bool has_learned = testing::FusedepHasLearned();
  const auto r = Run(Args(pinned["args"]) + "-o " + Quote(out.string()));
  if (has_learned) {
    ASSERT_EQ(r.status, 0) << r.output;
  } else {
    ASSERT_EQ(r.status, 3) << r.output;
    ASSERT_NE(r.output.find(testing::kLearnedUnavailable), std::string::npos) << r.output;
  }
  std::ifstream in(out / "results.json");
  const nlohmann::json results = nlohmann::json::parse(in);
  for (const auto& [name, want] : pinned["mean"].items()) {
    if (name == "learned" && !has_learned) continue;
    SCOPED_TRACE(name);
    const auto& got = results["summary"][name];
    EXPECT_NEAR(got["psnr"]["mean"].get<double>(), want["psnr"].get<double>(), kPsnrSlack);
    EXPECT_NEAR(got["ssim"]["mean"].get<double>(), want["ssim"].get<double>(), kSsimSlack);
    EXPECT_NEAR(got["de76"]["mean"].get<double>(), want["de76"].get<double>(), kDeltaESlack);
  }
  if (!has_learned)
    GTEST_SKIP() << "no learning layer in this build: checked that learned is reported as "
                    "unavailable and the other planners' means";
  const auto& s = results["summary"];
  EXPECT_GT(s["learned"]["psnr"]["mean"].get<double>(),
            s["naive"]["psnr"]["mean"].get<double>() + 5.0);
  EXPECT_LT(s["learned"]["de76"]["mean"].get<double>(),
            0.5 * s["naive"]["de76"]["mean"].get<double>());
}

}  // namespace
}  // namespace fusedep
