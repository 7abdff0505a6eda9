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

bool IsInserted(const std::string& line) {
  for (const char* p : {"M165", "M163", "M164", "M567", "; painted by", "; mix channel",
                        "; nozzle:", "; mixes merged"})
    if (line.rfind(p, 0) == 0) return true;
  return false;
}

// The line without its E word and mix factors (what a split keeps from the original line).
std::string Skeleton(const std::string& line) {
  std::string out;
  std::istringstream in(line.substr(0, line.find(';')));
  std::string w;
  while (in >> w)
    if (std::string("EABCDHI").find(w[0]) == std::string::npos || out.empty()) out += w + " ";
  return out + (line.find(';') == std::string::npos ? "" : line.substr(line.find(';')));
}

struct Check {
  int split_moves = 0, pieces = 0;
};

// Walks both files side by side (see the header).
Check CheckCorrespondence(const RunProgram& orig, const RunProgram& painted) {
  std::map<int, const RunMove*> orig_move, painted_move;
  for (const RunMove& m : orig.moves) orig_move[m.line] = &m;
  for (const RunMove& m : painted.moves) painted_move[m.line] = &m;
  Check c;
  std::size_t pi = 0;
  for (std::size_t li = 0; li < orig.lines.size(); ++li) {
    while (pi < painted.lines.size() && IsInserted(painted.lines[pi])) ++pi;
    EXPECT_LT(pi, painted.lines.size());
    if (pi >= painted.lines.size()) return c;
    const auto om = orig_move.find(static_cast<int>(li));
    if (om == orig_move.end() || om->second->deposit <= 0) {
      EXPECT_EQ(painted.lines[pi], orig.lines[li]) << "original line " << li + 1;
      ++pi;
      continue;
    }
    const RunMove& o = *om->second;
    const double len2 = std::pow(o.x1 - o.x0, 2) + std::pow(o.y1 - o.y0, 2);
    double e = 0, last_f = 0;
    int pieces = 0;
    while (true) {
      while (pi < painted.lines.size() && IsInserted(painted.lines[pi])) ++pi;
      const auto pm = painted_move.find(static_cast<int>(pi));
      EXPECT_NE(pm, painted_move.end()) << "original line " << li + 1;
      if (pm == painted_move.end()) return c;
      const RunMove& p = *pm->second;
      e += p.e;
      // The piece ends on the original segment, further along than the last one.
      if (len2 > 0) {
        const double f = ((p.x1 - o.x0) * (o.x1 - o.x0) + (p.y1 - o.y0) * (o.y1 - o.y0)) / len2;
        const double px = o.x0 + f * (o.x1 - o.x0), py = o.y0 + f * (o.y1 - o.y0);
        EXPECT_LT(std::hypot(p.x1 - px, p.y1 - py), 1e-3) << painted.lines[pi];
        EXPECT_GE(f, last_f - 1e-6) << painted.lines[pi];
        EXPECT_LE(f, 1 + 1e-6) << painted.lines[pi];
        last_f = f;
      }
      ++pi;
      ++pieces;
      if (Skeleton(p.text) == Skeleton(o.text)) break;
    }
    EXPECT_NEAR(e, o.e, 1e-9) << "original line " << li + 1 << ": " << o.text;
    if (pieces > 1) ++c.split_moves;
    c.pieces += pieces - 1;
  }
  while (pi < painted.lines.size() && IsInserted(painted.lines[pi])) ++pi;
  EXPECT_EQ(pi, painted.lines.size());
  return c;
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
  const Check c = CheckCorrespondence(orig, painted);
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
                     testing::PaintData("tests/data/paint/prusa.ini"), dir / "cylinder.gcode");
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
