// Scoring a mixed file (paint/score.h) on hand-written files: the simulated chamber against the
// closed-form solution of the volume model, and one set of mixes written in four dialects
// (Marlin virtual tools, M165, G1 factors, RepRapFirmware tools) scoring the same.
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <sstream>
#include <string>
#include <vector>

#include "color/delta_e.h"
#include "color/materials.h"
#include "paint/score.h"
#include "util/error.h"

namespace fusedep {
namespace {

// A filament of 1 mm^2 cross-section, so that E is volume in mm^3.
const double kUnitAreaDiameter = 2.0 / std::sqrt(std::numbers::pi);

struct Fixture {
  Materials materials = LoadMaterials(DefaultMaterialsPath());
  KubelkaMunk km{materials};
  VolumeNozzle nozzle{"test", 1.0, 2.0, {}};  // V_mix 1, V_dead 2 mm^3
  ScoreSettings settings = [] {
    ScoreSettings s;
    s.filament_diameter = kUnitAreaDiameter;
    s.step_volume = 0.1;  // n = 20 steps of dead volume
    s.preview_px = 64;
    return s;
  }();
  ScoreResult Score(const std::string& text) const {
    return ScoreGcode(ReadToolpath(text), nullptr, nullptr, km, materials.Names(), nozzle,
                      settings);
  }
};

// The rows of deposit.csv as numbers (the header dropped).
std::vector<std::vector<double>> Rows(const std::string& csv) {
  std::vector<std::vector<double>> rows;
  std::istringstream in(csv);
  std::string line;
  std::getline(in, line);
  while (std::getline(in, line)) {
    std::vector<double> r;
    std::istringstream f(line);
    std::string cell;
    while (std::getline(f, cell, ',')) r.push_back(std::stod(cell));
    rows.push_back(r);
  }
  return rows;
}

TEST(PaintScore, ChamberFollowsTheClosedFormOfTheVolumeModel) {
  const Fixture f;
  // One seen wall of 10 mm^3 in pure yellow (channel C), set before it starts.
  const ScoreResult r = f.Score("M83\n;TYPE:External perimeter\nM165 C1\nG1 X50 E10\n");
  EXPECT_EQ(r.metrics["steps"], 100);
  EXPECT_EQ(r.metrics["nozzle"]["delay_steps"], 20);
  EXPECT_TRUE(r.metrics["de76_mean"].is_null());  // no colour source
  const auto rows = Rows(r.deposit_csv);
  ASSERT_EQ(rows.size(), 100u);
  // Columns: step layer x y z weight, cmd x 5, dep x 5, deposit rgb, de76_commanded.
  ASSERT_EQ(rows[0].size(), 6u + 5 + 5 + 3 + 1);
  // dM/dv = (u(v - V_dead) - M) / V_mix from M = uniform: M = uniform until v = V_dead, then
  // u + (uniform - u) exp(-(v - V_dead) / V_mix), here at each step's end v = (t + 1) 0.1.
  for (int t : {0, 10, 19, 20, 21, 35, 60, 99}) {
    EXPECT_EQ(rows[t][5], 1.0);  // an external perimeter: seen
    const double v = (t + 1) * 0.1;
    const double decay = v <= 2.0 ? 1.0 : std::exp(-(v - 2.0) / 1.0);
    for (int i = 0; i < 5; ++i) {
      const double u = i == 2 ? 1.0 : 0.0;
      EXPECT_NEAR(rows[t][6 + 5 + i], u + (0.2 - u) * decay, 1e-6) << "step " << t << " " << i;
      EXPECT_NEAR(rows[t][6 + i], u, 1e-6);
    }
  }
  // Against its own commands: the first step deposits the uniform mix where yellow was asked.
  const auto lab_u = f.km.Lab(std::vector<double>{0, 0, 1, 0, 0}.data());
  const auto lab_d = f.km.Lab(std::vector<double>(5, 0.2).data());
  EXPECT_NEAR(rows[0].back(), color::DeltaE76(lab_u, lab_d), 1e-4);
  // The 20 first steps deposit the uniform mix; after them the error falls step by step.
  for (int t = 1; t < 100; ++t) {
    if (t < 20) {
      EXPECT_EQ(rows[t].back(), rows[0].back()) << t;
    } else {
      EXPECT_LT(rows[t].back(), rows[t - 1].back()) << t;
    }
  }
  // Median over the 100 equally weighted steps: the 50th smallest error. The errors fall with t
  // from step 20 on (the 20 first are equal and the largest), so it is step 50's.
  EXPECT_NEAR(r.metrics["commanded"]["de76_median"].get<double>(), rows[50].back(), 1e-4);
  EXPECT_EQ(r.preview.width, 2 * 64);  // commanded and deposit
}

// Four layers of seen wall, 2 mm^3 each, alternating between two mixes, written in one dialect.
std::string Alternating(const std::string& dialect) {
  const std::vector<double> a = {0.6, 0, 0.3, 0, 0.1}, b = {0, 0.5, 0, 0.25, 0.25};
  auto m163 = [](const std::vector<double>& m, int tool) {
    std::string s;
    for (int i = 0; i < 5; ++i)
      s += "M163 S" + std::to_string(i) + " P" + std::to_string(m[i] * 4) + "\n";  // weights
    return s + "M164 S" + std::to_string(tool) + "\n";
  };
  auto words = [](const std::vector<double>& m, const char* sep, bool letters) {
    std::string s;
    for (int i = 0; i < 5; ++i)
      s += (letters ? std::string(" ") + "ABCDH"[i] : std::string(i ? sep : "")) +
           std::to_string(m[i]);
    return s;
  };
  std::string s = "M83\n";
  if (dialect == "vtools") s += m163(a, 6) + m163(b, 7);
  if (dialect == "rrf")
    s += "M563 P1 D0:1:2:3:4 H1\nM563 P2 D4:3:2:1:0 H1\nM567 P1 E" + words(a, ":", false) +
         "\nM567 P2 E" + words({b[4], b[3], b[2], b[1], b[0]}, ":", false) + "\n";
  for (int layer = 0; layer < 4; ++layer) {
    const auto& m = layer % 2 ? b : a;
    s += ";LAYER_CHANGE\n;Z:" + std::to_string(0.2 * (layer + 1)) + "\n;TYPE:External perimeter\n";
    if (dialect == "vtools") s += layer % 2 ? "T7\n" : "T6\n";
    if (dialect == "rrf") s += layer % 2 ? "T2\n" : "T1\n";
    if (dialect == "m165") s += "M165" + words(m, "", true) + "\n";
    s += "G1 X10 Y0 Z" + std::to_string(0.2 * (layer + 1)) + " E1";
    s += dialect == "g1" ? words(m, "", true) + "\n" : "\n";
    s += "G1 X10 Y10 E1\n";
  }
  return s;
}

TEST(PaintScore, VirtualToolsStoredMixesAndDirectMixesScoreTheSame) {
  const Fixture f;
  const ScoreResult vtools = f.Score(Alternating("vtools"));
  EXPECT_EQ(vtools.metrics["flavor"], "marlin");
  EXPECT_EQ(vtools.metrics["mix_commands"], "M163, M164, T");
  // Steps inside layer 2 (steps 40..59, away from its ends) command mix a exactly.
  const auto rows = Rows(vtools.deposit_csv);
  ASSERT_EQ(rows.size(), 80u);
  EXPECT_NEAR(rows[45][6 + 0], 0.6, 1e-6);
  EXPECT_NEAR(rows[45][6 + 2], 0.3, 1e-6);
  EXPECT_NEAR(rows[65][6 + 3], 0.25, 1e-6);
  EXPECT_EQ(rows[45][1], 2);  // its layer
  for (const char* d : {"m165", "g1", "rrf"}) {
    SCOPED_TRACE(d);
    const ScoreResult r = f.Score(Alternating(d));
    EXPECT_EQ(r.deposit_csv, vtools.deposit_csv);
    for (const auto& [key, value] : vtools.metrics["commanded"].items())
      EXPECT_NEAR(r.metrics["commanded"][key].get<double>(), value.get<double>(), 1e-9) << key;
  }
  EXPECT_EQ(f.Score(Alternating("rrf")).metrics["flavor"], "rrf");
  // Layer 0 deposits the default mixture first: its error against the commands is the largest.
  EXPECT_GT(vtools.metrics["commanded"]["de76_p95"].get<double>(),
            vtools.metrics["commanded"]["de76_median"].get<double>());
}

TEST(PaintScore, RefusesAFileWithoutMixes) {
  const Fixture f;
  EXPECT_THROW(f.Score("M83\n;TYPE:External perimeter\nG1 X50 E10\n"), Error);
}

}  // namespace
}  // namespace fusedep
