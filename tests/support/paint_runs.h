// Painting real slices from tests: band images, `fusedep paint` with the naive planner (whose
// mix on a seen step is that step's colour's, so two paints of one object compare move for move)
// and the read-back every such paint must pass.
#pragma once
#include <gtest/gtest.h>

#include <array>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>

#include "image/image.h"
#include "support/painted_gcode.h"
#include "support/run_cli.h"
#include "support/slices.h"
#include "support/temp_dir.h"
#include "util/files.h"

namespace fusedep::testing {

namespace fs = std::filesystem;

// `bands` vertical bands alternating `a` and `b` (64 x 2 px: bilinear sampling blends
// neighbours over 1/64 of the width).
inline fs::path Bands(const fs::path& file, std::array<std::uint8_t, 3> a,
                      std::array<std::uint8_t, 3> b, int bands = 2) {
  Image img;
  img.width = 64;
  img.height = 2;
  img.rgb.resize(img.Pixels() * 3);
  for (int y = 0; y < img.height; ++y)
    for (int x = 0; x < img.width; ++x)
      for (int i = 0; i < 3; ++i)
        img.rgb[(static_cast<std::size_t>(y) * img.width + x) * 3 + i] =
            (x * bands / 64 % 2 == 0 ? a : b)[i];
  SavePng(file, img);
  return file;
}

inline constexpr std::array<std::uint8_t, 3> kRed{230, 40, 40}, kBlue{40, 70, 230};

// Where the gamut table is cached for every paint test.
inline std::string Env() {
  return "FUSEDEP_CACHE_DIR=" +
         Quote((fs::temp_directory_path() / "fusedep-paint-test-cache").string());
}

struct Painted {
  nlohmann::json metrics;
  testing::RunProgram program;
  std::string output;  // what fusedep printed
};

// `fusedep paint GCODE --color ... -o OUT --planner naive` with the small test nozzle; checks the
// exit status and that the painted file corresponds to the original move for move.
inline Painted PaintNaive(const fs::path& gcode, const std::string& colors, const fs::path& out) {
  const auto r = testing::RunFusedep("paint " + Quote(gcode.string()) + " " + colors + " -o " +
                                         Quote(out.string()) + " --planner naive --nozzle " +
                                         Quote(PaintData("tests/data/paint/small-nozzle.json")),
                                     Env());
  EXPECT_EQ(r.status, 0) << r.output;
  Painted p;
  p.output = r.output;
  if (r.status != 0) return p;
  p.metrics = nlohmann::json::parse(ReadFile(out / "metrics.json"));
  p.program = testing::RunGcode(ReadFile(out / "painted.gcode"), 5);
  const auto c = testing::CheckCorrespondence(testing::RunGcode(ReadFile(gcode), 5), p.program);
  EXPECT_EQ(c.pieces, p.metrics["moves_added"].get<int>());
  return p;
}

// A frame's x and y extent and its height above its floor, from metrics.json.
inline std::array<double, 5> FrameShape(const nlohmann::json& frame) {
  return {frame["lo"][0], frame["lo"][1], frame["hi"][0], frame["hi"][1],
          frame["hi"][2].get<double>() - frame["floor"].get<double>()};
}

// Expects paint `p` of an object to put the mixes of paint `plain` (of the same object sliced
// without something around it) on the object's outer walls, move for move, but near the colour
// edge at the frame's middle in x, and (with `same_height`) the same frame.
inline void ExpectSameWallMixes(const Painted& p, const Painted& plain, bool same_height = true) {
  ASSERT_TRUE(p.metrics.is_object());
  ASSERT_EQ(p.metrics["frames"].size(), 1u);
  const auto shape = FrameShape(p.metrics["frames"][0]),
             plain_shape = FrameShape(plain.metrics["frames"][0]);
  for (int i = 0; i < (same_height ? 5 : 4); ++i) EXPECT_NEAR(shape[i], plain_shape[i], 1e-6) << i;
  const auto& frame = plain.metrics["frames"][0];
  const double edge = 0.5 * (frame["lo"][0].get<double>() + frame["hi"][0].get<double>());
  const auto c = CompareWallMixes(WallMixes(p.program), WallMixes(plain.program), 0.02, edge, 1.0);
  EXPECT_GT(c.matched, 300);
  EXPECT_LT(c.differing, c.matched / 50) << c.differing << " of " << c.matched;
}

// A suite whose tests compare paints of one object with its plain slice, sliced and painted for
// the suite when a test first asks for it (Plain: a test that does not need it costs nothing),
// with red and blue bands projected from the front (Source).
class PlainPaintSuite : public ::testing::Test {
 protected:
  // Makes the suite's folder and the bands; `slice(gcode)` slices the plain object.
  static void Start(std::function<void(const fs::path&)> slice) {
    dir_ = std::make_unique<TempDir>();
    Bands(*dir_ / "bands.png", kRed, kBlue);
    slice_ = std::move(slice);
  }
  static void TearDownTestSuite() {
    plain_.reset();
    dir_.reset();
  }
  static const Painted& Plain() {
    if (!plain_) {
      slice_(*dir_ / "plain.gcode");
      plain_ =
          std::make_unique<Painted>(PaintNaive(*dir_ / "plain.gcode", Source(), *dir_ / "plain"));
    }
    return *plain_;
  }
  static std::string Source() {
    return "--color " + Quote("image:" + (*dir_ / "bands.png").string() + ":-y");
  }
  static inline std::unique_ptr<TempDir> dir_;

 private:
  static inline std::unique_ptr<Painted> plain_;
  static inline std::function<void(const fs::path&)> slice_;
};

}  // namespace fusedep::testing
