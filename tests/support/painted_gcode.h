// Reads slicer and painted G-code back the way a mixing printer runs it, independently of
// src/paint: positions (G90/G91), E (M82/M83, G92), and the mix in force from Marlin's M165,
// M163/M164 and G1 A..I or RRF's M567; and slices meshes with PrusaSlicer when it is installed.
#pragma once
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include "support/gcode_reader.h"
#include "support/temp_dir.h"

namespace fusedep::testing {

struct RunMove {
  int line = 0;  // 0-based
  std::string text;
  double x0 = 0, y0 = 0, z0 = 0, x1 = 0, y1 = 0, z1 = 0;
  double e = 0;             // E delta, mm
  double deposit = 0;       // what leaves the nozzle beyond a pending retraction
  std::vector<double> mix;  // in force for this move (normalised); empty before the first
};

struct RunProgram {
  std::vector<std::string> lines;
  std::vector<RunMove> moves;
};

inline std::vector<std::string> SplitLines(const std::string& text) {
  std::vector<std::string> lines;
  std::istringstream in(text);
  std::string line;
  while (std::getline(in, line)) lines.push_back(line);
  return lines;
}

inline RunProgram RunGcode(const std::string& text, std::size_t n) {
  static const std::string kLetters = "ABCDHI";
  RunProgram p;
  p.lines = SplitLines(text);
  double pos[4] = {0, 0, 0, 0};
  bool rel_xyz = false, rel_e = false;
  double retracted = 0;
  std::vector<double> mix, collector(n, 0.0);
  auto normalised = [](std::vector<double> v) {
    double s = 0;
    for (double x : v) s += x;
    for (double& x : v) x /= s;
    return v;
  };
  for (std::size_t i = 0; i < p.lines.size(); ++i) {
    const GcodeCommand c = ParseGcodeLine(p.lines[i]);
    if (c.code == "G90") rel_xyz = false;
    if (c.code == "G91") rel_xyz = true;
    if (c.code == "M82") rel_e = false;
    if (c.code == "M83") rel_e = true;
    if (c.code == "G92") {
      const char* axes = "XYZE";
      for (int k = 0; k < 4; ++k)
        if (c.Has(axes[k])) pos[k] = c.Num(axes[k]);
    }
    if (c.code == "M165") {
      std::vector<double> raw(n, 0.0);
      for (std::size_t k = 0; k < n; ++k)
        if (c.Has(kLetters[k])) raw[k] = c.Num(kLetters[k]);
      mix = normalised(raw);
    }
    if (c.code == "M163") collector.at(static_cast<std::size_t>(c.Num('S'))) = c.Num('P');
    if (c.code == "M164") mix = normalised(collector);
    if (c.code == "M567") {
      std::vector<double> raw;
      std::istringstream ratios(c.Text('E'));
      std::string r;
      while (std::getline(ratios, r, ':')) raw.push_back(std::stod(r));
      raw.resize(n, 0.0);
      mix = raw;
    }
    if (c.code != "G0" && c.code != "G1") continue;
    if (c.Has('A')) {
      std::vector<double> raw(n, 0.0);
      for (std::size_t k = 0; k < n; ++k)
        if (c.Has(kLetters[k])) raw[k] = c.Num(kLetters[k]);
      mix = normalised(raw);
    }
    RunMove m;
    m.line = static_cast<int>(i);
    m.text = p.lines[i];
    m.x0 = pos[0], m.y0 = pos[1], m.z0 = pos[2];
    const char* axes = "XYZ";
    for (int k = 0; k < 3; ++k)
      if (c.Has(axes[k])) pos[k] = (rel_xyz ? pos[k] : 0) + c.Num(axes[k]);
    if (c.Has('E')) {
      m.e = rel_e ? c.Num('E') : c.Num('E') - pos[3];
      pos[3] = rel_e ? pos[3] + m.e : c.Num('E');
    }
    if (m.e < 0) retracted -= m.e;
    if (m.e > 0) {
      const double repaid = std::min(retracted, m.e);
      retracted -= repaid;
      m.deposit = m.e - repaid;
    }
    m.x1 = pos[0], m.y1 = pos[1], m.z1 = pos[2];
    m.mix = mix;
    p.moves.push_back(m);
  }
  return p;
}

inline bool IsInserted(const std::string& line) {
  for (const char* p : {"M165", "M163", "M164", "M567", "; painted by", "; mix channel",
                        "; nozzle:", "; mixes merged"})
    if (line.rfind(p, 0) == 0) return true;
  return false;
}

// The line without its E word and mix factors (what a split keeps from the original line).
inline std::string Skeleton(const std::string& line) {
  std::string out;
  std::istringstream in(line.substr(0, line.find(';')));
  std::string w;
  while (in >> w)
    if (std::string("EABCDHI").find(w[0]) == std::string::npos || out.empty()) out += w + " ";
  return out + (line.find(';') == std::string::npos ? "" : line.substr(line.find(';')));
}

// What CheckCorrespondence found: original moves split, and pieces added.
struct Correspondence {
  int split_moves = 0, pieces = 0;
};

// Walks the original and the painted file side by side: every original line that is not an
// extruding move is in the painted file unchanged and in order (after the inserted mix commands
// and header); every extruding move is a run of G1 pieces ending in the original line (its E
// value changed), each piece ending on the original segment, further along it, and their E adding
// up to the original E within 1e-9 mm.
inline Correspondence CheckCorrespondence(const RunProgram& orig, const RunProgram& painted) {
  std::map<int, const RunMove*> orig_move, painted_move;
  for (const RunMove& m : orig.moves) orig_move[m.line] = &m;
  for (const RunMove& m : painted.moves) painted_move[m.line] = &m;
  Correspondence c;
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

// Slices `stl` with PrusaSlicer and `ini` into `out`; false when prusa-slicer is not installed
// (the caller skips) or the slice failed (the caller fails).
inline bool HavePrusaSlicer() {
  return std::system("command -v prusa-slicer >/dev/null 2>&1") == 0;
}

inline std::string Slice(const std::filesystem::path& stl, const std::filesystem::path& ini,
                         const std::filesystem::path& out) {
  const std::string cmd = "prusa-slicer --export-gcode --load '" + ini.string() + "' --output '" +
                          out.string() + "' '" + stl.string() + "' >/dev/null 2>&1";
  EXPECT_EQ(std::system(cmd.c_str()), 0) << cmd;
  std::ifstream in(out);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

inline std::filesystem::path PaintData(const std::string& rel) {
  return std::filesystem::path(FUSEDEP_SOURCE_DIR) / rel;
}

// The fixture of the command-line tests on PrusaSlicer slices of the bundled meshes: skipped
// when prusa-slicer is not installed, a temporary folder, and one gamut-table cache shared by
// every such test (the cache is keyed by the materials' hash).
class SlicingCliTest : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!HavePrusaSlicer()) GTEST_SKIP() << "prusa-slicer is not installed";
  }
  // data/models/MODEL.stl sliced with data/slicer/prusa-0.4mm.ini into the folder.
  std::string Slice(const std::string& model) {
    const std::filesystem::path out = dir_ / (model + ".gcode");
    testing::Slice(PaintData("data/models/" + model + ".stl"),
                   PaintData("data/slicer/prusa-0.4mm.ini"), out);
    return out.string();
  }
  std::string Env() const {
    return "FUSEDEP_CACHE_DIR='" +
           (std::filesystem::temp_directory_path() / "fusedep-paint-test-cache").string() + "'";
  }
  TempDir dir_;
};

}  // namespace fusedep::testing
