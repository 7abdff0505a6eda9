// The planned start of a painted print (paint/start_purge.h): the hidden lead-in measured on
// synthetic slices, the purge line's volume, place and text read back by an independent
// interpreter (tests/support/painted_gcode.h), in relative and absolute E, and the refusals.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <numbers>
#include <string>

#include "paint/start_purge.h"
#include "paint/toolpath.h"
#include "paint/visibility.h"
#include "support/painted_gcode.h"
#include "util/error.h"

namespace fusedep {
namespace {

constexpr double kWidth = 0.45, kHeight = 0.2;
const double kArea = 0.25 * std::numbers::pi * 1.75 * 1.75;  // mm^2 of 1.75 mm filament
const double kEPerMm = kWidth * kHeight / kArea;

// One extruding G1 to (x, y) over `length` mm, in relative E or (absolute) from `e_abs`.
std::string Extrude(double x, double y, double length, bool relative, double& e_abs) {
  e_abs += length * kEPerMm;
  char line[96];
  std::snprintf(line, sizeof line, "G1 X%.3f Y%.3f E%.5f\n", x, y,
                relative ? length * kEPerMm : e_abs);
  return line;
}

// A first layer as PrusaSlicer writes it: `skirt_loops` loops of a 20 mm square skirt around
// (40..60, 40..60) when > 0, then the external perimeter, a 10 mm square (45..55); a second layer
// of the same perimeter. The skirt is hidden, the perimeter seen.
std::string Slice(int skirt_loops, bool relative) {
  double e = 0;
  std::string g = relative ? "M83\n" : "M82\nG92 E0\n";
  g += ";LAYER_CHANGE\n;Z:0.2\n;HEIGHT:0.2\nG1 Z0.2 F600\n";
  if (skirt_loops > 0) {
    g += ";TYPE:Skirt/Brim\n;WIDTH:0.45\nG0 X40 Y40 F6000\nG1 F1200\n";
    for (int l = 0; l < skirt_loops; ++l)
      for (const auto& c : {std::pair{60, 40}, {60, 60}, {40, 60}, {40, 40}})
        g += Extrude(c.first, c.second, 20, relative, e);
  }
  for (const char* z : {"0.2", "0.4"}) {
    if (std::string(z) == "0.4") g += std::string(";LAYER_CHANGE\n;Z:") + z + "\nG1 Z" + z + "\n";
    g += ";TYPE:External perimeter\n;WIDTH:0.45\nG0 X45 Y45 F6000\nG1 F1200\n";
    for (const auto& c : {std::pair{55, 45}, {55, 55}, {45, 55}, {45, 45}})
      g += Extrude(c.first, c.second, 10, relative, e);
  }
  return g;
}

VolumeNozzle ShippedGuess() {
  VolumeNozzle n;
  n.mixing_volume = 5;
  n.dead_volume = 8;
  return n;
}

// The lines of the purge block (from its first comment to its end comment, both included).
std::pair<std::size_t, std::size_t> Block(const testing::RunProgram& p) {
  std::size_t b = p.lines.size(), e = p.lines.size();
  for (std::size_t i = 0; i < p.lines.size(); ++i) {
    if (p.lines[i].rfind("; fusedep start purge:", 0) == 0) b = i;
    if (p.lines[i] == "; fusedep start purge end") e = i;
  }
  return {b, e};
}

TEST(PaintStartPurge, AddsTheMissingVolumeInFrontOfTheFirstLayer) {
  for (const bool relative : {true, false}) {
    SCOPED_TRACE(relative ? "relative E" : "absolute E");
    const Toolpath path = ReadToolpath(Slice(1, relative));
    const StartPurge p = PlanStartPurge(path, DefaultVisibility(), ShippedGuess(), {});
    // Hidden: one skirt loop, 80 mm of 0.45 x 0.2 mm bead = 7.2 mm^3. Needed: 8 + 5 ln(1e5).
    EXPECT_NEAR(p.hidden_volume, 80 * kWidth * kHeight, 1e-4);
    EXPECT_NEAR(p.needed_volume, 8 + 5 * std::log(1e5), 1e-9);
    EXPECT_NEAR(p.added_volume, p.needed_volume - p.hidden_volume, 1e-9);
    // The first layer spans x 40..60 (20 mm, under the 30 mm minimum): rows of 30 mm centred on
    // x 50; (65.565 - 7.2) / 0.09 = 648.5 mm of bead in rows of 30 + 0.45 mm: 22 rows, the first
    // 3 mm in front of the skirt (y 40), the last 21 widths further.
    EXPECT_DOUBLE_EQ(p.x0, 35);
    EXPECT_DOUBLE_EQ(p.x1, 65);
    EXPECT_EQ(p.rows, 22);
    EXPECT_DOUBLE_EQ(p.y0, 37);
    EXPECT_NEAR(p.y1, 37 - 21 * kWidth, 1e-6);  // the width marker is a float

    // Read back: the block's moves lay the added volume, at Z 0.2 and inside the rows' extent,
    // before anything of the file; after it the file's moves are unchanged (E, positions).
    const std::string text = WithStartPurge(path, p);
    const testing::RunProgram orig = testing::RunGcode(path.text, 5);
    const testing::RunProgram purged = testing::RunGcode(text, 5);
    const auto [begin, end] = Block(purged);
    ASSERT_LT(begin, end);
    double deposit = 0;
    std::vector<testing::RunMove> after;
    for (const testing::RunMove& m : purged.moves) {
      const auto line = static_cast<std::size_t>(m.line);
      if (line < begin || line > end) {
        after.push_back(m);
        continue;
      }
      deposit += m.deposit;
      if (m.deposit > 0) {
        EXPECT_NEAR(m.z1, 0.2, 1e-9) << m.text;
        EXPECT_GE(m.x1, 35 - 5e-4);  // positions are written to 3 decimals
        EXPECT_LE(m.x1, 65 + 5e-4);
        EXPECT_LE(m.y1, 37 + 5e-4);
        EXPECT_GE(m.y1, p.y1 - 5e-4);
      }
    }
    // E words of 5 decimals, 43 moves: within 43 x 0.5e-5 mm of filament.
    EXPECT_NEAR(deposit * kArea, p.added_volume, 43 * 0.5e-5 * kArea);
    ASSERT_EQ(after.size(), orig.moves.size());
    for (std::size_t k = 0; k < after.size(); ++k) {
      EXPECT_NEAR(after[k].e, orig.moves[k].e, 1e-9) << after[k].text;
      EXPECT_NEAR(after[k].x1, orig.moves[k].x1, 1e-9);
      EXPECT_NEAR(after[k].y1, orig.moves[k].y1, 1e-9);
      EXPECT_NEAR(after[k].z1, orig.moves[k].z1, 1e-9);
    }
    // fusedep's reader: the purge is hidden skirt, the file's features are as before it.
    const Toolpath back = ReadToolpath(text);
    ASSERT_EQ(back.moves.size(), path.moves.size() + (purged.moves.size() - after.size()));
    std::size_t k = 0;
    for (const ToolpathMove& m : back.moves) {
      const auto line = static_cast<std::size_t>(m.line);
      if (line >= begin && line <= end)
        EXPECT_EQ(m.feature, Feature::kSkirt) << "line " << m.line;
      else
        EXPECT_EQ(m.feature, path.moves[k++].feature);
    }
  }
}

// Without a skirt the first depositing move is a seen wall: the purge is marked as skirt and the
// wall's own marker follows it.
TEST(PaintStartPurge, RestoresTheFeatureInForce) {
  const Toolpath path = ReadToolpath(Slice(0, true));
  const StartPurge p = PlanStartPurge(path, DefaultVisibility(), ShippedGuess(), {});
  EXPECT_EQ(p.hidden_volume, 0);
  const Toolpath back = ReadToolpath(WithStartPurge(path, p));
  double hidden = 0;
  for (const ToolpathMove& m : back.moves) {
    if (!m.Extrudes()) continue;
    if (m.feature != Feature::kSkirt) break;
    hidden += m.deposit * kArea;
  }
  EXPECT_NEAR(hidden, p.needed_volume, 1e-3);
  int seen = 0;
  for (const ToolpathMove& m : back.moves)
    seen += m.Extrudes() && m.feature == Feature::kExternalPerimeter;
  EXPECT_EQ(seen, 8);  // both layers' perimeters, as in the file
}

TEST(PaintStartPurge, NoneWhenTheLeadInIsLongEnoughOrWhenOff) {
  // Ten skirt loops: 720 mm of bead, 64.8 mm^3, and one more: 72 mm^3 > 65.6.
  const Toolpath enough = ReadToolpath(Slice(11, true));
  const StartPurge p = PlanStartPurge(enough, DefaultVisibility(), ShippedGuess(), {});
  EXPECT_NEAR(p.hidden_volume, 11 * 80 * kWidth * kHeight, 1e-3);
  EXPECT_EQ(p.before_line, -1);
  EXPECT_EQ(WithStartPurge(enough, p), enough.text);
  StartPurgeOptions off;
  off.enabled = false;
  const Toolpath short_lead = ReadToolpath(Slice(1, true));
  EXPECT_EQ(PlanStartPurge(short_lead, DefaultVisibility(), ShippedGuess(), off).before_line, -1);
  // A seen skirt (--visibility skirt=1): nothing is hidden before it, and the purge comes first.
  Visibility seen_skirt = DefaultVisibility();
  seen_skirt.weight[static_cast<std::size_t>(Feature::kSkirt)] = 1;
  EXPECT_EQ(PlanStartPurge(short_lead, seen_skirt, ShippedGuess(), {}).hidden_volume, 0);
}

TEST(PaintStartPurge, RefusesAPurgeThatFitsNeitherSideOfTheBed) {
  const Toolpath path = ReadToolpath(Slice(1, true));
  StartPurgeOptions o;
  o.bed_size = std::array<double, 2>{100, 70};  // the 22 rows reach y 27.55 in front: they fit
  EXPECT_NO_THROW(PlanStartPurge(path, DefaultVisibility(), ShippedGuess(), o));
  // A nozzle of more lag: 8 + 20 ln(1e5) - 7.2 = 231.1 mm^3, 2567 mm of bead, 85 rows 37.8 mm
  // deep: in front they would reach y 37 - 37.8 < 2, behind y 63 + 37.8 > 68.
  VolumeNozzle slow = ShippedGuess();
  slow.mixing_volume = 20;
  try {
    PlanStartPurge(path, DefaultVisibility(), slow, o);
    ADD_FAILURE() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("--no-start-purge"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace fusedep
