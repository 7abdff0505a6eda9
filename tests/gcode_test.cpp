// Tests of the G-code writer: reads its output back with a small G-code interpreter
// (support/gcode_reader.h) and checks what every pixel's footprint gets, the recovered per-step
// mixes, geometry, extrusion totals, merging and input validation.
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
#include "support/gcode_reader.h"
#include "support/random_commands.h"
#include "util/error.h"

namespace fusedep {
namespace {

using testing::CheckFootprints;
using testing::FootprintReport;
using testing::FootprintTarget;
using testing::JumpyCommands;
using testing::ParsedMove;
using testing::ParsedProgram;

ParsedProgram Interpret(const std::string& gcode, std::size_t n) {
  return testing::InterpretGcode(gcode, n);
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

struct Mode {
  GcodeFlavor flavor;
  MarlinMixing mixing;
  const char* name;
};

const Mode kModes[] = {{GcodeFlavor::kMarlin, MarlinMixing::kG1, "marlin-g1"},
                       {GcodeFlavor::kMarlin, MarlinMixing::kM165, "marlin-m165"},
                       {GcodeFlavor::kMarlin, MarlinMixing::kM163, "marlin-m163"},
                       {GcodeFlavor::kRrf, MarlinMixing::kM165, "rrf"}};

// Expands the printed moves back to path steps, checking that every step's part of a move is
// its pixel's footprint, centred on the pixel (x = ox + col p, y = oy + (h-1-row) p) and one
// pitch long, and extrudes one step's filament.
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
      const double f = (static_cast<double>(j) - 0.5) / static_cast<double>(k);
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
      SCOPED_TRACE(::testing::Message()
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

// ---- Read-back: what each pixel's footprint gets ---------------------------------------------

// Every point inside every pixel's footprint lies on the bead of a move that carries that
// pixel's command (within the merge tolerance and the printed decimals) and extrudes one step's
// filament per pitch: nothing is laid half a pixel early, on the turn, or left out at row ends.
class GcodeReadBack : public ::testing::TestWithParam<Mode> {};

TEST_P(GcodeReadBack, EveryFootprintCarriesItsPixelsCommand) {
  const Mode mode = GetParam();
  const int n = 5;
  struct Case {
    int width, height;
    bool jumpy;
    double tolerance;
  };
  const Case cases[] = {{6, 4, true, 0.01},  {7, 5, false, 0.05}, {7, 5, true, 0.0},
                        {1, 4, true, 0.01},  {5, 1, false, 0.01}, {1, 1, true, 0.01},
                        {9, 3, false, 0.01}, {2, 2, true, 0.05}};
  for (const Case& c : cases) {
    PrinterDescription p = DefaultPrinter();
    p.flavor = mode.flavor;
    p.marlin_mixing = mode.mixing;
    p.merge_tolerance = c.tolerance;
    const Path path = Path::Serpentine(c.width, c.height);
    const auto steps = static_cast<std::size_t>(path.steps());
    const Mixtures u = c.jumpy ? JumpyCommands(steps, n, 7) : SmoothCommands(steps, n, 0.004, 7);
    const ParsedProgram prog = Interpret(WriteGcode(p, path, u, Names(n)), n);
    SCOPED_TRACE(::testing::Message()
                 << mode.name << " " << c.width << "x" << c.height
                 << (c.jumpy ? " jumpy" : " smooth") << " tol " << c.tolerance);
    const double e_per_mm = p.FilamentPerStep() / p.pixel_pitch;
    const FootprintReport r = CheckFootprints(
        prog.moves, p, path,
        [&](std::int64_t t) {
          return FootprintTarget{u.row(static_cast<std::size_t>(t)), e_per_mm};
        },
        p.merge_tolerance + std::pow(10.0, -p.mix_decimals) + 1e-12);
    EXPECT_EQ(r.points, static_cast<std::int64_t>(steps) * 25);
    EXPECT_TRUE(r.ok()) << r.uncovered << " points uncovered, " << r.wrong_mix
                        << " with another mix (worst " << r.worst_mix << "), " << r.wrong_e
                        << " with another extrusion rate; first: " << r.first_problem;
  }
}

INSTANTIATE_TEST_SUITE_P(AllFlavours, GcodeReadBack, ::testing::ValuesIn(kModes), ModeName);

TEST(Gcode, ZeroToleranceKeepsEveryDistinctStep) {
  const Path path = Path::Serpentine(7, 5);
  PrinterDescription p = DefaultPrinter();
  p.merge_tolerance = 0;
  p.mix_decimals = 8;
  const Mixtures u = JumpyCommands(35, 4, 9);
  const ParsedProgram prog = Interpret(WriteGcode(p, path, u, Names(4)), 4);
  // A move starts at every row's first step and wherever the command differs from the last
  // (equal neighbours in a row are one move; a turn no longer separates a row's first step).
  std::size_t starts = 0;
  for (std::int64_t t = 0; t < path.steps(); ++t) {
    const auto r = static_cast<std::size_t>(t);
    starts += t % 7 == 0 || !std::equal(u.row(r).begin(), u.row(r).end(), u.row(r - 1).begin());
  }
  EXPECT_LT(starts, 35u) << "the fixture has equal neighbours";
  EXPECT_EQ(prog.moves.size(), starts);
  const Mixtures back = Recover(prog, p, path, 4);
  ASSERT_EQ(back.rows(), 35u);
  for (std::size_t k = 0; k < back.w.size(); ++k) EXPECT_NEAR(back.w[k], u.w[k], 1.01e-8);
}

// A flat image: one extruding move per row, across the whole row (footprint edge to edge), and
// between rows a turn of one pitch towards -y along the image's side that extrudes nothing.
TEST(Gcode, FlatImageIsOneMovePerRowJoinedByTurnsThatExtrudeNothing) {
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
    ASSERT_EQ(prog.moves.size(), static_cast<std::size_t>(height));
    ASSERT_EQ(prog.all_moves.size(), static_cast<std::size_t>(2 * height - 1));
    int along_x = 0, along_y = 0;
    const double left = p.origin[0] - p.pixel_pitch / 2;
    const double right = left + width * p.pixel_pitch;
    for (const ParsedMove& m : prog.all_moves) {
      const double dx = m.x1 - m.x0, dy = m.y1 - m.y0;
      EXPECT_TRUE(dx == 0 || dy == 0) << "no move cuts across a row turn";
      if (dy == 0) {
        ++along_x;
        EXPECT_GT(m.e, 0);
        EXPECT_NEAR(std::min(m.x0, m.x1), left, 1e-9) << "from the image's left edge";
        EXPECT_NEAR(std::max(m.x0, m.x1), right, 1e-9) << "to its right edge";
      } else {
        ++along_y;
        EXPECT_EQ(m.e, 0) << "a turn extrudes nothing";
        EXPECT_NEAR(dy, -p.pixel_pitch, 1e-6) << "turns step to the next row, towards -y";
        EXPECT_TRUE(std::abs(m.x0 - left) < 1e-9 || std::abs(m.x0 - right) < 1e-9)
            << "turns run along the image's side edges";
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
  EXPECT_NEAR(first.x0, p.origin[0] - p.pixel_pitch / 2, 1e-9) << "pixel 0's left edge";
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
  p.origin = {0.1, 100, 0.2};  // the start point, pixel 0's left edge, is at x = -0.1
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
    // Position: across the pixel's footprint, centred on it and one pitch long; Z the top of the
    // strata so far; E from the thickness.
    EXPECT_NEAR((m.x0 + m.x1) / 2, printer.origin[0] + path.ColAt(t) * printer.pixel_pitch, 1e-3);
    EXPECT_NEAR((m.y0 + m.y1) / 2, printer.origin[1] + (3 - path.RowAt(t)) * printer.pixel_pitch,
                1e-3);
    EXPECT_NEAR(std::hypot(m.x1 - m.x0, m.y1 - m.y0), printer.pixel_pitch, 1e-3);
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

// Each pass lays its stratum on every footprint with positive thickness, at one height over the
// whole footprint (the top of the strata printed so far there), and nothing on the others.
TEST_P(StrataGcode, EveryFootprintGetsEachStratumAtItsHeight) {
  PrinterDescription printer = DefaultPrinter();
  printer.marlin_mixing = GetParam().mixing;
  const int k = 3;
  for (const auto& [width, height] : {std::pair{7, 4}, std::pair{1, 3}, std::pair{4, 1}}) {
    const Path path = Path::Serpentine(width, height);
    const auto pixels = static_cast<std::size_t>(width * height);
    const Mixtures strata = JumpyCommands(k, 3, 5);
    const std::vector<double> thickness = RandomThickness(pixels, k, 9);
    const ParsedProgram prog = Interpret(
        WriteStrataGcode(printer, path, strata, thickness, Names(3), GetParam().flavor, 11), 3);
    const double h = printer.layer_height;
    std::vector<double> below(pixels, 0.0);
    for (int pass = 0; pass < k; ++pass) {
      SCOPED_TRACE(::testing::Message() << width << "x" << height << " pass " << pass);
      std::vector<ParsedMove> moves;
      for (const ParsedMove& m : prog.moves)
        if (m.pass == pass && !m.purge) moves.push_back(m);
      for (std::size_t q = 0; q < pixels; ++q) below[q] += thickness[q * k + pass];
      const FootprintReport r = CheckFootprints(
          moves, printer, path,
          [&](std::int64_t t) {
            const auto q = static_cast<std::size_t>(path.PixelAt(t));
            return FootprintTarget{
                strata.row(static_cast<std::size_t>(pass)),
                thickness[q * k + pass] * printer.FilamentPerStep() / printer.pixel_pitch,
                printer.origin[2] - h + h * below[q]};
          },
          std::pow(10.0, -printer.mix_decimals) + 1e-12);
      EXPECT_TRUE(r.ok()) << r.uncovered << " uncovered, " << r.wrong_mix << " mix, " << r.wrong_e
                          << " extrusion, " << r.wrong_z << " height; first: " << r.first_problem;
    }
  }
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
