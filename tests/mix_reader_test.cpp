// The firmware's reading of mix commands (print/mix_reader.h): Marlin's collector, M164, M165,
// G1 factors and virtual tools; RepRapFirmware's M563 tools, M567 ratios and T-codes; the lexing
// of real lines; and the errors, each naming its line.
#include "print/mix_reader.h"

#include <gtest/gtest.h>

#include <sstream>
#include <string>
#include <vector>

#include "util/error.h"

namespace fusedep {
namespace {

// Feeds `text` line by line into an interpreter for 5 channels.
MixInterpreter Interpret(const std::string& text, GcodeFlavor flavor = GcodeFlavor::kMarlin,
                         int rrf_tool = 0) {
  MixInterpreter in({5, flavor, rrf_tool});
  std::istringstream s(text);
  std::string line;
  std::int64_t n = 0;
  while (std::getline(s, line)) in.Feed(line, ++n);
  return in;
}

void ExpectMix(const MixInterpreter& in, const std::vector<double>& want) {
  ASSERT_TRUE(in.HasMix());
  ASSERT_EQ(in.Mix().size(), want.size());
  for (std::size_t i = 0; i < want.size(); ++i) EXPECT_NEAR(in.Mix()[i], want[i], 1e-12) << i;
}

// The Error's message, or "" when `text` is read without one.
std::string ErrorOf(const std::string& text, GcodeFlavor flavor = GcodeFlavor::kMarlin) {
  try {
    Interpret(text, flavor);
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

TEST(MixReader, MarlinCollectorIsNormalisedIntoTheActiveTool) {
  // 3 : 1 of channels A and B: 3 / 4 and 1 / 4.
  ExpectMix(Interpret("M163 S0 P3\nM163 S1 P1\nM164\n"), {0.75, 0.25, 0, 0, 0});
  // The collector keeps its values across M164: A 1, committed, then C 1 as well: halves.
  ExpectMix(Interpret("M163 S0 P1\nM164\nM163 S2 P1\nM164\n"), {0.5, 0, 0.5, 0, 0});
  // Nothing is in force before a commit: M163 alone sets no mix.
  EXPECT_FALSE(Interpret("M163 S0 P1\n").HasMix());
  EXPECT_FALSE(Interpret("G1 X1 E1\n").HasMix());
}

TEST(MixReader, MarlinM165AndG1FactorsClearTheAbsentLetters) {
  // 0.2 : 0.6 -> 0.25 : 0.75; the earlier C is cleared.
  ExpectMix(Interpret("M165 C1\nM165 A0.2 B0.6\n"), {0.25, 0.75, 0, 0, 0});
  // M165 without factors keeps the mix.
  ExpectMix(Interpret("M165 D1\nM165\n"), {0, 0, 0, 1, 0});
  // On a move: H is the fifth channel. Lower case, no spaces, line number and checksum.
  ExpectMix(Interpret("G1 X10 Y2 E0.5 A1 H1 ; a comment B1\n"), {0.5, 0, 0, 0, 0.5});
  ExpectMix(Interpret("N12 g1x1e.2a1b3*57\n"), {0.25, 0.75, 0, 0, 0});
  // A comment is not a command.
  EXPECT_FALSE(Interpret("; M165 A1\n").HasMix());
}

TEST(MixReader, MarlinVirtualToolsStoreAndSelectMixes) {
  // M164 S2 stores into tool 2 while tool 0 is active: not in force until T2.
  const std::string store = "M163 S0 P1\nM163 S1 P1\nM164 S2\n";
  EXPECT_FALSE(Interpret(store).HasMix());
  ExpectMix(Interpret(store + "T2\n"), {0.5, 0.5, 0, 0, 0});
  // The boot tools 0..4 are the pure inputs (a multi-material slice's T-codes).
  ExpectMix(Interpret("T3\n"), {0, 0, 0, 1, 0});
  // Tool 7 after storing into it; a commit without S goes to the active tool.
  ExpectMix(Interpret("M163 S4 P2\nM164 S7\nT7\nM163 S0 P2\nM164\n"), {0.5, 0, 0, 0, 0.5});
  // Committing to the active tool changes the mix in force (ColorMix's M164 S0 under T0).
  ExpectMix(Interpret("T0\nM163 S0 P0\nM163 S2 P1\nM164 S0\n"), {0, 0, 1, 0, 0});
  const MixInterpreter in = Interpret("T1\nT0\nT1\nM165 A1\n");
  EXPECT_EQ(in.tools_selected(), 2);
  EXPECT_EQ(in.mix_lines(), 4);
  EXPECT_EQ(MixCommandNames(in.seen()), "M165, T");
}

TEST(MixReader, RevisionCountsChangesOfTheMixOnly) {
  MixInterpreter in({5, GcodeFlavor::kMarlin, 0});
  in.Feed("M165 A1", 1);
  const auto r = in.revision();
  in.Feed("M165 A2", 2);  // the same mix, normalised
  in.Feed("G1 X1 E1", 3);
  EXPECT_EQ(in.revision(), r);
  in.Feed("M165 B1", 4);
  EXPECT_GT(in.revision(), r);
}

TEST(MixReader, RrfToolsDrivesAndRatios) {
  // Tool 0 is config.g's mixing tool, drives 0..4 in material order; ratios that sum to 1.
  ExpectMix(Interpret("M567 P0 E0.1:0.2:0.3:0.2:0.2\n", GcodeFlavor::kRrf),
            {0.1, 0.2, 0.3, 0.2, 0.2});
  EXPECT_FALSE(Interpret("T0\n", GcodeFlavor::kRrf).HasMix());  // its ratios are unknown
  // RRF does not normalise: ratios summing to 1.2 give the colour r / 1.2 and 1.2 x the flow.
  const MixInterpreter flow = Interpret("M567 P0 E0.2:0.2:0.2:0.2:0.4\n", GcodeFlavor::kRrf);
  ExpectMix(flow, {1 / 6.0, 1 / 6.0, 1 / 6.0, 1 / 6.0, 2 / 6.0});
  EXPECT_NEAR(flow.Flow(), 1.2, 1e-12);
  // A tool on drives 2 and 4: first drive only by default, then 1 : 3.
  const std::string tool1 = "M563 P1 D2:4 H1 S\"mix; tool\"\nT1\n";
  ExpectMix(Interpret(tool1, GcodeFlavor::kRrf), {0, 0, 1, 0, 0});
  ExpectMix(Interpret(tool1 + "M567 P1 E0.25:0.75\n", GcodeFlavor::kRrf), {0, 0, 0.25, 0, 0.75});
  // Ratios of a tool that is not selected wait for its T.
  EXPECT_FALSE(Interpret("M563 P1 D3\nM567 P1 E1\n", GcodeFlavor::kRrf).HasMix());
  // Another predefined tool number (the printer's rrf_tool).
  ExpectMix(Interpret("M567 P4 E0:0:0:0:1\n", GcodeFlavor::kRrf, 4), {0, 0, 0, 0, 1});
}

TEST(MixReader, RrfNoToolMeansNoExtrusion) {
  MixInterpreter in = Interpret("M567 P0 E1:0:0:0:0\nT-1\n", GcodeFlavor::kRrf);
  EXPECT_FALSE(in.HasMix());
  EXPECT_THROW(in.CheckExtrusion(3), Error);
  in.Feed("T0", 3);
  EXPECT_NO_THROW(in.CheckExtrusion(4));
  ExpectMix(in, {1, 0, 0, 0, 0});
}

TEST(MixReader, ErrorsNameTheLine) {
  struct Case {
    std::string text, expect;
    GcodeFlavor flavor = GcodeFlavor::kMarlin;
  };
  const std::vector<Case> cases = {
      {"G1 X1\nM163 S0 P-1\n", "line 2: M163 factor P-1 is negative"},
      {"M163 S5 P1\n", "line 1: S5 is not a channel in [0, 4]"},
      {"M163 S0 Pnan\n", "line 1: P word 'nan' is not a finite number"},
      {"M163 P1\n", "line 1: M163 needs S<channel> and P<factor>"},
      {"M163 S0 P0\nM164\n", "line 2: the mix is all zeros"},
      {"M165 A1 I1\n",
       "line 1: mix factor I names channel 6, but the materials have 5 (letters ABCDH)"},
      {"G1 X1 A-0.5 B1\n", "line 1: mix factor A-0.5 is negative"},
      {"T5\n", "line 1: T5 selects virtual tool 5, which the file never defines"},
      {"T16\n", "line 1: T16 is not a tool (0 to 15"},
      {"M164 S16\n", "S16 is not a virtual tool in [0, 15]"},
      {"M166 S1 A0 Z0 B1 Z10\n", "line 1: M166 turns on a gradient mix"},
      {"M165 A1\nM567 P0 E1:0:0:0:0\n",
       "line 2: M567 is RepRapFirmware's, but the file is read as Marlin"},
      {"T3\n", "line 1: T3 selects tool 3, which is not defined (M563 P3", GcodeFlavor::kRrf},
      {"M567 P2 E1\n", "line 1: M567 P2 sets the mix of tool 2, which is not defined",
       GcodeFlavor::kRrf},
      {"M567 P0 E0.5:0.5\n", "line 1: M567 gives 2 ratios for tool 0's 5 drives",
       GcodeFlavor::kRrf},
      {"M567 P0 E0:0:0:0:0\n", "line 1: M567 ratios are all zero", GcodeFlavor::kRrf},
      {"M563 P1 D5\n", "line 1: M563 drive 5 is not one of the materials' drives 0 to 4",
       GcodeFlavor::kRrf},
      {"M563 P1 D1:1\n", "line 1: M563 names drive 1 twice", GcodeFlavor::kRrf},
      {"M563 P1 D0\nM164\n", "line 2: M164 is Marlin's, but the file is read as RepRapFirmware",
       GcodeFlavor::kRrf},
  };
  for (const Case& c : cases) {
    const std::string what = ErrorOf(c.text, c.flavor);
    EXPECT_NE(what.find(c.expect), std::string::npos) << c.text << " -> '" << what << "'";
    EXPECT_EQ(what.rfind("G-code line ", 0), 0u) << what;
  }
  // M166 S0 (gradient off) and a report-only M563 are fine.
  EXPECT_EQ(ErrorOf("M166 S0\n"), "");
  EXPECT_EQ(ErrorOf("M563\nM563 P0\n", GcodeFlavor::kRrf), "");
  EXPECT_THROW(MixInterpreter({7, GcodeFlavor::kMarlin, 0}), Error);  // Marlin has 6 channels
}

TEST(MixReader, DetectsTheFirmwareFromTheMixCommands) {
  EXPECT_EQ(DetectMixFlavor("G1 X1\nM163 S0 P1\nM164\n"), GcodeFlavor::kMarlin);
  EXPECT_EQ(DetectMixFlavor("G1 X1 E2 A0.5 B0.5\n"), GcodeFlavor::kMarlin);
  EXPECT_EQ(DetectMixFlavor("M165 A1\n"), GcodeFlavor::kMarlin);
  // RRF wins wherever its commands are (its homing moves carry H words, not mixes).
  EXPECT_EQ(DetectMixFlavor("G1 H1 Z5\nT0\nM567 P0 E1:0\n"), GcodeFlavor::kRrf);
  EXPECT_EQ(DetectMixFlavor("M563 P1 D0:1\n"), GcodeFlavor::kRrf);
  EXPECT_EQ(DetectMixFlavor("T0\nT1\nG1 X1 E1\n; M163 S0 P1\n"), std::nullopt);
  EXPECT_EQ(DetectMixFlavor("G1 X1 E2 F1800\n"), std::nullopt);
}

}  // namespace
}  // namespace fusedep
