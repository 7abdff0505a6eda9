// Slicing test meshes with PrusaSlicer (with extra settings) and with CuraEngine (Cura's own
// engine, headless, with its stock start code), and reading back the mixes a painted file puts on
// the object's visible walls, to compare two paints of the same object.
#pragma once
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <sstream>
#include <string>
#include <tuple>
#include <vector>

#include "support/painted_gcode.h"

namespace fusedep::testing {

// The key of an ini line "key = value" ("" for comments and blank lines).
inline std::string IniKey(const std::string& line) {
  if (line.empty() || line[0] == '#') return "";
  return line.substr(0, line.find_first_of(" ="));
}

// Slices `stl` with the project's PrusaSlicer config, its keys replaced or added by `extra` (ini
// lines; PrusaSlicer refuses a key twice), into `out` (the config is written beside it), with
// `args` added to the command line. Returns the G-code.
inline std::string SliceWith(const std::filesystem::path& stl, const std::string& extra,
                             const std::filesystem::path& out, const std::string& args = "") {
  const std::filesystem::path ini = out.string() + ".ini";
  {
    std::set<std::string> replaced;
    std::istringstream extras(extra);
    for (std::string line; std::getline(extras, line);) replaced.insert(IniKey(line));
    std::ifstream base(PaintData("data/slicer/prusa-0.4mm.ini"));
    std::ofstream o(ini);
    for (std::string line; std::getline(base, line);)
      if (!replaced.count(IniKey(line)) || IniKey(line).empty()) o << line << "\n";
    o << extra << "\n";
  }
  const std::string cmd = "prusa-slicer --export-gcode --load '" + ini.string() + "' " + args +
                          " --output '" + out.string() + "' '" + stl.string() + "' >/dev/null 2>&1";
  EXPECT_EQ(std::system(cmd.c_str()), 0) << cmd;
  std::ifstream in(out);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

// The folder with Cura's fdmprinter.def.json: $FUSEDEP_CURA_DEFINITIONS, else Debian's cura
// package's, else where scripts/install-deps.sh unpacks them; empty when none has it.
inline std::filesystem::path CuraDefinitions() {
  std::vector<std::filesystem::path> places;
  if (const char* env = std::getenv("FUSEDEP_CURA_DEFINITIONS")) places.emplace_back(env);
  places.emplace_back("/usr/share/cura/resources/definitions");
  places.emplace_back("/usr/local/share/fusedep/cura/definitions");
  for (const auto& p : places)
    if (std::filesystem::is_regular_file(p / "fdmprinter.def.json")) return p;
  return {};
}

// Why Cura slices cannot run here ("" when they can): the test skips with it.
inline std::string CuraMissing() {
  if (std::system("command -v CuraEngine >/dev/null 2>&1") != 0)
    return "CuraEngine is not installed (Debian's cura-engine; scripts/install-deps.sh)";
  if (CuraDefinitions().empty())
    return "Cura's definitions (fdmprinter.def.json) are not found: run scripts/install-deps.sh "
           "or set FUSEDEP_CURA_DEFINITIONS";
  return "";
}

// A mesh for SliceCura and the extruder that prints it.
struct CuraMesh {
  std::filesystem::path stl;
  int extruder = 0;
  std::vector<std::string> settings;  // per-mesh "key=value" (mesh_position_x=20, ...)
};

// Slices with CuraEngine from Cura's fdmprinter definition: its stock start and end code, the
// global `settings` ("key=value"), `extruders` extruders of 1.75 mm filament, into `out`.
// Returns the G-code.
inline std::string SliceCura(const std::vector<CuraMesh>& meshes,
                             const std::vector<std::string>& settings,
                             const std::filesystem::path& out, int extruders = 1) {
  const std::filesystem::path defs = CuraDefinitions();
  std::string cmd = "CuraEngine slice -j '" + (defs / "fdmprinter.def.json").string() + "'";
  if (extruders > 1) cmd += " -s machine_extruder_count=" + std::to_string(extruders);
  for (const std::string& s : settings) cmd += " -s '" + s + "'";
  for (int e = 0; e < extruders; ++e) {
    cmd += " -e" + std::to_string(e);
    if (e > 0)
      cmd += " -j '" + (defs / "fdmextruder.def.json").string() +
             "' -s extruder_nr=" + std::to_string(e);
    cmd += " -s material_diameter=1.75";
  }
  for (const CuraMesh& m : meshes) {
    cmd += " -e" + std::to_string(m.extruder) + " -l '" + m.stl.string() + "'";
    for (const std::string& s : m.settings) cmd += " -s '" + s + "'";
  }
  cmd += " -o '" + out.string() + "' >'" + out.string() + ".log' 2>&1";
  EXPECT_EQ(std::system(cmd.c_str()), 0) << cmd;
  std::ifstream in(out);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

// A visible wall move: its layer among the object's layers (counted in the order the walls' Z
// values first appear: Cura prints the layer over a raft higher than the next), and its end point
// to 1 um.
using WallKey = std::tuple<int, long, long>;

inline bool IsOuterWall(const std::string& type) {
  return type == "External perimeter" || type == "WALL-OUTER";
}

// The mix in force at the end of every outer-wall move of a painted file. A move split by the
// painter ends where the original ended only in its last piece, so the intermediate pieces of two
// files rarely share a key; the original end points do.
inline std::map<WallKey, std::vector<double>> WallMixes(const RunProgram& p) {
  std::map<long, int> layer_of_z;
  std::map<WallKey, std::vector<double>> out;
  for (const RunMove& m : p.moves) {
    if (!(m.deposit > 0) || !IsOuterWall(m.type)) continue;
    const int next = static_cast<int>(layer_of_z.size());
    const int layer = layer_of_z.emplace(std::lround(m.z1 * 1000), next).first->second;
    if (!m.mix.empty()) out[{layer, std::lround(m.x1 * 1000), std::lround(m.y1 * 1000)}] = m.mix;
  }
  return out;
}

// How two paints' wall mixes compare: moves matched, and those whose mixes differ by more than
// `tolerance` in some fraction. Moves that end within `margin` mm of x = `edge_x` (a colour edge,
// where a step that straddles it takes a blend that depends on where the steps fall) are left out.
struct MixComparison {
  int matched = 0, differing = 0;
};
inline MixComparison CompareWallMixes(const std::map<WallKey, std::vector<double>>& a,
                                      const std::map<WallKey, std::vector<double>>& b,
                                      double tolerance, double edge_x = 0, double margin = -1) {
  MixComparison c;
  for (const auto& [key, mix] : a) {
    const auto it = b.find(key);
    if (it == b.end() || std::abs(std::get<1>(key) / 1000.0 - edge_x) < margin) continue;
    ++c.matched;
    double d = 0;
    for (std::size_t i = 0; i < mix.size() && i < it->second.size(); ++i)
      d = std::max(d, std::abs(mix[i] - it->second[i]));
    if (d > tolerance) ++c.differing;
  }
  return c;
}

}  // namespace fusedep::testing
