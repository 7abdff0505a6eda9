// The mix in force per move and per equal-volume step of a mixed file (paint/file_mixes.h), on
// small hand-written files whose volumes and mixes are worked out by hand.
#include <gtest/gtest.h>

#include <string>

#include "paint/file_mixes.h"
#include "paint/resample.h"
#include "util/error.h"

namespace fusedep {
namespace {

FileMixes Read(const std::string& text, std::optional<GcodeFlavor> flavor = std::nullopt,
               GcodeFlavor fallback = GcodeFlavor::kMarlin) {
  return ReadFileMixes(ReadToolpath(text), {5, flavor, fallback, 0});
}

std::string ErrorOf(const std::string& text, GcodeFlavor fallback = GcodeFlavor::kMarlin) {
  try {
    Read(text, std::nullopt, fallback);
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

TEST(PaintFileMixes, EachMoveGetsTheMixInForceAndStepsTheirVolumeMean) {
  // With a filament area of 1 mm^2, E is volume: move 1 lays [0, 1) before any mix, move 3
  // [1, 2.5) in A, move 4 [2.5, 3) in B (its own factors); the retraction, the travel and the
  // unretraction lay nothing.
  const std::string text =
      "M83\n"
      "G1 X10 E1\n"
      "M165 A1\n"
      "G1 X20 E1.5\n"
      "G1 X30 E0.5 B1\n"
      "G1 E-0.8\n"
      "G1 X40\n"
      "G1 E0.8\n";
  const Toolpath tp = ReadToolpath(text);
  const FileMixes m = ReadFileMixes(tp, {5, std::nullopt, GcodeFlavor::kMarlin, 0});
  EXPECT_EQ(m.flavor, GcodeFlavor::kMarlin);
  ASSERT_EQ(m.move.size(), 6u);
  EXPECT_EQ(m.move[0], -1);
  ASSERT_GE(m.move[1], 0);
  ASSERT_GE(m.move[2], 0);
  EXPECT_EQ(m.mixes.row(static_cast<std::size_t>(m.move[1]))[0], 1.0);
  EXPECT_EQ(m.mixes.row(static_cast<std::size_t>(m.move[2]))[1], 1.0);
  EXPECT_EQ(m.mix_lines, 2);
  const std::vector<double> uniform(5, 0.2);
  std::int64_t without = -1;
  const Mixtures u = StepMixes(tp, CumulativeVolume(tp, 1.0), 1.0, 3, m, uniform, &without);
  ASSERT_EQ(u.rows(), 3u);
  // Step 0: the default; step 1: A; step 2: half A, half B.
  const double want[3][5] = {{0.2, 0.2, 0.2, 0.2, 0.2}, {1, 0, 0, 0, 0}, {0.5, 0.5, 0, 0, 0}};
  for (std::size_t t = 0; t < 3; ++t)
    for (std::size_t i = 0; i < 5; ++i) EXPECT_NEAR(u.row(t)[i], want[t][i], 1e-12) << t << i;
  EXPECT_EQ(without, 1);
}

TEST(PaintFileMixes, ToolChangesAloneAreMixesOnlyBetweenTools) {
  EXPECT_NE(ErrorOf("M83\nG1 X1 E1\n").find("no mix commands"), std::string::npos);
  EXPECT_NE(ErrorOf("T0\nM83\nG1 X1 E1\n").find("no mix commands"), std::string::npos);
  // T0 then T1: Marlin's boot tools, the pure inputs 1 and 2.
  const FileMixes m = Read("T0\nM83\nG1 X1 E1\nT1\nG1 X2 E1\n");
  ASSERT_EQ(m.move.size(), 2u);
  EXPECT_EQ(m.mixes.row(static_cast<std::size_t>(m.move[0]))[0], 1.0);
  EXPECT_EQ(m.mixes.row(static_cast<std::size_t>(m.move[1]))[1], 1.0);
  // The same file for a printer whose firmware is RRF: tool 1 is not defined.
  EXPECT_NE(ErrorOf("T0\nM83\nG1 X1 E1\nT1\nG1 X2 E1\n", GcodeFlavor::kRrf)
                .find("G-code line 4: T1 selects tool 1, which is not defined"),
            std::string::npos);
}

TEST(PaintFileMixes, RrfRatiosScaleTheDeposit) {
  // Ratios of 0.3 each: the colour is uniform and 1.5 mm of filament leave per mm of E.
  const Toolpath tp = ReadToolpath("M83\nM567 P0 E0.3:0.3:0.3:0.3:0.3\nG1 X1 E1\nG1 X2 E2\n");
  const FileMixes m = ReadFileMixes(tp, {5, std::nullopt, GcodeFlavor::kMarlin, 0});
  EXPECT_EQ(m.flavor, GcodeFlavor::kRrf);
  EXPECT_TRUE(m.AnyFlowChange());
  const Toolpath scaled = ScaleDeposits(tp, m);
  EXPECT_NEAR(scaled.moves[0].deposit, 1.5, 1e-12);
  EXPECT_NEAR(scaled.moves[1].deposit, 3.0, 1e-12);
  EXPECT_NEAR(m.mixes.row(0)[3], 0.2, 1e-12);
  // Ratios that sum to 1 leave the deposit alone.
  EXPECT_FALSE(Read("M83\nM567 P0 E0.2:0.2:0.2:0.2:0.2\nG1 X1 E1\n").AnyFlowChange());
}

TEST(PaintFileMixes, ErrorsNameTheLine) {
  EXPECT_NE(ErrorOf("M83\nG1 X1 E1\nM165 A1\nT5\n").find("G-code line 4: T5"), std::string::npos);
  // No tool under RRF: an extruding move is an error, a travel is not.
  EXPECT_NE(ErrorOf("M83\nM567 P0 E1:0:0:0:0\nT-1\nG1 X1 E1\n")
                .find("G-code line 4: an extruding move with no tool selected"),
            std::string::npos);
  EXPECT_EQ(ErrorOf("M83\nM567 P0 E1:0:0:0:0\nG1 X1 E1\nT-1\nG1 X5\n"), "");
  // An explicit flavour that the file's commands contradict.
  EXPECT_THROW(Read("M83\nM165 A1\nG1 X1 E1\n", GcodeFlavor::kRrf), Error);
}

}  // namespace
}  // namespace fusedep
