// Slicing test meshes with PrusaSlicer (with extra settings) and reading back the mixes a painted
// file puts on the object's visible walls, to compare two paints of the same object.
#pragma once
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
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

// A visible wall move: its layer among the object's layers (counted from the object's lowest
// wall), and its end point to 1 um.
using WallKey = std::tuple<int, long, long>;

inline bool IsOuterWall(const std::string& type) {
  return type == "External perimeter" || type == "WALL-OUTER";
}

// The mix in force at the end of every outer-wall move of a painted file. A move split by the
// painter ends where the original ended only in its last piece, so the intermediate pieces of two
// files rarely share a key; the original end points do.
inline std::map<WallKey, std::vector<double>> WallMixes(const RunProgram& p) {
  std::set<long> zs;
  for (const RunMove& m : p.moves)
    if (m.deposit > 0 && IsOuterWall(m.type)) zs.insert(std::lround(m.z1 * 1000));
  const std::vector<long> layers(zs.begin(), zs.end());
  std::map<WallKey, std::vector<double>> out;
  for (const RunMove& m : p.moves) {
    if (!(m.deposit > 0) || !IsOuterWall(m.type) || m.mix.empty()) continue;
    const long z = std::lround(m.z1 * 1000);
    const int layer =
        static_cast<int>(std::lower_bound(layers.begin(), layers.end(), z) - layers.begin());
    out[{layer, std::lround(m.x1 * 1000), std::lround(m.y1 * 1000)}] = m.mix;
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
