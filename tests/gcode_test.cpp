// Tests of the G-code writer: reads its output back with a small G-code interpreter and checks
// the recovered per-step mixes, geometry, extrusion totals, merging and input validation.
#include "print/gcode.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <numbers>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "color/mixture.h"
#include "print/path.h"
#include "print/printer.h"
#include "util/error.h"

namespace fusedep {
namespace {

// ---- A small G-code interpreter, just enough for the writer's output ------------------------

struct Word {
  char letter;
  std::string value;
};

struct Command {
  std::string code;  // "G1", "M165", "T0", ...
  std::vector<Word> words;
  bool Has(char c) const {
    return std::any_of(words.begin(), words.end(), [c](const Word& w) { return w.letter == c; });
  }
  std::string Text(char c) const {
    for (const Word& w : words)
      if (w.letter == c) return w.value;
    return "";
  }
  double Num(char c) const { return std::stod(Text(c)); }
};

// Splits one line into a command and its words; empty code for blank or comment-only lines.
Command ParseLine(std::string line) {
  line = line.substr(0, line.find(';'));
  std::istringstream in(line);
  Command cmd;
  std::string token;
  if (!(in >> cmd.code)) return cmd;
  while (in >> token) cmd.words.push_back({token[0], token.substr(1)});
  return cmd;
}

// One printing move of the image section, as the firmware would run it.
struct ParsedMove {
  double x0, y0, x1, y1, e;
  std::vector<double> mix;  // fractions per channel, in channel order
  double z1;                // Z at the end of the move
  int pass;                 // strata G-code: the stratum (from 0) whose pass it is in; else -1
  bool purge;               // strata G-code: a purge line
};

struct ParsedProgram {
  std::vector<ParsedMove> moves;  // printing moves between the image and end markers
  std::vector<std::string> header;
  double image_e = 0;        // E over the image section
  double mix_sum_error = 0;  // worst |sum of a mix as sent - 1|
  std::size_t longest_line = 0;
  bool saw_relative_e = false;
  int rrf_tool_selected = -1;
};

// Interprets `gcode` for `n` channels: tracks position (G90/G91), relative extrusion (M83), and
// the mix from Marlin's M165, M163/M164 and G1 A..I, or RRF's M567.
ParsedProgram Interpret(const std::string& gcode, std::size_t n) {
  static const std::string kLetters = "ABCDHI";
  ParsedProgram prog;
  std::vector<double> mix(n, std::nan("")), collector(n, 0.0);
  double x = 0, y = 0, z = 0;
  bool relative = false, in_image = false, in_header = true, in_purge = false;
  int pass = -1;
  std::istringstream in(gcode);
  std::string line;
  auto set_mix = [&](const std::vector<double>& raw, bool normalise) {
    double s = 0;
    for (double v : raw) s += v;
    prog.mix_sum_error = std::max(prog.mix_sum_error, std::abs(s - 1.0));
    mix = raw;
    if (normalise)
      for (double& v : mix) v /= s;
  };
  while (std::getline(in, line)) {
    // Firmware drops comments while reading, so only the command part counts.
    prog.longest_line = std::max(prog.longest_line, line.substr(0, line.find(';')).size());
    if (line.rfind("; --- image", 0) == 0) in_image = true;
    if (line.rfind("; --- end_gcode", 0) == 0) in_image = false;
    if (line.rfind("; ---", 0) == 0) in_header = false;
    if (line.rfind("; --- stratum ", 0) == 0) {
      ++pass;
      in_purge = false;
    }
    if (line.rfind("; --- purge", 0) == 0) in_purge = true;
    if (in_header && line.rfind(";", 0) == 0) prog.header.push_back(line);
    const Command c = ParseLine(line);
    if (c.code.empty()) continue;
    if (c.code == "G90") relative = false;
    if (c.code == "G91") relative = true;
    if (c.code == "M83" && in_image) prog.saw_relative_e = true;
    if (c.code[0] == 'T' && in_image) prog.rrf_tool_selected = std::stoi(c.code.substr(1));
    // Mixes are read in the image section only: the writer must set the first one itself.
    if (c.code == "M165" && in_image) {
      std::vector<double> raw(n, 0.0);
      for (std::size_t i = 0; i < n; ++i)
        if (c.Has(kLetters[i])) raw[i] = c.Num(kLetters[i]);
      set_mix(raw, true);
    }
    if (c.code == "M163" && in_image)
      collector.at(static_cast<std::size_t>(c.Num('S'))) = c.Num('P');
    if (c.code == "M164" && in_image) set_mix(collector, true);
    if (c.code == "M567" && in_image) {
      std::vector<double> raw;
      std::istringstream ratios(c.Text('E'));
      std::string r;
      while (std::getline(ratios, r, ':')) raw.push_back(std::stod(r));
      EXPECT_EQ(raw.size(), n) << line;
      raw.resize(n, 0.0);
      set_mix(raw, false);  // RRF multiplies E by the ratios as given
    }
    if (c.code == "G0" || c.code == "G1") {
      if (c.code == "G1" && c.Has('A')) {
        std::vector<double> raw(n, 0.0);
        for (std::size_t i = 0; i < n; ++i)
          if (c.Has(kLetters[i])) raw[i] = c.Num(kLetters[i]);
        set_mix(raw, true);
      }
      const double nx = c.Has('X') ? (relative ? x : 0) + c.Num('X') : x;
      const double ny = c.Has('Y') ? (relative ? y : 0) + c.Num('Y') : y;
      const double nz = c.Has('Z') ? (relative ? z : 0) + c.Num('Z') : z;
      const double e = c.Has('E') ? c.Num('E') : 0.0;
      if (in_image) {
        prog.image_e += e;
        if (e > 0 && (nx != x || ny != y))
          prog.moves.push_back({x, y, nx, ny, e, mix, nz, pass, in_purge});
      }
      x = nx;
      y = ny;
      z = nz;
    }
  }
  return prog;
}

// ---- Fixtures --------------------------------------------------------------------------------

PrinterDescription DefaultPrinter() {
  return LoadPrinter(std::string(FUSEDEP_SOURCE_DIR) + "/data/printers/mixing-5.json");
}

std::vector<std::string> Names(int n) {
  static const char* kNames[] = {"cyan", "magenta", "yellow", "black", "white", "red", "green"};
  std::vector<std::string> out;
  for (int i = 0; i < n; ++i) out.push_back(kNames[i]);
  return out;
}

void Normalise(std::span<double> row) {
  double s = 0;
  for (double& v : row) s += (v = std::max(v, 0.0));
  for (double& v : row) v /= s;
}

// A random walk on the simplex with small steps (neighbouring steps often merge).
Mixtures SmoothCommands(std::size_t steps, int n, double step_size, std::uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> uni(0.05, 1.0);
  std::normal_distribution<double> noise(0.0, step_size);
  Mixtures u(steps, n);
  for (int i = 0; i < n; ++i) u.row(0)[i] = uni(rng);
  Normalise(u.row(0));
  for (std::size_t t = 1; t < steps; ++t) {
    for (int i = 0; i < n; ++i) u.row(t)[i] = u.row(t - 1)[i] + noise(rng);
    Normalise(u.row(t));
  }
  return u;
}

// Independent random mixes, with some exact zeros (few or no merges).
Mixtures JumpyCommands(std::size_t steps, int n, std::uint32_t seed) {
  std::mt19937 rng(seed);
  std::exponential_distribution<double> expo(1.0);
  std::bernoulli_distribution zero(0.3);
  Mixtures u(steps, n);
  for (std::size_t t = 0; t < steps; ++t) {
    for (int i = 0; i < n; ++i) u.row(t)[i] = zero(rng) ? 0.0 : expo(rng);
    if (std::all_of(u.row(t).begin(), u.row(t).end(), [](double v) { return v == 0; }))
      u.row(t)[static_cast<std::size_t>(t % n)] = 1.0;
    Normalise(u.row(t));
  }
  return u;
}

struct Mode {
  GcodeFlavor flavor;
  MarlinMixing mixing;
  const char* name;
};

const Mode kModes[] = {{GcodeFlavor::kMarlin, MarlinMixing::kG1, "marlin-g1"},
                       {GcodeFlavor::kMarlin, MarlinMixing::kM165, "marlin-m165"},
                       {GcodeFlavor::kMarlin, MarlinMixing::kM163, "marlin-m163"},
                       {GcodeFlavor::kRrf, MarlinMixing::kM165, "rrf"}};

// Expands the printed moves back to path steps, checking that every step ends at its pixel's
// centre (x = ox + col p, y = oy + (h-1-row) p) and extrudes one step's filament.
Mixtures Recover(const ParsedProgram& prog, const PrinterDescription& p, const Path& path, int n) {
  const double pitch = p.pixel_pitch;
  Mixtures out;
  out.materials = n;
  std::int64_t step = 0;
  for (const ParsedMove& m : prog.moves) {
    const double dx = m.x1 - m.x0, dy = m.y1 - m.y0;
    EXPECT_TRUE(dx == 0 || dy == 0) << "moves are axis-aligned on a serpentine";
    const double length = std::hypot(dx, dy);
    const auto k = static_cast<std::int64_t>(std::llround(length / pitch));
    EXPECT_GE(k, 1);
    EXPECT_NEAR(length, static_cast<double>(k) * pitch, 2e-3);
    EXPECT_NEAR(m.e / static_cast<double>(k), p.FilamentPerStep(), 1e-6);
    for (std::int64_t j = 1; j <= k; ++j, ++step) {
      if (step >= path.steps()) {
        ADD_FAILURE() << "more steps printed than the path has";
        return out;
      }
      const double f = static_cast<double>(j) / static_cast<double>(k);
      const double ex = p.origin[0] + path.ColAt(step) * pitch;
      const double ey = p.origin[1] + (path.height() - 1 - path.RowAt(step)) * pitch;
      EXPECT_NEAR(m.x0 + f * dx, ex, 2e-3) << "step " << step;
      EXPECT_NEAR(m.y0 + f * dy, ey, 2e-3) << "step " << step;
      out.w.insert(out.w.end(), m.mix.begin(), m.mix.end());
    }
  }
  return out;
}

// ---- Round trips -----------------------------------------------------------------------------

class GcodeRoundTrip : public ::testing::TestWithParam<Mode> {};

TEST_P(GcodeRoundTrip, RecoversCommandsWithinToleranceAndExactTotals) {
  const Mode mode = GetParam();
  const Path path = Path::Serpentine(7, 5);
  const int n = 5;
  for (int kind = 0; kind < 2; ++kind) {
    for (std::uint32_t seed = 1; seed <= 4; ++seed) {
      PrinterDescription p = DefaultPrinter();
      p.flavor = mode.flavor;
      p.marlin_mixing = mode.mixing;
      p.merge_tolerance = seed % 2 ? 0.01 : 0.05;
      const Mixtures u =
          kind == 0 ? SmoothCommands(35, n, 0.004, seed) : JumpyCommands(35, n, seed);
      const std::string gcode = WriteGcode(p, path, u, Names(n));
      SCOPED_TRACE(testing::Message()
                   << mode.name << (kind ? " jumpy" : " smooth") << " seed " << seed);
      EXPECT_EQ(gcode.find("nan"), std::string::npos);
      EXPECT_EQ(gcode.find("inf"), std::string::npos);

      const ParsedProgram prog = Interpret(gcode, n);
      EXPECT_TRUE(prog.saw_relative_e);
      if (mode.flavor == GcodeFlavor::kRrf) {
        EXPECT_EQ(prog.rrf_tool_selected, p.rrf_tool);
      }
      // Mixes are sent summing to 1 (exactly in decimal; 1e-12 covers the binary parse).
      EXPECT_LT(prog.mix_sum_error, 1e-12);
      EXPECT_LE(prog.longest_line, 95u) << "Marlin's default command buffer is 96 characters";

      const Mixtures back = Recover(prog, p, path, n);
      ASSERT_EQ(back.rows(), u.rows());
      // Merged steps span at most the tolerance, so each is within it of the mean; rounding to
      // mix_decimals moves a fraction by less than one unit more.
      const double bound = p.merge_tolerance + std::pow(10.0, -p.mix_decimals) + 1e-12;
      double worst = 0;
      for (std::size_t t = 0; t < u.rows(); ++t)
        for (int i = 0; i < n; ++i) worst = std::max(worst, std::abs(back.row(t)[i] - u.row(t)[i]));
      EXPECT_LE(worst, bound);

      // Total filament: path length x line width x layer height / filament cross-section.
      const double area = std::numbers::pi * std::pow(p.filament_diameter / 2, 2);
      const double expected =
          static_cast<double>(path.steps()) * p.pixel_pitch * p.line_width * p.layer_height / area;
      EXPECT_NEAR(prog.image_e, expected, 1e-6 * expected);

      if (kind == 0) {
        EXPECT_LT(prog.moves.size(), static_cast<std::size_t>(path.steps()))
            << "a smooth sequence merges some steps";
      }
    }
  }
}

std::string ModeName(const ::testing::TestParamInfo<Mode>& param) {
  std::string s = param.param.name;
  std::replace(s.begin(), s.end(), '-', '_');
  return s;
}

INSTANTIATE_TEST_SUITE_P(AllFlavours, GcodeRoundTrip, ::testing::ValuesIn(kModes), ModeName);

TEST(Gcode, ZeroToleranceKeepsEveryDistinctStep) {
  const Path path = Path::Serpentine(7, 5);
  PrinterDescription p = DefaultPrinter();
  p.merge_tolerance = 0;
  p.mix_decimals = 8;
  const Mixtures u = JumpyCommands(35, 4, 9);
  const ParsedProgram prog = Interpret(WriteGcode(p, path, u, Names(4)), 4);
  EXPECT_EQ(prog.moves.size(), 35u);
  const Mixtures back = Recover(prog, p, path, 4);
  ASSERT_EQ(back.rows(), 35u);
  for (std::size_t k = 0; k < back.w.size(); ++k) EXPECT_NEAR(back.w[k], u.w[k], 1.01e-8);
}

TEST(Gcode, FlatImageIsOneMovePerRowPlusOneTurnBetweenRows) {
  const int width = 7, height = 5, n = 5;
  const Path path = Path::Serpentine(width, height);
  Mixtures u(static_cast<std::size_t>(width * height), n);
  for (std::size_t t = 0; t < u.rows(); ++t) {
    const double mix[] = {0.1, 0.2, 0.3, 0.15, 0.25};
    std::copy(std::begin(mix), std::end(mix), u.row(t).begin());
  }
  for (const Mode& mode : kModes) {
    SCOPED_TRACE(mode.name);
    PrinterDescription p = DefaultPrinter();
    p.marlin_mixing = mode.mixing;
    const ParsedProgram prog = Interpret(WriteGcode(p, path, u, Names(n), mode.flavor), n);
    ASSERT_EQ(prog.moves.size(), static_cast<std::size_t>(2 * height - 1));
    int along_x = 0, along_y = 0;
    for (const ParsedMove& m : prog.moves) {
      const double dx = m.x1 - m.x0, dy = m.y1 - m.y0;
      EXPECT_TRUE(dx == 0 || dy == 0) << "no move cuts across a row turn";
      if (dy == 0) {
        ++along_x;
        EXPECT_GE(std::abs(dx), (width - 1) * p.pixel_pitch - 1e-6);
      } else {
        ++along_y;
        EXPECT_NEAR(dy, -p.pixel_pitch, 1e-6) << "turns step to the next row, towards -y";
      }
    }
    EXPECT_EQ(along_x, height);
    EXPECT_EQ(along_y, height - 1);
    EXPECT_EQ(Recover(prog, p, path, n).rows(), u.rows());
  }
}

TEST(Gcode, PrintIsNotMirroredSeenFromAbove) {
  // Pixel (0, 0), the top-left of the image, must land at the back-left: smallest x, largest y.
  const Path path = Path::Serpentine(4, 3);
  const PrinterDescription p = DefaultPrinter();
  Mixtures u(12, 5);
  for (std::size_t t = 0; t < u.rows(); ++t) u.row(t)[t % 5] = 1.0;
  const ParsedProgram prog = Interpret(WriteGcode(p, path, u, Names(5)), 5);
  ASSERT_FALSE(prog.moves.empty());
  const ParsedMove& first = prog.moves.front();
  EXPECT_NEAR(first.x0, p.origin[0] - p.pixel_pitch, 1e-9);
  EXPECT_NEAR(first.y0, p.origin[1] + 2 * p.pixel_pitch, 1e-9);
  EXPECT_GT(first.x1, first.x0) << "row 0 runs left to right";
  EXPECT_NEAR(prog.moves.back().y1, p.origin[1], 1e-9) << "the last row is at the front";
}

TEST(Gcode, HeaderNamesMaterialsInChannelOrderAndTheImageSize) {
  const Path path = Path::Serpentine(7, 5);
  const Mixtures u = SmoothCommands(35, 5, 0.01, 3);
  const std::vector<std::string> names = Names(5);
  for (GcodeFlavor flavor : {GcodeFlavor::kMarlin, GcodeFlavor::kRrf}) {
    const ParsedProgram prog = Interpret(WriteGcode(DefaultPrinter(), path, u, names, flavor), 5);
    std::size_t next = 0;
    bool size_named = false;
    for (const std::string& line : prog.header) {
      if (next < names.size() && line.find(": " + names[next]) != std::string::npos) ++next;
      if (line.find("7 x 5") != std::string::npos) size_named = true;
    }
    EXPECT_EQ(next, names.size()) << "every material named, in order";
    EXPECT_TRUE(size_named);
  }
}

TEST(Gcode, RrfTakesMoreThanSixMaterials) {
  const Path path = Path::Serpentine(3, 2);
  const Mixtures u = JumpyCommands(6, 7, 5);
  PrinterDescription p = DefaultPrinter();
  p.flavor = GcodeFlavor::kRrf;
  const ParsedProgram prog = Interpret(WriteGcode(p, path, u, Names(7)), 7);
  EXPECT_EQ(Recover(prog, p, path, 7).rows(), 6u);
}

// ---- Validation ------------------------------------------------------------------------------

// Expects WriteGcode to throw Error whose message contains `needle`.
void ExpectError(const PrinterDescription& p, const Path& path, const Mixtures& u,
                 const std::vector<std::string>& names, const std::string& needle,
                 GcodeFlavor flavor = GcodeFlavor::kMarlin) {
  try {
    WriteGcode(p, path, u, names, flavor);
    ADD_FAILURE() << "no error; expected one mentioning '" << needle << "'";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
  }
}

TEST(Gcode, RejectsBadCommands) {
  const Path path = Path::Serpentine(7, 5);
  const PrinterDescription p = DefaultPrinter();
  const Mixtures good = SmoothCommands(35, 5, 0.01, 2);

  ExpectError(p, path, SmoothCommands(35, 4, 0.01, 2), Names(5), "columns");
  ExpectError(p, path, SmoothCommands(34, 5, 0.01, 2), Names(5), "34 rows");
  ExpectError(p, path, SmoothCommands(36, 5, 0.01, 2), Names(5), "36 rows");

  Mixtures off = good;
  off.row(10)[2] += 0.1;
  ExpectError(p, path, off, Names(5), "sums to");

  Mixtures nan = good;
  nan.row(3)[1] = std::nan("");
  ExpectError(p, path, nan, Names(5), "step 3");
  ExpectError(p, path, nan, Names(5), "finite");

  Mixtures inf = good;
  inf.row(4)[0] = INFINITY;
  ExpectError(p, path, inf, Names(5), "finite");

  Mixtures negative = good;
  const double row5[] = {-0.05, 1.05, 0, 0, 0};  // sums to 1, one fraction below 0
  std::copy(std::begin(row5), std::end(row5), negative.row(5).begin());
  ExpectError(p, path, negative, Names(5), ">= 0");

  ExpectError(p, path, JumpyCommands(35, 7, 1), Names(7), "at most 6");
  ExpectError(p, path, good, {}, "no material names");
  std::vector<std::string> bad_names = Names(5);
  bad_names[2] = "";
  ExpectError(p, path, good, bad_names, "empty name");
}

TEST(Gcode, AcceptsRoundOffAtTheSimplexEdges) {
  const Path path = Path::Serpentine(2, 2);
  Mixtures u(4, 2);
  for (std::size_t t = 0; t < 4; ++t) {
    u.row(t)[0] = 1.0 + 5e-7;
    u.row(t)[1] = -1e-12;
  }
  const ParsedProgram prog = Interpret(WriteGcode(DefaultPrinter(), path, u, Names(2)), 2);
  for (const ParsedMove& m : prog.moves) {
    EXPECT_EQ(m.mix[0], 1.0);
    EXPECT_EQ(m.mix[1], 0.0);
  }
}

TEST(Gcode, RejectsMovesOffTheBed) {
  const Path path = Path::Serpentine(7, 5);
  PrinterDescription p = DefaultPrinter();
  p.origin = {200, 100, 0.2};
  p.bed_size = std::array<double, 2>{202, 220};
  ExpectError(p, path, SmoothCommands(35, 5, 0.01, 2), Names(5), "bed_size");
  p.origin = {0.2, 100, 0.2};  // the start point, one pitch left of pixel 0, is at x = -0.2
  ExpectError(p, path, SmoothCommands(35, 5, 0.01, 2), Names(5), "start point");
}

TEST(Gcode, LayerWrittenInPiecesEqualsTheWholeText) {
  const Path path = Path::Serpentine(160, 150);  // jumpy: a move a step, over 1 MiB of G-code
  const Mixtures u = JumpyCommands(static_cast<std::size_t>(path.steps()), 5, 9);
  for (const GcodeFlavor flavor : {GcodeFlavor::kMarlin, GcodeFlavor::kRrf}) {
    PrinterDescription p = DefaultPrinter();
    p.bed_size.reset();
    const GcodeLayer layer(p, path, u, Names(5), flavor);
    std::string joined;
    int pieces = 0;
    layer.Write([&](std::string_view piece) {
      joined += piece;
      ++pieces;
    });
    EXPECT_GT(pieces, 1);
    EXPECT_EQ(joined, layer.Text());
    EXPECT_EQ(joined, WriteGcode(p, path, u, Names(5), flavor));
  }
  // The constructor does the checks.
  EXPECT_THROW(GcodeLayer(DefaultPrinter(), path, u, Names(4), GcodeFlavor::kMarlin), Error);
}

TEST(Gcode, FlavourOverrideWins) {
  const Path path = Path::Serpentine(3, 3);
  const Mixtures u = SmoothCommands(9, 5, 0.01, 4);
  PrinterDescription p = DefaultPrinter();
  p.flavor = GcodeFlavor::kMarlin;
  const std::string rrf = WriteGcode(p, path, u, Names(5), GcodeFlavor::kRrf);
  EXPECT_NE(rrf.find("M567"), std::string::npos);
  EXPECT_EQ(rrf.find("M165"), std::string::npos);
  p.flavor = GcodeFlavor::kRrf;
  const std::string marlin = WriteGcode(p, path, u, Names(5), GcodeFlavor::kMarlin);
  EXPECT_EQ(marlin.find("M567"), std::string::npos);
}

// ---- Strata (the sublayer method) -----------------------------------------------------------

// Random stratum thicknesses (raster order, pixels x k, rows on the simplex, some exact zeros).
std::vector<double> RandomThickness(std::size_t pixels, int k, std::uint32_t seed) {
  const Mixtures m = JumpyCommands(pixels, k, seed);
  return m.w;
}

class StrataGcode : public ::testing::TestWithParam<Mode> {};

TEST_P(StrataGcode, OnePassPerStratumWithConstantMixAndExtrusionFromThickness) {
  PrinterDescription printer = DefaultPrinter();
  printer.marlin_mixing = GetParam().mixing;
  const Path path = Path::Serpentine(7, 4);
  const int k = 3, purge = 11;
  const Mixtures strata = JumpyCommands(k, 3, 5);
  const std::vector<double> thickness = RandomThickness(28, k, 9);
  const std::string gcode =
      WriteStrataGcode(printer, path, strata, thickness, Names(3), GetParam().flavor, purge);
  const ParsedProgram prog = Interpret(gcode, 3);
  EXPECT_LT(prog.mix_sum_error, 1e-12);
  EXPECT_TRUE(prog.saw_relative_e);

  const double area = std::numbers::pi * std::pow(printer.filament_diameter / 2, 2);
  const double h = printer.layer_height;
  const double z0 = printer.origin[2] - h;
  std::vector<double> below(28, 0.0);
  std::vector<std::size_t> next(k, 0);   // first path step not yet matched, per pass
  std::vector<std::size_t> moves(k, 0);  // extruding moves seen, per pass
  int purges = 0;
  for (const ParsedMove& m : prog.moves) {
    if (m.purge) {
      ++purges;
      EXPECT_NEAR(m.e, purge * printer.pixel_pitch * printer.line_width * h / area, 1e-6);
      for (int i = 0; i < 3; ++i) EXPECT_NEAR(m.mix[i], strata.row(m.pass + 1)[i], 1e-4);
      continue;
    }
    ASSERT_GE(m.pass, 0);
    ASSERT_LT(m.pass, k);
    // The interpreter lists extruding moves only: skip the pass's zero-thickness steps.
    auto t = static_cast<std::int64_t>(next[m.pass]);
    while (t < path.steps() && thickness[path.PixelAt(t) * k + m.pass] == 0) ++t;
    ASSERT_LT(t, path.steps());
    next[m.pass] = static_cast<std::size_t>(t) + 1;
    ++moves[m.pass];
    const auto p = static_cast<std::size_t>(path.PixelAt(t));
    // Constant mix: every move of the pass carries the stratum's mix (to the printed decimals).
    for (int i = 0; i < 3; ++i) EXPECT_NEAR(m.mix[i], strata.row(m.pass)[i], 1e-4) << "step " << t;
    // Position: the pixel's centre; Z the top of the strata so far; E from the thickness.
    EXPECT_NEAR(m.x1, printer.origin[0] + path.ColAt(t) * printer.pixel_pitch, 1e-3);
    EXPECT_NEAR(m.y1, printer.origin[1] + (3 - path.RowAt(t)) * printer.pixel_pitch, 1e-3);
    const double th = thickness[p * k + m.pass];
    below[p] += th;
    EXPECT_NEAR(m.z1, z0 + h * below[p], 1e-3) << "step " << t;
    EXPECT_NEAR(m.e, th * h * printer.line_width * printer.pixel_pitch / area, 1.5e-7)
        << "step " << t;
  }
  EXPECT_EQ(purges, k - 1);
  // Every pass visits every step with positive thickness once (zero-thickness moves extrude
  // nothing, so the interpreter does not list them); the whole layer ends at origin z.
  for (int pass = 0; pass < k; ++pass) {
    std::size_t positive = 0;
    for (std::size_t p = 0; p < 28; ++p) positive += thickness[p * k + pass] > 0;
    EXPECT_EQ(moves[pass], positive) << "pass " << pass;
  }
  for (double b : below) EXPECT_NEAR(b, 1.0, 1e-12);
}

INSTANTIATE_TEST_SUITE_P(AllFlavours, StrataGcode, ::testing::ValuesIn(kModes), ModeName);

TEST(StrataGcodeInput, RejectsBadPlans) {
  const PrinterDescription printer = DefaultPrinter();
  const Path path = Path::Serpentine(3, 2);
  Mixtures strata(2, 3);
  strata.row(0)[0] = 1;
  strata.row(1)[2] = 1;
  std::vector<double> th(12, 0.5);
  EXPECT_NO_THROW(WriteStrataGcode(printer, path, strata, th, Names(3), printer.flavor, 5));
  std::vector<double> bad = th;
  bad[3] = 0.7;  // pixel 1 sums to 1.2
  EXPECT_THROW(WriteStrataGcode(printer, path, strata, bad, Names(3), printer.flavor, 5), Error);
  bad = th;
  bad[0] = -0.5;
  bad[1] = 1.5;
  EXPECT_THROW(WriteStrataGcode(printer, path, strata, bad, Names(3), printer.flavor, 5), Error);
  EXPECT_THROW(WriteStrataGcode(printer, path, strata, std::vector<double>(10, 0.5), Names(3),
                                printer.flavor, 5),
               Error);
  Mixtures off = strata;
  off.row(1)[0] = 0.5;  // sums to 1.5
  EXPECT_THROW(WriteStrataGcode(printer, path, off, th, Names(3), printer.flavor, 5), Error);
  EXPECT_THROW(WriteStrataGcode(printer, path, strata, th, Names(2), printer.flavor, 5), Error);
  EXPECT_THROW(WriteStrataGcode(printer, path, strata, th, Names(3), printer.flavor, -1), Error);
}

}  // namespace
}  // namespace fusedep
