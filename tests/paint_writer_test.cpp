// The painted G-code writer on real slices and small files: every original move's E and
// geometry kept, other lines unchanged, the planned mix in force at every step's volume.
#include "paint/paint_writer.h"

#include <gtest/gtest.h>

#include <cmath>
#include <map>
#include <numbers>

#include "paint/resample.h"
#include "support/painted_gcode.h"
#include "support/temp_dir.h"
#include "util/error.h"

namespace fusedep {
namespace {

using testing::CheckCorrespondence;
using testing::Correspondence;
using testing::RunGcode;
using testing::RunMove;
using testing::RunProgram;

constexpr double kArea = 0.25 * std::numbers::pi * 1.75 * 1.75;
const std::vector<std::string> kNames = {"cyan", "magenta", "yellow", "black", "white"};

// A command sequence that changes often: blocks of varying length, fractions moving smoothly.
Mixtures Commands(std::size_t steps) {
  Mixtures u(steps, 5);
  for (std::size_t t = 0; t < steps; ++t) {
    double sum = 0;
    for (int i = 0; i < 5; ++i) {
      const double v = 0.05 + std::max(0.0, std::sin(0.9 * i + static_cast<double>(t / 23) * 0.7));
      u.row(t)[i] = v;
      sum += v;
    }
    for (int i = 0; i < 5; ++i) u.row(t)[i] /= sum;
  }
  return u;
}

// The mix in force where each step's middle volume is laid equals the step's command within the
// merge tolerance plus one printed unit.
void CheckMixPerStep(const RunProgram& painted, const Mixtures& u, double dv, double tol) {
  double v = 0;
  std::size_t t = 0, checked = 0;
  for (const RunMove& m : painted.moves) {
    if (m.deposit <= 0) continue;
    const double v1 = v + m.deposit * kArea;
    while (t < u.rows() && (static_cast<double>(t) + 0.5) * dv < v1) {
      EXPECT_EQ(m.mix.size(), 5u);
      for (std::size_t i = 0; i < m.mix.size(); ++i)
        ASSERT_NEAR(m.mix[i], u.row(t)[i], tol + 1e-4 + 1e-9) << "step " << t << " " << m.text;
      ++t;
      ++checked;
    }
    v = v1;
  }
  EXPECT_GE(checked + 1, u.rows());
}

void PaintAndCheck(const std::string& text, double dv, const MixDialect& dialect, double tol) {
  const Toolpath tp = ReadToolpath(text);
  const std::vector<double> cumulative = CumulativeVolume(tp, kArea);
  const auto steps = static_cast<std::size_t>(std::ceil(cumulative.back() / dv));
  const Mixtures u = Commands(steps);
  PaintWriterOptions o;
  o.dialect = dialect;
  o.merge_tolerance = tol;
  o.material_names = kNames;
  o.header = "; painted by a test\n";
  PaintWriteStats stats;
  const std::string out = WritePaintedGcode(tp, cumulative, dv, u, o, &stats);
  const RunProgram orig = RunGcode(text, 5), painted = RunGcode(out, 5);
  const Correspondence c = CheckCorrespondence(orig, painted);
  EXPECT_EQ(c.pieces, stats.moves_added);
  EXPECT_EQ(c.split_moves, stats.moves_split);
  EXPECT_GT(stats.moves_split, 0);
  EXPECT_GT(stats.mix_changes, 1);
  CheckMixPerStep(painted, u, dv, tol);
  // The filament per material adds up to the deposit.
  double total = 0, deposit = 0;
  for (double f : stats.filament_mm) total += f;
  for (const ToolpathMove& m : tp.moves) deposit += m.deposit;
  EXPECT_NEAR(total, deposit, 1e-6 * deposit);
}

std::vector<MixDialect> Dialects() {
  return {{GcodeFlavor::kMarlin, MarlinMixing::kM165, 0, 4},
          {GcodeFlavor::kMarlin, MarlinMixing::kM163, 0, 4},
          {GcodeFlavor::kMarlin, MarlinMixing::kG1, 0, 4},
          {GcodeFlavor::kRrf, MarlinMixing::kM165, 2, 3}};
}

TEST(PaintWriter, RealSliceKeepsEveryMoveAndSetsThePlannedMix) {
  if (!testing::HavePrusaSlicer()) GTEST_SKIP() << "prusa-slicer is not installed";
  testing::TempDir dir;
  const std::string text =
      testing::Slice(testing::PaintData("data/models/cylinder.stl"),
                     testing::PaintData("data/slicer/prusa-0.4mm.ini"), dir / "cylinder.gcode");
  ASSERT_NE(text.find(";TYPE:External perimeter"), std::string::npos);
  for (const MixDialect& d : Dialects()) {
    SCOPED_TRACE(static_cast<int>(d.marlin_mixing) + 10 * static_cast<int>(d.flavor));
    PaintAndCheck(text, 0.05, d, 0.01);
  }
  PaintAndCheck(text, 0.2, Dialects()[0], 0.0);  // no merging at all
}

TEST(PaintWriter, AbsoluteExtrusionWithRetractionsAndG92) {
  std::string text = "; a Cura-like file\n;FLAVOR:Marlin\nM82 ;absolute extrusion mode\nG92 E0\n";
  double e = 0;
  for (int layer = 0; layer < 6; ++layer) {
    text += ";LAYER:" + std::to_string(layer) + "\nG0 F3000 X10 Y10 Z" +
            std::to_string(0.2 * (layer + 1)) + "\n;TYPE:WALL-OUTER\n";
    for (int k = 0; k < 4; ++k) {
      e += 0.83451;
      const double x = k % 2 ? 10 : 30, y = k < 2 ? 10 : 30;
      text += "G1 F1200 X" + std::to_string(x) + " Y" + std::to_string(y) + " E" +
              std::to_string(e).substr(0, std::to_string(e).find('.') + 6) + " ; side\n";
    }
    text += "G1 F2400 E" + std::to_string(e - 1) + "\nG0 X5 Y5\nG1 F2400 E" + std::to_string(e) +
            "\nG92 E0\n";
    e = 0;
  }
  text += "M107\nM82 ;absolute extrusion mode\nM104 S0\n";
  for (const MixDialect& d : Dialects()) PaintAndCheck(text, 0.01, d, 0.01);
}

// One extruder prints a two-tool file: the tool changes and the temperatures of the idle tool are
// removed, the tool in use keeps its temperatures without the T word, and each change balances
// the retraction the incoming tool was left with, so the one extruder lays exactly the material
// of the moves: the planned mix is in force at every step's volume, counted on one E axis.
TEST(PaintWriter, OneExtruderForSeveralTools) {
  // A 10 mm square wall from (0, 0) at height z, 1 mm of filament a side.
  auto square = [](double z, bool relative, double& e) {
    std::string s = "G1 X0 Y0 Z" + std::to_string(z) + "\n";
    const char* corners[] = {"X10 Y0", "X10 Y10", "X0 Y10", "X0 Y0"};
    for (const char* c : corners) {
      e += 1;
      s += std::string("G1 ") + c + " E" + (relative ? "1" : std::to_string(e)) + "\n";
    }
    return s;
  };
  double e = 0;
  // PrusaSlicer-like, relative E: T0 retracts 10 mm before T1, T1 10 mm before T0.
  std::string relative =
      "M83\nM104 S200 T0 ; set temperature\nM104 S200 T1\n;LAYER_CHANGE\n;Z:0.2\n"
      ";TYPE:External perimeter\nT0\n";
  relative += square(0.2, true, e) + "G1 E-10 F2400\nT1\nM109 S210 T1\nM104 S150 T0\n";
  relative += "G1 E-.8\nG1 X1 Y1\nG1 E.8\n" + square(0.2, true, e) + "G1 E-10\nT0\nG1 E10\n";
  relative += square(0.4, true, e);
  // Cura-like, absolute E: T0 retracts 20 mm, T1 16 mm (each then G92 E0).
  e = 0;
  std::string absolute = "M82\nG92 E0\n;LAYER:0\n;TYPE:WALL-OUTER\nT0\n";
  absolute += square(0.2, false, e);
  absolute += "G1 E" + std::to_string(e - 20) + "\nG92 E0\nT1\nG92 E0\nG1 F1500 E-6.5\n";
  e = -6.5;
  absolute += "G1 X1 Y1\nG1 E0\n";
  e = 0;
  absolute += square(0.2, false, e);
  absolute += "G1 E" + std::to_string(e - 16) + "\nG92 E0\nT0\nG92 E0\n";
  absolute += "G1 E20\n";
  e = 20;
  absolute += square(0.4, false, e);
  for (const std::string* text : {&relative, &absolute}) {
    const bool rel = text == &relative;
    SCOPED_TRACE(rel ? "relative E" : "absolute E");
    const Toolpath tp = ReadToolpath(*text);
    const std::vector<double> cumulative = CumulativeVolume(tp, kArea);
    const double dv = 0.05;
    const Mixtures u = Commands(static_cast<std::size_t>(std::ceil(cumulative.back() / dv)));
    PaintWriterOptions o;
    o.material_names = kNames;
    o.merge_tolerance = 0.01;
    o.one_extruder = true;
    PaintWriteStats stats;
    const std::string out = WritePaintedGcode(tp, cumulative, dv, u, o, &stats);
    EXPECT_EQ(stats.tool_changes, 3);
    EXPECT_EQ(out.find("\nT0\n"), std::string::npos) << out;
    EXPECT_EQ(out.find("\nT1\n"), std::string::npos);
    EXPECT_NE(out.find("\n; fusedep paint, one extruder: removed T1\n"), std::string::npos);
    if (rel) {
      EXPECT_EQ(stats.tool_lines, 4);
      EXPECT_NE(out.find("\nM104 S200 ; set temperature\n"), std::string::npos);  // T0 in use
      EXPECT_NE(out.find("removed M104 S200 T1\n"), std::string::npos);  // T1 idle, before it
      EXPECT_NE(out.find("\nM109 S210\n"), std::string::npos);           // T1 in use
      EXPECT_NE(out.find("removed M104 S150 T0\n"), std::string::npos);  // T0's standby
      // T1 comes with nothing retracted, T0 left 10 mm: push 10 mm; T0 back: both left 10 mm.
      EXPECT_NE(out.find("removed T1\nG1 E10 ; fusedep paint: tool change balance\n"),
                std::string::npos)
          << out;
      EXPECT_NE(out.find("removed T0\nG1 E10\n"), std::string::npos);
    } else {
      // E was reset to 0 before T1: push the 20 mm, ending at the E the slicer expects.
      EXPECT_NE(out.find("removed T1\nG92 E-20 ; fusedep paint: tool change balance\n"
                         "G1 E0 ; fusedep paint: tool change balance\n"),
                std::string::npos)
          << out;
      // T1 left 16 mm, T0 20 mm: pull 4 mm more, which T0's unretraction pays back.
      EXPECT_NE(out.find("removed T0\nG92 E4 ; fusedep paint: tool change balance\n"
                         "G1 E0 ; fusedep paint: tool change balance\n"),
                std::string::npos)
          << out;
    }
    const RunProgram orig = RunGcode(*text, 5), painted = RunGcode(out, 5);
    const Correspondence c = CheckCorrespondence(orig, painted);
    EXPECT_EQ(c.pieces, stats.moves_added);
    CheckMixPerStep(painted, u, dv, 0.01);
    double laid = 0;
    for (const RunMove& m : painted.moves) laid += m.deposit;
    EXPECT_NEAR(laid, 12.0, 1e-9);  // three squares, on one extruder
  }
}

// Words written without spaces (the reader takes them): the first piece repeated the F word's
// text up to the next space, "F1200X10", so the painted line had two X words and did not read
// back. It now repeats the F word's number.
TEST(PaintWriter, CompactWordsPaintIntoAFileThatReadsBack) {
  const Toolpath tp = ReadToolpath("M83\nG1 Z0.2\nG1 F1200X10 Y0 E1\nG1 X20Y0 f900 E1\n");
  const std::vector<double> c = CumulativeVolume(tp, kArea);
  PaintWriterOptions o;
  o.material_names = kNames;
  const std::string out = WritePaintedGcode(
      tp, c, 0.1, Commands(static_cast<std::size_t>(std::ceil(c.back() / 0.1))), o);
  EXPECT_NE(out.find("G1 F1200 X"), std::string::npos) << out;
  EXPECT_NE(out.find("G1 F900 X"), std::string::npos) << out;
  const Toolpath back = ReadToolpath(out);
  double deposit = 0;
  for (const ToolpathMove& m : back.moves) deposit += m.deposit;
  EXPECT_NEAR(deposit, 2.0, 1e-9);
}

TEST(PaintWriter, RefusesBadCommandsBeforeWriting) {
  const Toolpath tp = ReadToolpath("M83\nG1 X10 E1\n");
  const std::vector<double> c = CumulativeVolume(tp, kArea);
  PaintWriterOptions o;
  o.material_names = kNames;
  Mixtures u = Commands(static_cast<std::size_t>(std::ceil(c.back() / 0.1)));
  EXPECT_NO_THROW(WritePaintedGcode(tp, c, 0.1, u, o));
  Mixtures short_u = Commands(u.rows() - 1);
  EXPECT_THROW(WritePaintedGcode(tp, c, 0.1, short_u, o), Error);
  u.row(3)[0] = std::nan("");
  EXPECT_THROW(WritePaintedGcode(tp, c, 0.1, u, o), Error);
  u.row(3)[0] = 0.9;
  EXPECT_THROW(WritePaintedGcode(tp, c, 0.1, u, o), Error);
  o.material_names.resize(7, "x");
  EXPECT_THROW(WritePaintedGcode(tp, c, 0.1, Commands(u.rows()), o), Error);
}

}  // namespace
}  // namespace fusedep
