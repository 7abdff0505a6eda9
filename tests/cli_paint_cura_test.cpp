// fusedep paint on CuraEngine's output (Debian's cura-engine with Cura's fdmprinter definitions):
// its stock start code (which primes 3 mm of filament at the home position before any marker),
// absolute and relative E, supports and a raft; the painted files read back.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <memory>
#include <numbers>

#include "support/paint_runs.h"
#include "support/temp_dir.h"

namespace fusedep {
namespace {

namespace fs = std::filesystem;
using testing::PaintData;
using testing::Painted;
using testing::PaintNaive;
using testing::Quote;

// Cura's stock start code without its prime (fdmprinter's machine_start_gcode less the three
// lines that prime the extruder).
constexpr const char* kStartWithoutPrime =
    "machine_start_gcode=G28 ;Home\nG1 Z15.0 F6000 ;Move the platform down 15mm\nG92 E0";

class CliPaintCura : public testing::PlainPaintSuite {
 protected:
  static void SetUpTestSuite() {
    Start([](const fs::path& gcode) {
      testing::SliceCura({{PaintData("data/models/mushroom.stl"), 0, {}}}, {kStartWithoutPrime},
                         gcode);
    });
  }
  void SetUp() override {
    if (const std::string why = testing::CuraMissing(); !why.empty()) GTEST_SKIP() << why;
  }
  // The mushroom sliced by Cura with its stock start code and `settings`, painted as the slice
  // without the prime was.
  static Painted SliceAndPaint(const std::string& name, const std::vector<std::string>& settings) {
    const fs::path gcode = *dir_ / (name + ".gcode");
    testing::SliceCura({{PaintData("data/models/mushroom.stl"), 0, {}}}, settings, gcode);
    return PaintNaive(gcode, Source(), *dir_ / name);
  }
};

TEST_F(CliPaintCura, TheStockPrimeLeavesTheObjectsMixesUnchanged) {
  const Painted p = SliceAndPaint("prime", {});
  ASSERT_NE(ReadFile(*dir_ / "prime.gcode").find("\nG1 F200 E3\n"), std::string::npos);
  testing::ExpectSameWallMixes(p, Plain());
}

TEST_F(CliPaintCura, RelativeExtrusionWithTheStockPrimeReadsBack) {
  // Cura primes under M82 in its start code and switches to M83 after it.
  const Painted p = SliceAndPaint("relative", {"relative_extrusion=true"});
  ASSERT_NE(ReadFile(*dir_ / "relative.gcode").find("M83"), std::string::npos);
  testing::ExpectSameWallMixes(p, Plain());
}

TEST_F(CliPaintCura, SupportsAndARaftLeaveTheObjectsMixesUnchanged) {
  testing::ExpectSameWallMixes(SliceAndPaint("supports", {"support_enable=true"}), Plain());
  // On a raft Cura prints the first layer higher than the next (its air gap and z overlap), so
  // the object is a little taller above the raft than on the bed.
  const Painted raft = SliceAndPaint("raft", {"adhesion_type=raft"});
  testing::ExpectSameWallMixes(raft, Plain(), false);
  EXPECT_GT(raft.metrics["frames"][0]["floor"].get<double>(), 0.3);
}

// The vase of the issue that led to the frame rule: bands wrapped around the cylinder through the
// object's centre, in absolute and relative E with Cura's stock prime. The mixes on the outer wall
// follow the bands, read back against the angle of each move around the walls' own centre.
TEST_F(CliPaintCura, BandsWrapAroundTheVaseInBothExtrusionModes) {
  const fs::path bands = testing::Bands(*dir_ / "four.png", testing::kRed, testing::kBlue, 4);
  for (const bool relative : {false, true}) {
    SCOPED_TRACE(relative ? "relative E" : "absolute E");
    const fs::path gcode = *dir_ / "vase.gcode";
    testing::SliceCura({{PaintData("data/models/vase.stl"), 0, {}}},
                       {relative ? "relative_extrusion=true" : "relative_extrusion=false"}, gcode);
    const Painted p = PaintNaive(gcode, "--color " + Quote("image:" + bands.string() + ":cylinder"),
                                 *dir_ / "vase");
    ASSERT_TRUE(p.metrics.is_object());
    EXPECT_LT(p.metrics["frames"][0]["hi"][2].get<double>(), 8.01);  // not the prime at Z 15
    // The walls' centre, from the walls.
    double lo[2] = {1e9, 1e9}, hi[2] = {-1e9, -1e9};
    bool mixed = false;
    for (const auto& m : p.program.moves) {
      mixed = mixed || !m.mix.empty();
      if (m.deposit > 0 && mixed) {
        EXPECT_FALSE(m.mix.empty());  // a mix in force once one was
      }
      if (m.deposit <= 0 || !testing::IsOuterWall(m.type)) continue;
      lo[0] = std::min(lo[0], m.x1), hi[0] = std::max(hi[0], m.x1);
      lo[1] = std::min(lo[1], m.y1), hi[1] = std::max(hi[1], m.y1);
    }
    const double cx = 0.5 * (lo[0] + hi[0]), cy = 0.5 * (lo[1] + hi[1]);
    // Each wall move's band (0 or 1: red or blue) from its end's angle, as the cylinder view
    // wraps the image (u = 0.5 facing -y, growing counter-clockwise seen from above).
    std::vector<std::vector<double>> by_band[2];
    for (const auto& m : p.program.moves) {
      if (m.deposit <= 0 || !testing::IsOuterWall(m.type) || m.mix.empty()) continue;
      const double u = 0.5 + std::atan2(m.x1 - cx, -(m.y1 - cy)) / (2 * std::numbers::pi);
      const double band = u * 4;
      if (std::abs(band - std::round(band)) < 0.1) continue;  // near an edge
      by_band[static_cast<int>(band) % 2].push_back(m.mix);
    }
    for (int b = 0; b < 2; ++b) ASSERT_GT(by_band[b].size(), 100u) << b;
    // Within a band, the mixes agree with the band's first; the two bands' differ.
    int off = 0;
    for (int b = 0; b < 2; ++b)
      for (const auto& mix : by_band[b]) {
        double d = 0;
        for (std::size_t i = 0; i < mix.size(); ++i)
          d = std::max(d, std::abs(mix[i] - by_band[b][by_band[b].size() / 2][i]));
        off += d > 0.05;
      }
    EXPECT_LT(off, static_cast<int>(by_band[0].size() + by_band[1].size()) / 50);
    double d = 0;
    for (std::size_t i = 0; i < by_band[0][0].size(); ++i)
      d = std::max(
          d, std::abs(by_band[0][by_band[0].size() / 2][i] - by_band[1][by_band[1].size() / 2][i]));
    EXPECT_GT(d, 0.2);
  }
}

}  // namespace
}  // namespace fusedep
