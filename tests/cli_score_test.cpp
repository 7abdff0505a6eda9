// fusedep score end to end: fusedep's own painted files in every dialect score as paint said they
// would, hand-written virtual tools and stored mixes on a real slice, a per-layer mixing script
// of the kind slicers ship against paint of the same object and colours, and bad input (exit 1,
// one line, no outputs).
#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>

#include "color/color_space.h"
#include "color/materials.h"
#include "image/image.h"
#include "support/painted_gcode.h"
#include "support/run_cli.h"
#include "support/temp_dir.h"
#include "util/files.h"

namespace fusedep {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using testing::PaintData;
using testing::Quote;
using testing::RunFusedep;

const char* const kErrorKeys[] = {"de76_mean",   "de76_median",   "de76_p95",
                                  "de2000_mean", "de2000_median", "de2000_p95"};
const std::string kBands = "gradient:z:#e02020,#f0d020,#2040e0,#20a040";

class CliScore : public testing::SlicingCliTest {
 protected:
  // The shipped printer with one key's value replaced (as its JSON text).
  std::string Printer(const std::string& key, const std::string& value) {
    std::string text = ReadFile(PaintData("data/printers/mixing-5.json"));
    const auto k = text.find("\"" + key + "\":");
    const auto end = text.find(',', k);
    text.replace(k, end - k, "\"" + key + "\": " + value);
    const fs::path p = dir_ / ("printer-" + key + ".json");
    std::ofstream(p) << text;
    return p.string();
  }
  std::string File(const std::string& name, const std::string& text) {
    std::ofstream(dir_ / name) << text;
    return (dir_ / name).string();
  }
  testing::CliResult Run(const std::string& args) const { return RunFusedep(args, Env()); }
  static json Metrics(const fs::path& dir) { return json::parse(ReadFile(dir / "metrics.json")); }
};

class CliScoreDialect : public CliScore, public ::testing::WithParamInterface<std::string> {};

// Paint writes the file in one dialect; score reads it back and must find what paint's `written`
// block says the file deposits: the same steps, and the same figures within 1e-3 (the file
// changes mix where its E, rounded to 5 decimals, reaches a run's end, and a split shorter than
// the 0.5 um of the printed coordinates joins the next piece: shifts below 1e-4 mm^3, a 5000th
// of a step; measured differences are about 1e-6).
TEST_P(CliScoreDialect, ScoringPaintsFileGivesThePaintedFigures) {
  const std::string dialect = GetParam();
  const std::string gcode = Slice("box");
  const std::string printer = dialect == "rrf" ? Printer("gcode_flavor", "\"rrf\"")
                                               : Printer("marlin_mixing", "\"" + dialect + "\"");
  const std::string common = " --color " + Quote(kBands) + " --printer " + Quote(printer);
  const fs::path painted = dir_ / "paint", scored = dir_ / "score";
  auto r = Run("paint " + Quote(gcode) + " -o " + Quote(painted.string()) + common);
  ASSERT_EQ(r.status, 0) << r.output;
  r = Run("score " + Quote((painted / "painted.gcode").string()) + " -o " + Quote(scored.string()) +
          common);
  ASSERT_EQ(r.status, 0) << r.output;
  const json p = Metrics(painted), s = Metrics(scored);
  EXPECT_EQ(s["steps"], p["steps"]);
  EXPECT_EQ(s["visible_steps"], p["visible_steps"]);
  EXPECT_EQ(s["steps_without_mix"], 0);
  for (const char* k : kErrorKeys)
    EXPECT_NEAR(s[k].get<double>(), p["written"][k].get<double>(), 1e-3) << k;
  EXPECT_EQ(s["flavor"], dialect == "rrf" ? "rrf" : "marlin");
  const std::map<std::string, std::string> commands = {
      {"m165", "M165"}, {"m163", "M163, M164"}, {"g1", "G1 factors"}, {"rrf", "M567"}};
  EXPECT_EQ(s["mix_commands"], commands.at(dialect));
  EXPECT_EQ(s["mix_changes"], p["mix_changes"]);
}

INSTANTIATE_TEST_SUITE_P(Dialects, CliScoreDialect, ::testing::Values("m165", "m163", "g1", "rrf"));

// Written without merging at 8 decimals, the file is the plan: score gives paint's own figures
// (each fraction within 1e-8 of the plan; measured differences about 1e-5).
TEST_F(CliScore, ScoringAnUnmergedPaintGivesThePlansFigures) {
  const std::string gcode = Slice("box");
  const std::string common =
      " --color " + Quote(kBands) + " --printer " + Quote(Printer("mix_decimals", "8"));
  const fs::path painted = dir_ / "paint", scored = dir_ / "score";
  auto r = Run("paint " + Quote(gcode) + " -o " + Quote(painted.string()) + common +
               " --merge-tolerance 0");
  ASSERT_EQ(r.status, 0) << r.output;
  r = Run("score " + Quote((painted / "painted.gcode").string()) + " -o " + Quote(scored.string()) +
          common);
  ASSERT_EQ(r.status, 0) << r.output;
  const json p = Metrics(painted), s = Metrics(scored);
  for (const char* k : kErrorKeys) EXPECT_NEAR(s[k].get<double>(), p[k].get<double>(), 1e-3) << k;
}

// Inserts, after each PrusaSlicer layer marker, a selection of tool 5 or 6 (even, odd layers):
// Marlin virtual tools stored at the top, or RepRapFirmware tools defined there.
std::string AlternateTools(const std::string& slice, const std::string& top, int first) {
  std::istringstream in(slice);
  std::string line, out;
  int layer = 0;
  while (std::getline(in, line)) {
    out += line + "\n";
    if (line.rfind("M107", 0) == 0 && !top.empty() && out.find(top) == std::string::npos)
      out += top;
    if (line == ";LAYER_CHANGE") out += "T" + std::to_string(first + layer++ % 2) + "\n";
  }
  return out;
}

TEST_F(CliScore, HandWrittenVirtualToolsAndStoredMixes) {
  const std::string slice = ReadFile(Slice("box"));
  // Mix a: 2 : 1 cyan and white; mix b: magenta and yellow halves.
  const std::string marlin =
      "M163 S0 P2\nM163 S4 P1\nM164 S5\nM163 S0 P0\nM163 S4 P0\nM163 S1 P1\nM163 S2 P1\nM164 S6\n";
  const std::string rrf =
      "M563 P5 D0:4 H1\nM567 P5 E0.6666667:0.3333333\nM563 P6 D2:1 H1 S\"b\"\nM567 P6 E0.5:0.5\n";
  const fs::path a = dir_ / "marlin", b = dir_ / "rrf";
  auto r = Run("score " + Quote(File("marlin.gcode", AlternateTools(slice, marlin, 5))) + " -o " +
               Quote(a.string()));
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_NE(r.output.find("against its own commanded mixes"), std::string::npos) << r.output;
  r = Run("score " + Quote(File("rrf.gcode", AlternateTools(slice, rrf, 5))) + " -o " +
          Quote(b.string()));
  ASSERT_EQ(r.status, 0) << r.output;
  const json m = Metrics(a), n = Metrics(b);
  EXPECT_EQ(m["flavor"], "marlin");
  EXPECT_EQ(m["mix_commands"], "M163, M164, T");
  EXPECT_EQ(n["flavor"], "rrf");
  EXPECT_EQ(n["mix_commands"], "T, M563, M567");
  EXPECT_TRUE(m["de76_mean"].is_null());
  // The same mixes (to RRF's 7 decimals) through two firmwares: the same deposit.
  for (const char* k : kErrorKeys)
    EXPECT_NEAR(m["commanded"][k].get<double>(), n["commanded"][k].get<double>(), 1e-4) << k;
  // Every step fully inside an odd layer commands mix b.
  std::istringstream csv(ReadFile(a / "deposit.csv"));
  std::string line;
  std::getline(csv, line);
  EXPECT_EQ(line.substr(0, 44), "step,layer,x,y,z,weight,cmd_cyan,cmd_magenta");
  std::vector<std::vector<double>> rows;
  while (std::getline(csv, line)) {
    std::vector<double> row;
    std::istringstream cells(line);
    for (std::string c; std::getline(cells, c, ',');) row.push_back(std::stod(c));
    rows.push_back(row);
  }
  EXPECT_EQ(static_cast<int>(rows.size()), m["steps"].get<int>());
  int checked = 0;
  for (std::size_t t = 1; t + 1 < rows.size(); ++t) {
    const double layer = rows[t][1];
    if (rows[t - 1][1] != layer || rows[t + 1][1] != layer || static_cast<int>(layer) % 2 == 0)
      continue;
    EXPECT_NEAR(rows[t][6 + 1], 0.5, 1e-6) << t;  // magenta
    EXPECT_NEAR(rows[t][6 + 2], 0.5, 1e-6) << t;  // yellow
    ++checked;
  }
  EXPECT_GT(checked, 100);
  EXPECT_EQ(LoadImage(a / "preview.png").width, 2 * 360);  // commanded, deposit
  EXPECT_NE(ReadFile(a / "layers.svg").find("<polyline"), std::string::npos);
}

// The sRGB hex of a material's own colour (its reflectance, encoded).
std::string Hex(const Material& m) {
  std::string s = "#";
  for (int i = 0; i < 3; ++i) {
    const auto v = static_cast<int>(std::lround(color::LinearToSrgb(m.reflectance[i]) * 255));
    const char* digits = "0123456789abcdef";
    s += digits[v / 16];
    s += digits[v % 16];
  }
  return s;
}

// A ColorMix-style two-filament blend (yellow at the bottom to cyan at the top, one M163/M164
// per layer) against fusedep paint of the same object and the same gradient; both files scored
// by fusedep score against that gradient.
TEST_F(CliScore, PerLayerBlendScriptAgainstPaint) {
  if (std::system("command -v python3 >/dev/null 2>&1") != 0) GTEST_SKIP() << "no python3";
  const std::string gcode = Slice("vase");
  const Materials materials = LoadMaterials(DefaultMaterialsPath());
  const std::string source =
      "gradient:z:" + Hex(materials.items[2]) + "," + Hex(materials.items[0]);  // yellow, cyan
  const fs::path blend = dir_ / "blend.gcode";
  const std::string script = "python3 " + Quote(PaintData("tests/support/per_layer_blend.py")) +
                             " " + Quote(gcode) + " " + Quote(blend.string()) +
                             " --stops '0,0,1,0,0;1,0,0,0,0'";
  ASSERT_EQ(std::system(script.c_str()), 0) << script;
  const fs::path scored = dir_ / "blend", painted = dir_ / "paint";
  auto r = Run("score " + Quote(blend.string()) + " --color " + Quote(source) + " -o " +
               Quote(scored.string()));
  ASSERT_EQ(r.status, 0) << r.output;
  r = Run("paint " + Quote(gcode) + " --planner delay --color " + Quote(source) + " -o " +
          Quote(painted.string()));
  ASSERT_EQ(r.status, 0) << r.output;
  // What paint's file deposits: its `written` figures, which score reproduces (above).
  const json script_score = Metrics(scored), paint_metrics = Metrics(painted);
  const json paint_score = paint_metrics["written"];
  EXPECT_EQ(script_score["mix_commands"], "M163, M164");
  EXPECT_EQ(script_score["layers"], paint_metrics["layers"]);
  // The script's layers command yellow (1 - f) + cyan f, f = layer / (layers - 1).
  const int layers = script_score["layers"];
  std::istringstream csv(ReadFile(scored / "deposit.csv"));
  std::string line;
  std::getline(csv, line);
  int checked = 0;
  std::vector<double> prev, row, next;
  auto read = [&](std::vector<double>& v) {
    v.clear();
    if (!std::getline(csv, line)) return false;
    std::istringstream cells(line);
    for (std::string c; std::getline(cells, c, ',');) v.push_back(std::stod(c));
    return true;
  };
  read(prev);
  read(row);
  while (read(next)) {
    if (prev[1] == row[1] && next[1] == row[1] && row[1] >= 0) {
      const double f = row[1] / (layers - 1);
      EXPECT_NEAR(row[6 + 0], f, 2e-4) << line;  // printed at 4 decimals, then normalised
      EXPECT_NEAR(row[6 + 2], 1 - f, 2e-4) << line;
      ++checked;
    }
    prev.swap(row);
    row.swap(next);
  }
  EXPECT_GT(checked, 1000);
  // paint plans for the lag and for the gradient's colours; the script blends filaments per layer.
  const double script_mean = script_score["de76_mean"], paint_mean = paint_score["de76_mean"];
  RecordProperty("script_de76_mean", std::to_string(script_mean));
  RecordProperty("paint_de76_mean", std::to_string(paint_mean));
  EXPECT_LT(paint_mean, 0.5 * script_mean);
  EXPECT_LT(paint_score["de76_p95"].get<double>(), script_score["de76_p95"].get<double>());
  EXPECT_EQ(LoadImage(scored / "preview.png").width, 3 * 360);  // target, commanded, deposit
}

TEST_F(CliScore, BadInputIsOneLineAndNoOutput) {
  struct Case {
    std::string file, args, expect;
  };
  const std::string move = "M83\nG1 X10 Y10 E1\n";
  // One case per kind of failure; the messages of every refused command are checked in
  // mix_reader_test.cpp and paint_file_mixes_test.cpp.
  const std::vector<Case> cases = {
      {File("plain.gcode", move), "", "no mix commands"},
      {File("vtool.gcode", "M165 A1\n" + move + "T5\n" + move), "",
       "G-code line 4: T5 selects virtual tool 5, which the file never defines"},
      {File("rrf-tool.gcode", "M567 P0 E1:0:0:0:0\n" + move + "M567 P3 E1\n"),
       "--color " + Quote(kBands),
       "G-code line 4: M567 P3 sets the mix of tool 3, which is not defined"},
      {(dir_ / "absent.gcode").string(), "", "absent.gcode"},
  };
  for (const Case& c : cases) {
    const fs::path out = dir_ / "bad";
    const auto r = Run("score " + Quote(c.file) + " " + c.args + " -o " + Quote(out.string()));
    EXPECT_EQ(r.status, 1) << c.file << ": " << r.output;
    EXPECT_EQ(r.output.rfind("fusedep: error: ", 0), 0u) << r.output;
    EXPECT_NE(r.output.find(c.expect), std::string::npos) << r.output;
    if (c.expect.rfind("G-code line", 0) == 0) {
      EXPECT_NE(r.output.find(c.file + ": G-code line"), std::string::npos) << r.output;
    }
    EXPECT_EQ(std::count(r.output.begin(), r.output.end(), '\n'), 1) << r.output;
    for (const char* f : {"metrics.json", "preview.png", "layers.svg", "deposit.csv"})
      EXPECT_FALSE(fs::exists(out / f)) << c.file << " " << f;
  }
}

}  // namespace
}  // namespace fusedep
