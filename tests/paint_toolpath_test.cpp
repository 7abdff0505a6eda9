// The slicer G-code reader: modes, G92, retractions, markers of PrusaSlicer, OrcaSlicer, Cura.
#include <gtest/gtest.h>

#include <string>

#include "paint/toolpath.h"
#include "util/error.h"

namespace fusedep {
namespace {

std::string ErrorOf(const std::string& text) {
  try {
    ReadToolpath(text);
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

TEST(PaintToolpath, AbsoluteExtrusionWithG92AndRetractions) {
  const Toolpath tp = ReadToolpath(
      "G21\nG90\nM82\nG92 E0\nG1 Z0.2 F600\nG1 X10 Y0 E1.5 F1200\nG1 E0.7 F2400 ; retract\n"
      "G0 X20 Y5\nG1 E1.5 ; unretract\nG1 X30 Y5 E2.5\nG92 E0\nG1 X40 E.25\n");
  ASSERT_EQ(tp.moves.size(), 7u);
  EXPECT_DOUBLE_EQ(tp.moves[1].e, 1.5);
  EXPECT_DOUBLE_EQ(tp.moves[1].deposit, 1.5);
  EXPECT_EQ(tp.moves[1].e_decimals, 1);
  EXPECT_NEAR(tp.moves[2].e, -0.8, 1e-12);  // a retraction deposits nothing
  EXPECT_EQ(tp.moves[2].deposit, 0);
  EXPECT_FALSE(tp.moves[3].Extrudes());    // travel
  EXPECT_NEAR(tp.moves[4].e, 0.8, 1e-12);  // the unretraction only pays back
  EXPECT_NEAR(tp.moves[4].deposit, 0, 1e-12);
  EXPECT_DOUBLE_EQ(tp.moves[5].deposit, 1.0);
  EXPECT_DOUBLE_EQ(tp.moves[6].e, 0.25);  // after G92 E0, ".25" is read
  EXPECT_DOUBLE_EQ(tp.moves[6].from[0], 30);
  EXPECT_DOUBLE_EQ(tp.moves[6].to[0], 40);
  EXPECT_DOUBLE_EQ(tp.moves[6].feed, 2400);
  EXPECT_FALSE(tp.relative_e);
}

TEST(PaintToolpath, RelativeExtrusion) {
  const Toolpath tp = ReadToolpath("M83\nG1 X1 E0.5\nG1 E-0.3\nG1 E0.4\nG1 X2 E0.2\n");
  ASSERT_EQ(tp.moves.size(), 4u);
  EXPECT_DOUBLE_EQ(tp.moves[0].deposit, 0.5);
  EXPECT_EQ(tp.moves[1].deposit, 0);
  EXPECT_NEAR(tp.moves[2].deposit, 0.1, 1e-12);  // 0.1 beyond the retraction: a prime
  EXPECT_DOUBLE_EQ(tp.moves[3].deposit, 0.2);
  EXPECT_TRUE(tp.moves[3].relative_e);
}

TEST(PaintToolpath, PrusaSlicerMarkers) {
  const Toolpath tp = ReadToolpath(
      "M83\n;LAYER_CHANGE\n;Z:0.2\n;HEIGHT:0.2\n;TYPE:Solid infill\n;WIDTH:0.45\nG1 X1 E1\n"
      ";LAYER_CHANGE\n;Z:0.4\n;TYPE:External perimeter\nG1 Z0.4\nG1 X2 E1\n;TYPE:Perimeter\n"
      "G1 X3 E1\n;TYPE:Internal infill\nG1 X4 E1\n;TYPE:Top solid infill\nG1 X5 E1\n");
  ASSERT_EQ(tp.layer_z.size(), 2u);
  EXPECT_DOUBLE_EQ(tp.layer_z[1], 0.4);
  EXPECT_EQ(tp.moves[0].feature, Feature::kBottomSolid);  // solid infill of the first layer
  EXPECT_FLOAT_EQ(tp.moves[0].width, 0.45f);
  EXPECT_FLOAT_EQ(tp.moves[0].height, 0.2f);
  EXPECT_EQ(tp.moves[0].layer, 0);
  EXPECT_EQ(tp.moves[2].feature, Feature::kExternalPerimeter);
  EXPECT_EQ(tp.moves[2].layer, 1);
  EXPECT_EQ(tp.moves[3].feature, Feature::kPerimeter);
  EXPECT_EQ(tp.moves[4].feature, Feature::kInfill);
  EXPECT_EQ(tp.moves[5].feature, Feature::kTopSolid);
}

TEST(PaintToolpath, OrcaSlicerMarkers) {
  const Toolpath tp = ReadToolpath(
      "M83\n; CHANGE_LAYER\n; Z_HEIGHT: 0.2\n; LAYER_HEIGHT: 0.2\n; FEATURE: Outer wall\n"
      "; LINE_WIDTH: 0.42\nG1 X1 E1\n; FEATURE: Inner wall\nG1 X2 E1\n; FEATURE: Sparse infill\n"
      "G1 X3 E1\n; CHANGE_LAYER\n; FEATURE: Top surface\nG1 X4 E1\n; FEATURE: Bottom surface\n"
      "G1 X5 E1\n");
  EXPECT_EQ(tp.moves[0].feature, Feature::kExternalPerimeter);
  EXPECT_FLOAT_EQ(tp.moves[0].width, 0.42f);
  EXPECT_FLOAT_EQ(tp.moves[0].height, 0.2f);
  EXPECT_EQ(tp.moves[1].feature, Feature::kPerimeter);
  EXPECT_EQ(tp.moves[2].feature, Feature::kInfill);
  EXPECT_EQ(tp.moves[3].feature, Feature::kTopSolid);
  EXPECT_EQ(tp.moves[3].layer, 1);
  EXPECT_EQ(tp.moves[4].feature, Feature::kBottomSolid);
}

TEST(PaintToolpath, CuraMarkers) {
  const Toolpath tp = ReadToolpath(
      ";FLAVOR:Marlin\nM82 ;absolute extrusion mode\nG92 E0\n;LAYER:0\n;TYPE:WALL-OUTER\n"
      "G1 X1 E1\n;TYPE:WALL-INNER\nG1 X2 E2\n;TYPE:SKIN\nG1 X3 E3\n;TYPE:FILL\nG1 X4 E4\n"
      ";LAYER:1\n;TYPE:SUPPORT\nG1 X5 E5\n;TYPE:SKIRT\nG1 X6 E6\n");
  EXPECT_EQ(tp.moves[0].feature, Feature::kExternalPerimeter);
  EXPECT_EQ(tp.moves[1].feature, Feature::kPerimeter);
  EXPECT_EQ(tp.moves[2].feature, Feature::kTopSolid);
  EXPECT_EQ(tp.moves[3].feature, Feature::kInfill);
  EXPECT_EQ(tp.moves[4].feature, Feature::kSupport);
  EXPECT_EQ(tp.moves[4].layer, 1);
  EXPECT_EQ(tp.moves[5].feature, Feature::kSkirt);
  for (const ToolpathMove& m : tp.moves) EXPECT_DOUBLE_EQ(m.deposit, 1.0);
}

TEST(PaintToolpath, LinesAreKeptAsWritten) {
  const std::string text = "; hello\r\nM83\r\nM104 S200 ; heat\nG1 X1 E1 ; go\n";
  const Toolpath tp = ReadToolpath(text);
  ASSERT_EQ(tp.lines(), 4);
  EXPECT_EQ(tp.Line(0), "; hello");
  EXPECT_EQ(tp.Line(2), "M104 S200 ; heat");
  EXPECT_EQ(tp.Line(3), "G1 X1 E1 ; go");
  EXPECT_EQ(tp.moves[0].line, 3);
}

TEST(PaintToolpath, ArcsAreRefusedNamingTheSlicerSettings) {
  const std::string e = ErrorOf("M83\nG1 X1 E1\nG2 X5 Y5 I2 J0 E1\n");
  EXPECT_NE(e.find("line 3"), std::string::npos) << e;
  EXPECT_NE(e.find("arc_fitting"), std::string::npos) << e;
  EXPECT_NE(e.find("enable_arc_fitting"), std::string::npos) << e;
  EXPECT_NE(e.find("Arc Welder"), std::string::npos) << e;
}

TEST(PaintToolpath, BadInputIsAnErrorNamingTheLine) {
  EXPECT_NE(ErrorOf("G1 X1 E1\n").find("unknown extrusion mode"), std::string::npos);
  EXPECT_NE(ErrorOf("M82\nG1 X1 E1\nM83\nG1 X2 E1\n").find("mixed extrusion mode"),
            std::string::npos);
  EXPECT_NE(ErrorOf("M83\nG1 Xnan E1\n").find("line 2"), std::string::npos);
  EXPECT_NE(ErrorOf("M83\nG1 X1 Ynan\n").find("not a finite number"), std::string::npos);
  EXPECT_NE(ErrorOf("G20\n").find("inches"), std::string::npos);
  EXPECT_NE(ErrorOf("M83\nG1 X1e5 E1\n").find("ambiguous"), std::string::npos);
  EXPECT_NE(ErrorOf("M83\nG1 X1 X2\n").find("line 2"), std::string::npos);
  EXPECT_NE(ErrorOf("M83\nG1 X1 E1111111111111111111\n").find("out of range"), std::string::npos);
  EXPECT_NE(ErrorOf("M83\nG1 X1 E0.123456789\n").find("decimals"), std::string::npos);
  EXPECT_NE(ErrorOf("M83\nG92 X1e9\n").find("line 2"), std::string::npos);
  EXPECT_NE(ErrorOf("M83\nG91\nG1 X1 E1\n").find("G91"), std::string::npos);
  EXPECT_NE(ErrorOf("M83\n" + std::string(5000, 'G') + "\n").find("longer than"),
            std::string::npos);
  // A switch of mode after the last extrusion (end code) is fine.
  EXPECT_EQ(ErrorOf("M83\nG1 X1 E1\nM82\nG1 X5\n"), "");
}

// PrusaSlicer's tool change without a wipe tower: T0 retracts 10 mm and stays retracted while T1
// prints; T1's own retraction and unretraction pay back only T1's; back on T0, its 10 mm come back.
TEST(PaintToolpath, RetractionsArePerTool) {
  const Toolpath tp = ReadToolpath(
      "M83\nM104 S200 T0 ; set temperature\nM104 S200 T1\nT0\nG1 X1 Y1 E2\nG1 E-10 F2400\nT1\n"
      "G1 E-.8\nG1 X2 Y2\nG1 E.8\nG1 X3 Y2 E1.5\nG1 E-10\nT0\nG1 X4 Y4\nG1 E10\nG1 X5 Y4 E0.5\n");
  ASSERT_EQ(tp.moves.size(), 10u);
  EXPECT_EQ(tp.moves[0].tool, 0);
  EXPECT_DOUBLE_EQ(tp.moves[4].deposit, 0);    // T1's unretraction pays back T1's 0.8
  EXPECT_DOUBLE_EQ(tp.moves[5].deposit, 1.5);  // T1's extrusion is all new material
  EXPECT_EQ(tp.moves[5].tool, 1);
  EXPECT_DOUBLE_EQ(tp.moves[8].deposit, 0);  // T0's unretraction
  EXPECT_DOUBLE_EQ(tp.moves[9].deposit, 0.5);
  EXPECT_EQ(tp.ToolsUsed(), 3u);
  // The tool lines: two temperatures before any change, then three changes with the retraction
  // balance the one extruder needs (outgoing tool's pending retraction less the incoming one's).
  ASSERT_EQ(tp.tool_lines.size(), 5u);
  EXPECT_EQ(tp.tool_lines[0].kind, ToolLine::kTemperature);
  EXPECT_EQ(tp.tool_lines[0].tool, 0);
  EXPECT_EQ(tp.Line(1).substr(tp.tool_lines[0].word_begin,
                              tp.tool_lines[0].word_end - tp.tool_lines[0].word_begin),
            "T0");
  EXPECT_EQ(tp.tool_lines[1].tool, 1);
  EXPECT_EQ(tp.tool_lines[1].active, 0);
  EXPECT_EQ(tp.tool_lines[2].kind, ToolLine::kChange);
  EXPECT_DOUBLE_EQ(tp.tool_lines[2].balance, 0);
  EXPECT_EQ(tp.tool_lines[3].line, 6);
  EXPECT_DOUBLE_EQ(tp.tool_lines[3].balance, 10);  // T0 left 10 mm back, T1 nothing
  EXPECT_DOUBLE_EQ(tp.tool_lines[4].balance, 0);   // T1 left 10 mm back, T0 10 mm
  EXPECT_TRUE(tp.tool_lines[4].relative_e);
}

TEST(PaintToolpath, HomingForgetsThePositionUntilAMoveSetsIt) {
  const Toolpath tp = ReadToolpath(
      "M83\nG1 X5 Y5\nG1 X6 E1\nG28 X\nG1 Y7 E1\nG1 X1 E1\nG1 X2 E1\nG28\nG92 X0 Y0\nG1 X1 E1\n"
      "G28 Z\nG1 X2 E1\n");
  ASSERT_EQ(tp.moves.size(), 7u);
  EXPECT_FALSE(tp.moves[0].xy_known);  // starts where nothing was set
  EXPECT_TRUE(tp.moves[1].xy_known);
  EXPECT_FALSE(tp.moves[2].xy_known);  // after G28 X
  EXPECT_FALSE(tp.moves[3].xy_known);  // ends at a known X but starts at the home position
  EXPECT_TRUE(tp.moves[4].xy_known);
  EXPECT_TRUE(tp.moves[5].xy_known);  // G92 sets the position
  EXPECT_TRUE(tp.moves[6].xy_known);  // G28 Z keeps X and Y
}

// Cura's stock start code primes under M82 and its relative-E files switch to M83 after it: the
// start code's extrusion (before the first layer marker) may use the other mode.
TEST(PaintToolpath, TheStartCodeMayExtrudeInTheOtherMode) {
  const Toolpath tp = ReadToolpath(
      "M82 ;absolute extrusion mode\nG92 E0\nG1 F200 E3\nG92 E0\nM83 ;relative extrusion mode\n"
      "G1 F1500 E-6.5\n;LAYER:0\n;TYPE:WALL-OUTER\nG1 F1500 E6.5\nG1 X1 Y1 E0.5\n");
  ASSERT_EQ(tp.moves.size(), 4u);
  EXPECT_DOUBLE_EQ(tp.moves[0].deposit, 3);
  EXPECT_FALSE(tp.moves[0].relative_e);
  EXPECT_DOUBLE_EQ(tp.moves[3].deposit, 0.5);
  // Without any layer marker the whole file is one part: both modes are refused, at the line
  // where the second one extruded.
  const std::string e = ErrorOf("M82\nG1 X1 E1\nM83\nG1 X2 E1\n");
  EXPECT_NE(e.find("line 4: mixed extrusion mode"), std::string::npos) << e;
}

// The number grammar (toolpath.h): what firmware and other readers would read differently, or
// what a painted file would leave wrong, is an error naming the line, never a guess.
TEST(PaintToolpath, NumberGrammarRefusesWhatReadersDisagreeOn) {
  // Marlin reads X1e3 as X1 and E3 (an extrusion), strtod as X1000 (a travel).
  const std::string exponent = ErrorOf("M83\nG1 X1e3 Y10\n");
  EXPECT_NE(exponent.find("line 2"), std::string::npos) << exponent;
  EXPECT_NE(exponent.find("'X1e3' is ambiguous"), std::string::npos) << exponent;
  EXPECT_NE(ErrorOf("M83\nG1 X1 E1e9\n").find("'E1e9' is ambiguous"), std::string::npos);
  EXPECT_NE(ErrorOf("M83\nG1 X1.5E-3\n").find("ambiguous"), std::string::npos);
  // A G without its number, and a command number no int holds, were read as G0.
  EXPECT_NE(ErrorOf("M83\nGX20 Y20 E5\n").find("'GX20': G without a command number"),
            std::string::npos)
      << ErrorOf("M83\nGX20 Y20 E5\n");
  EXPECT_NE(ErrorOf("M83\nG12345678901234567890 X1 E1\n").find("out of range"), std::string::npos);
  EXPECT_NE(ErrorOf("M83\nM\n").find("M without a command number"), std::string::npos);
  // Line numbers and checksums: the painted lines would keep a stale checksum.
  EXPECT_NE(ErrorOf("M83\nN10 G1 X1 E1*77\n").find("checksum"), std::string::npos);
  EXPECT_NE(ErrorOf("M83\nG1 X1 E1*77\n").find("line 2"), std::string::npos);
  EXPECT_NE(ErrorOf("M83\nn3 G1 X1\n").find("line number"), std::string::npos);
  // Markers beyond any bead (a 1000 mm bead made the preview unbounded).
  EXPECT_NE(ErrorOf("M83\n;WIDTH:1000\nG1 X1 E1\n").find("width marker"), std::string::npos);
  EXPECT_NE(ErrorOf("M83\n;HEIGHT:1e-3\nG1 X1 E1\n").find("height marker"), std::string::npos);
  // Exponents are no G-code in G92 either; a word's text in a message is printable.
  EXPECT_NE(ErrorOf("M83\nG92 E1e2\n").find("not a finite number"), std::string::npos);
  const std::string control = ErrorOf("M83\nG\x01\x02 X1\n");
  EXPECT_NE(control.find("'G\\x01\\x02'"), std::string::npos) << control;
  const std::string g92 = ErrorOf("M83\nG92 E\x1b[2J\n");
  EXPECT_NE(g92.find("E\\x1b[2J"), std::string::npos) << g92;
  // What stays accepted: words without spaces (but for E after a number), case, signs, "G01".
  const Toolpath tp = ReadToolpath("M83\nG1X10Y20\nG01 x-1.5 y+2. e.25\nG1 X3 E1 ; e1e3\n");
  ASSERT_EQ(tp.moves.size(), 3u);
  EXPECT_DOUBLE_EQ(tp.moves[0].to[0], 10);
  EXPECT_DOUBLE_EQ(tp.moves[0].to[1], 20);
  EXPECT_DOUBLE_EQ(tp.moves[1].to[0], -1.5);
  EXPECT_DOUBLE_EQ(tp.moves[1].to[1], 2);
  EXPECT_DOUBLE_EQ(tp.moves[1].e, 0.25);
  EXPECT_DOUBLE_EQ(tp.moves[2].e, 1);
}

TEST(PaintToolpath, FeatureNamesRoundTrip) {
  for (int k = 0; k < static_cast<int>(Feature::kCount); ++k)
    EXPECT_STRNE(FeatureName(static_cast<Feature>(k)), "");
  EXPECT_EQ(FeatureOf("  external PERIMETER "), Feature::kExternalPerimeter);
  EXPECT_EQ(FeatureOf("Something new"), Feature::kUnknown);
}

}  // namespace
}  // namespace fusedep
