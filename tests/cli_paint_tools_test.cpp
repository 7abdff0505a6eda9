// Colour by tool: a slicer's multi-material output (tool changes T0..Tn) painted for one mixing
// extruder. A two-part object sliced by CuraEngine with two extruders paints each part in its
// tool's colour (visible DeltaE76 ordered optimal < delay < naive); a PrusaSlicer slice with a wipe
// tower takes the slicer's colours from its settings; the painted files drive one extruder and
// lay exactly the original's material; a tool without a colour is a one-line error.
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>

#include "support/paint_runs.h"
#include "support/temp_dir.h"

namespace fusedep {
namespace {

namespace fs = std::filesystem;
using testing::PaintData;
using testing::Quote;
using testing::RunFusedep;

constexpr const char* kToolColors = "tool:#e02828,#2846e6";

// The outer-wall mixes of a painted file per tool (the tool read from the removed T<n> lines).
std::array<std::vector<std::vector<double>>, 2> WallMixesByTool(const testing::RunProgram& p) {
  std::vector<int> tool_at(p.lines.size(), 0);
  int tool = 0;
  const std::string removed = "; fusedep paint, one extruder: removed T";
  for (std::size_t i = 0; i < p.lines.size(); ++i) {
    if (p.lines[i].rfind(removed, 0) == 0) tool = std::stoi(p.lines[i].substr(removed.size()));
    tool_at[i] = tool;
  }
  std::array<std::vector<std::vector<double>>, 2> out;
  for (const auto& m : p.moves)
    if (m.deposit > 0 && testing::IsOuterWall(m.type) && !m.mix.empty() && tool_at[m.line] < 2)
      out[static_cast<std::size_t>(tool_at[m.line])].push_back(m.mix);
  return out;
}

// The per-fraction median of mixes.
std::vector<double> Median(std::vector<std::vector<double>> mixes) {
  std::vector<double> med;
  for (std::size_t i = 0; !mixes.empty() && i < mixes[0].size(); ++i) {
    std::vector<double> c;
    for (const auto& m : mixes) c.push_back(m[i]);
    std::nth_element(c.begin(), c.begin() + c.size() / 2, c.end());
    med.push_back(c[c.size() / 2]);
  }
  return med;
}

double MaxDifference(const std::vector<double>& a, const std::vector<double>& b) {
  double d = 0;
  for (std::size_t i = 0; i < a.size() && i < b.size(); ++i) d = std::max(d, std::abs(a[i] - b[i]));
  return d;
}

// Expects the painted file to drive one extruder: no tool change left, and the same material laid
// on one E axis as the original lays on its tools' own.
void ExpectOneExtruder(const fs::path& original, const testing::Painted& p) {
  for (const std::string& line : p.program.lines)
    EXPECT_FALSE(line.size() > 1 && line[0] == 'T' && std::isdigit(line[1])) << line;
  double before = 0, after = 0;
  for (const auto& m : testing::RunGcode(ReadFile(original), 5).moves) before += m.deposit;
  for (const auto& m : p.program.moves) after += m.deposit;
  EXPECT_NEAR(after, before, 1e-6);
  EXPECT_TRUE(p.metrics["tools"]["one_extruder"].get<bool>());
  EXPECT_GT(p.metrics["tools"]["tool_changes_removed"].get<int>(), 2);
}

class CliPaintTools : public ::testing::Test {
 protected:
  testing::TempDir dir_;
};

// Two boxes side by side, one object of two parts: the left one extruder 0's, the right one
// extruder 1's. Cura switches tools on every layer, retracting the idle tool 20 mm.
TEST_F(CliPaintTools, ATwoPartObjectPaintsEachPartInItsToolsColour) {
  if (const std::string why = testing::CuraMissing(); !why.empty()) GTEST_SKIP() << why;
  const fs::path gcode = dir_ / "two-part.gcode";
  const fs::path box = PaintData("data/models/box.stl");
  testing::SliceCura({{box, 0, {"mesh_position_x=-6"}}, {box, 1, {"mesh_position_x=6"}}}, {}, gcode,
                     2);
  // Optimal, delay and naive with the shipped nozzle (changes take about 31 mm^3: hidden infill
  // and inner walls are the buffer).
  const fs::path out = dir_ / "optimal";
  const auto r = RunFusedep("paint " + Quote(gcode.string()) + " --color " + kToolColors + " -o " +
                                Quote(out.string()) + " --planner optimal --compare delay,naive",
                            testing::Env());
  ASSERT_EQ(r.status, 0) << r.output;
  const auto m = nlohmann::json::parse(ReadFile(out / "metrics.json"));
  const double optimal = m["de76_mean"], delay = m["baselines"][0]["de76_mean"],
               naive = m["baselines"][1]["de76_mean"];
  EXPECT_LT(optimal, delay);
  EXPECT_LT(delay, naive);
  testing::Painted painted{m, testing::RunGcode(ReadFile(out / "painted.gcode"), 5), r.output};
  testing::CheckCorrespondence(testing::RunGcode(ReadFile(gcode), 5), painted.program);
  ExpectOneExtruder(gcode, painted);
  // Naive: each part's walls carry its tool's colour's mix, the mix a uniform paint of that
  // colour puts on every wall.
  const testing::Painted p =
      testing::PaintNaive(gcode, std::string("--color ") + kToolColors, dir_ / "naive");
  const auto by_tool = WallMixesByTool(p.program);
  ASSERT_GT(by_tool[0].size(), 50u);
  ASSERT_GT(by_tool[1].size(), 50u);
  const testing::Painted red =
      testing::PaintNaive(gcode, "--color 'gradient:z:#e02828,#e02828'", dir_ / "red");
  const auto red_walls = WallMixesByTool(red.program);
  EXPECT_LT(MaxDifference(Median(by_tool[0]), Median(red_walls[0])), 0.02);
  EXPECT_GT(MaxDifference(Median(by_tool[0]), Median(by_tool[1])), 0.2);
  int off = 0;
  for (int t = 0; t < 2; ++t)
    for (const auto& mix : by_tool[static_cast<std::size_t>(t)])
      off += MaxDifference(mix, Median(by_tool[static_cast<std::size_t>(t)])) > 0.02;
  EXPECT_LT(off, static_cast<int>(by_tool[0].size() + by_tool[1].size()) / 20);
}

// PrusaSlicer, walls by extruder 2 and the rest by extruder 1, with a wipe tower: without
// --color the tools take the colours of the slicer's settings (extruder_colour); the wipe tower is
// buffer, not the object.
TEST_F(CliPaintTools, APrusaSliceWithAWipeTowerTakesTheSlicersColours) {
  if (!testing::HavePrusaSlicer()) GTEST_SKIP() << "prusa-slicer is not installed";
  const fs::path gcode = dir_ / "walls.gcode";
  const std::string text = testing::SliceWith(
      PaintData("data/models/box.stl"),
      "wipe_tower = 1\nextruder_colour = #e02828;#2846e6\nnozzle_diameter = 0.4,0.4\n"
      "filament_diameter = 1.75,1.75\nretract_length = 0.8,0.8",
      gcode, "--perimeter-extruder 2");
  ASSERT_NE(text.find(";TYPE:Wipe tower"), std::string::npos);
  const testing::Painted p = testing::PaintNaive(gcode, "", dir_ / "out");
  ASSERT_TRUE(p.metrics.is_object());
  EXPECT_EQ(p.metrics["frames"][0]["color"], "tool");
  const auto& frame = p.metrics["frames"][0];
  EXPECT_LT(frame["hi"][0].get<double>() - frame["lo"][0].get<double>(), 13.0);  // the 12 mm box
  ExpectOneExtruder(gcode, p);
  const auto by_tool = WallMixesByTool(p.program);
  ASSERT_GT(by_tool[1].size(), 50u);
  EXPECT_TRUE(by_tool[0].empty());  // every outer wall is extruder 2's (T1)
  const testing::Painted blue =
      testing::PaintNaive(gcode, "--color 'gradient:z:#2846e6,#2846e6'", dir_ / "blue");
  EXPECT_LT(MaxDifference(Median(by_tool[1]), Median(WallMixesByTool(blue.program)[1])), 0.02);
}

TEST_F(CliPaintTools, AToolWithoutAColourIsOneLineAndNoOutput) {
  if (const std::string why = testing::CuraMissing(); !why.empty()) GTEST_SKIP() << why;
  const fs::path gcode = dir_ / "two-part.gcode", one = dir_ / "one.gcode";
  const fs::path box = PaintData("data/models/box.stl");
  testing::SliceCura({{box, 0, {"mesh_position_x=-6"}}, {box, 1, {"mesh_position_x=6"}}}, {}, gcode,
                     2);
  testing::SliceCura({{box, 0, {}}}, {}, one);
  struct Case {
    fs::path gcode;
    std::string color, expect;
  };
  const Case cases[] = {
      {gcode, "--color tool:#e02828", "no colour for tool T1 (1 given)"},
      {gcode, "", "no colour for tool T0 (the G-code names no tool colours)"},  // Cura's header
      {one, "", "--color is required"},
  };
  for (const Case& c : cases) {
    const fs::path out = dir_ / "bad";
    const auto r = RunFusedep(
        "paint " + Quote(c.gcode.string()) + " " + c.color + " -o " + Quote(out.string()),
        testing::Env());
    EXPECT_EQ(r.status, 1) << r.output;
    EXPECT_NE(r.output.find("fusedep: error: "), std::string::npos) << r.output;
    EXPECT_NE(r.output.find(c.expect), std::string::npos) << r.output;
    EXPECT_EQ(std::count(r.output.begin(), r.output.end(), '\n'), 1) << r.output;
    EXPECT_FALSE(fs::exists(out / "painted.gcode"));
  }
}

}  // namespace
}  // namespace fusedep
