// Reads slicer and painted G-code back the way a mixing printer runs it, independently of
// src/paint: positions (G90/G91), E (M82/M83, G92), and the mix in force from Marlin's M165,
// M163/M164 and G1 A..I or RRF's M567; and slices meshes with PrusaSlicer when it is installed.
#pragma once
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "support/gcode_reader.h"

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

}  // namespace fusedep::testing
