// Reads slicer and painted G-code back the way a mixing printer runs it, independently of
// src/paint: positions (G90/G91), E (M82/M83, G92, a retraction per tool T<n>), and the mix in
// force from Marlin's M165, M163/M164 and G1 A..I or RRF's M567; and slices meshes with
// PrusaSlicer when it is installed.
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
  std::string type;         // the last ";TYPE:" marker's name before it (PrusaSlicer, Cura)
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
  std::map<int, double> retracted;  // per tool: each has its own filament (T<n> selects one)
  int tool = 0;
  std::vector<double> mix, collector(n, 0.0);
  auto normalised = [](std::vector<double> v) {
    double s = 0;
    for (double x : v) s += x;
    for (double& x : v) x /= s;
    return v;
  };
  std::string type;
  for (std::size_t i = 0; i < p.lines.size(); ++i) {
    if (p.lines[i].rfind(";TYPE:", 0) == 0) type = p.lines[i].substr(6);
    const GcodeCommand c = ParseGcodeLine(p.lines[i]);
    if (c.code.size() > 1 && c.code[0] == 'T' &&
        c.code.find_first_not_of("0123456789", 1) == std::string::npos)
      tool = std::stoi(c.code.substr(1));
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
    if (m.e < 0) retracted[tool] -= m.e;
    if (m.e > 0) {
      const double repaid = std::min(retracted[tool], m.e);
      retracted[tool] -= repaid;
      m.deposit = m.e - repaid;
    }
    m.x1 = pos[0], m.y1 = pos[1], m.z1 = pos[2];
    m.mix = mix;
    m.type = type;
    p.moves.push_back(m);
  }
  return p;
}

inline bool IsInserted(const std::string& line) {
  for (const char* p : {"M165", "M163", "M164", "M567", "; painted by", "; mix channel",
                        "; nozzle:", "; mixes merged", "; one extruder prints"})
    if (line.rfind(p, 0) == 0) return true;
  // A move that gives the one extruder the retraction of the incoming tool (paint_writer.h).
  const std::string balance = " ; fusedep paint: tool change balance";
  return line.size() > balance.size() &&
         line.compare(line.size() - balance.size(), balance.size(), balance) == 0;
}

// Moves `i` past the lines paint inserts: mix commands and its header (IsInserted), and the
// start purge's block (start_purge.h: from "; fusedep start purge:" to "; fusedep start purge
// end"), which lays filament of its own before the slicer's first layer.
inline void SkipInserted(const std::vector<std::string>& lines, std::size_t& i) {
  while (i < lines.size()) {
    if (IsInserted(lines[i])) {
      ++i;
    } else if (lines[i].rfind("; fusedep start purge:", 0) == 0) {
      while (i < lines.size() && lines[i] != "; fusedep start purge end") ++i;
      if (i < lines.size()) ++i;
    } else {
      return;
    }
  }
}

// Whether painted line `p` is original line `o` as a painted file for one extruder may rewrite it
// (paint_writer.h): unchanged, removed (a tool change, or a temperature for another tool: the
// line commented out), or a temperature for the tool in use without its T word.
inline bool SameOrToolRewritten(const std::string& p, const std::string& o) {
  if (p == o || p == "; fusedep paint, one extruder: removed " + o) return true;
  const GcodeCommand c = ParseGcodeLine(o);
  if ((c.code != "M104" && c.code != "M109") || !c.Has('T')) return false;
  const auto t = o.find(" T" + c.Text('T'));
  return t != std::string::npos && p == o.substr(0, t) + o.substr(t + 2 + c.Text('T').size());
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

// The pieces the writer added inside the start purge's block (its rows split where the mix
// changes): an extruding move that continues the one before it in the same direction. The purge's
// own rows and connectors turn at every move, so each continuation is a split.
inline int PurgePiecesAdded(const RunProgram& painted) {
  int added = 0;
  bool in_purge = false;
  const RunMove* last = nullptr;
  std::map<int, const RunMove*> by_line;
  for (const RunMove& m : painted.moves) by_line[m.line] = &m;
  for (std::size_t i = 0; i < painted.lines.size(); ++i) {
    const std::string& l = painted.lines[i];
    if (l.rfind("; fusedep start purge:", 0) == 0) in_purge = true;
    if (l == "; fusedep start purge end") in_purge = false, last = nullptr;
    const auto m = by_line.find(static_cast<int>(i));
    if (!in_purge || m == by_line.end() || m->second->deposit <= 0) continue;
    const RunMove& p = *m->second;
    if (last) {
      const double ax = last->x1 - last->x0, ay = last->y1 - last->y0;
      const double bx = p.x1 - p.x0, by = p.y1 - p.y0;
      const double na = std::hypot(ax, ay), nb = std::hypot(bx, by);
      if (na > 0 && nb > 0 && std::abs(ax * by - ay * bx) < 1e-6 * na * nb && ax * bx + ay * by > 0)
        ++added;
    }
    last = &p;
  }
  return added;
}

// What CheckCorrespondence found: original moves split, and pieces added (the start purge's too).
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
  c.pieces = PurgePiecesAdded(painted);
  std::size_t pi = 0;
  for (std::size_t li = 0; li < orig.lines.size(); ++li) {
    SkipInserted(painted.lines, pi);
    EXPECT_LT(pi, painted.lines.size());
    if (pi >= painted.lines.size()) return c;
    const auto om = orig_move.find(static_cast<int>(li));
    if (om == orig_move.end() || om->second->deposit <= 0) {
      EXPECT_TRUE(SameOrToolRewritten(painted.lines[pi], orig.lines[li]))
          << "original line " << li + 1 << ": " << orig.lines[li] << " painted "
          << painted.lines[pi];
      ++pi;
      continue;
    }
    const RunMove& o = *om->second;
    const double len2 = std::pow(o.x1 - o.x0, 2) + std::pow(o.y1 - o.y0, 2);
    double e = 0, last_f = 0;
    int pieces = 0;
    while (true) {
      SkipInserted(painted.lines, pi);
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
  SkipInserted(painted.lines, pi);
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
