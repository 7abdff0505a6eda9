// The shipped printer profiles (data/printers/): each loads, names its materials and nozzle files
// and the source of every value, is found by name, and its G-code reads back in its own dialect
// (and in the others it offers) as firmware runs it: the mix in force on every pixel, the
// extrusion, the geometry (tests/support/gcode_reader.h), and the dialect's own rules (M164's
// virtual tool, factors summing to 1 or to 100, M567's tool).
#include "support/printer_profiles.h"

#include <fmt/format.h>
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <random>
#include <set>
#include <sstream>
#include <string>

#include "color/materials.h"
#include "paint/nozzle_units.h"
#include "print/gcode.h"
#include "print/path.h"
#include "print/printer.h"
#include "support/gcode_reader.h"
#include "support/random_commands.h"
#include "util/error.h"
#include "util/files.h"
#include "util/json.h"

namespace fusedep {
namespace {

namespace fs = std::filesystem;
using testing::CheckFootprints;
using testing::FootprintReport;
using testing::FootprintTarget;
using testing::GcodeCommand;
using testing::JumpyCommands;
using testing::ParseGcodeLine;
using testing::ProfileNames;
using testing::ProfileTestName;

TEST(PrinterProfiles, TheHotendsPeopleOwnAreShipped) {
  const std::vector<std::string> names = ProfileNames();
  std::set<int> inputs;
  std::set<GcodeFlavor> flavors;
  for (const std::string& name : names) {
    const PrinterDescription p = LoadPrinterByName(name);
    if (name == "mixing-5") continue;  // fusedep's generic default: any number of materials
    inputs.insert(p.inputs);
    flavors.insert(p.flavor);
  }
  for (const char* n : {"a10m", "a20m", "a10t", "a20t", "z9m3", "z9m4", "diamond-3", "diamond-5"})
    EXPECT_NE(std::find(names.begin(), names.end(), n), names.end()) << n;
  EXPECT_EQ(inputs, (std::set<int>{2, 3, 4, 5}));
  EXPECT_EQ(flavors, (std::set<GcodeFlavor>{GcodeFlavor::kMarlin, GcodeFlavor::kRrf}));
}

class Profile : public ::testing::TestWithParam<std::string> {};

// Loads; names materials and a nozzle that exist and fit its inputs; every value it sets is
// sourced (a repository and path, a document, or "guess").
TEST_P(Profile, LoadsWithItsFilesAndASourceForEveryValue) {
  const fs::path path = ResolvePrinterPath(GetParam());
  EXPECT_EQ(path, DataFile("printers/" + GetParam() + ".json"));
  const PrinterDescription p = LoadPrinter(path);
  EXPECT_EQ(p.file, path);
  EXPECT_FALSE(p.name.empty());
  if (GetParam() == "mixing-5") return;  // the default printer from before the profiles
  const Materials m = LoadMaterials(PrinterDataFile(p, "materials"));
  EXPECT_EQ(m.size(), p.inputs);
  EXPECT_NO_THROW(CheckPrinterInputs(p, m.size(), m.source));
  EXPECT_THROW(CheckPrinterInputs(p, m.size() + 1, "more"), Error);
  EXPECT_NO_THROW(LoadVolumeNozzle(PrinterDataFile(p, "nozzles").string()));
  ASSERT_TRUE(p.bed_size.has_value());
  EXPECT_NO_THROW(CheckPrintFits(p, 100, 100, path.string()));  // a 40 mm image fits the bed
  const nlohmann::json j = ParseJson(ReadFile(path), path.string(), true);
  for (const auto& [key, value] : j.items()) {
    if (key == "name" || key == "notes" || key == "sources" || key == "gcode_flavor") continue;
    if (key == "materials" || key == "nozzle" || key == "inputs" || key == "marlin_mixing" ||
        key == "bed_size" || key == "filament_diameter" || key == "start_gcode" ||
        key == "line_width" || key == "marlin_vtool" || key == "mix_units") {
      ASSERT_TRUE(j["sources"].contains(key)) << GetParam() << ": no source for " << key;
      EXPECT_FALSE(j["sources"][key].get<std::string>().empty());
    }
  }
  for (const auto& [key, value] : j["sources"].items()) {
    const std::string s = value.get<std::string>();
    // A source names a repository path, a document, or says it is a guess.
    EXPECT_TRUE(s.find("guess") != std::string::npos || s.find(": ") != std::string::npos ||
                s.find("https://") != std::string::npos || s.find(".h") != std::string::npos ||
                s.find("fusedep") != std::string::npos)
        << GetParam() << ": " << key << ": " << s;
  }
}

// The factors of one M163 group or M567 line, as written (not normalised).
struct MixLines {
  std::vector<std::vector<double>> groups;  // per mix command: the factors written
  std::vector<std::string> commits;         // the M164 lines
  int m165 = 0;
};

MixLines ImageMixLines(const std::string& gcode, int n) {
  MixLines out;
  std::istringstream in(gcode);
  std::string line;
  bool image = false;
  std::vector<double> group;
  while (std::getline(in, line)) {
    if (line.rfind("; --- image", 0) == 0) image = true;
    if (line.rfind("; --- end_gcode", 0) == 0) image = false;
    const GcodeCommand c = ParseGcodeLine(line);
    if (!image || c.code.empty()) continue;
    if (c.code == "M163") group.push_back(c.Num('P'));
    if (c.code == "M164") {
      out.commits.push_back(line);
      out.groups.push_back(group);
      group.clear();
    }
    if (c.code == "M165") ++out.m165;
    if (c.code == "M567") {
      std::vector<double> raw;
      std::istringstream ratios(c.Text('E'));
      for (std::string r; std::getline(ratios, r, ':');) raw.push_back(std::stod(r));
      out.groups.push_back(raw);
      EXPECT_EQ(raw.size(), static_cast<std::size_t>(n)) << line;
    }
  }
  return out;
}

// The profile's G-code for random commands, read back as its firmware runs it: every pixel's
// footprint covered at the right mix, extrusion rate and height; and the dialect's rules.
TEST_P(Profile, GcodeReadsBackInItsDialect) {
  const PrinterDescription own = LoadPrinterByName(GetParam());
  const int n = own.inputs > 0 ? own.inputs : 5;
  std::vector<std::string> names;
  for (int i = 0; i < n; ++i) names.push_back("m" + std::to_string(i + 1));
  const Path path = Path::Serpentine(7, 5);
  const Mixtures u = JumpyCommands(static_cast<std::size_t>(path.steps()), n, 3);
  struct Dialect {
    GcodeFlavor flavor;
    MarlinMixing mixing;
  };
  std::vector<Dialect> dialects = {{own.flavor, own.marlin_mixing}};
  for (MarlinMixing other : {MarlinMixing::kM163, MarlinMixing::kM165, MarlinMixing::kG1})
    dialects.push_back({GcodeFlavor::kMarlin, other});
  dialects.push_back({GcodeFlavor::kRrf, own.marlin_mixing});
  for (const Dialect& d : dialects) {
    PrinterDescription p = own;
    p.marlin_mixing = d.mixing;
    SCOPED_TRACE(std::string(GcodeFlavorName(d.flavor)) + " " + MarlinMixingName(d.mixing));
    const std::string gcode = WriteGcode(p, path, u, names, d.flavor);
    const testing::ParsedProgram prog = testing::InterpretGcode(gcode, n);
    const double e_per_mm = p.FilamentPerStep() / p.pixel_pitch;
    const FootprintReport r = CheckFootprints(
        prog.moves, p, path,
        [&](std::int64_t t) {
          return FootprintTarget{u.row(static_cast<std::size_t>(t)), e_per_mm, p.origin[2]};
        },
        p.merge_tolerance + std::pow(10.0, -p.mix_decimals) + 1e-12);
    EXPECT_EQ(r.points, path.steps() * 25);
    EXPECT_TRUE(r.ok()) << r.first_problem;
    const MixLines mix = ImageMixLines(gcode, n);
    // The factors as written: fractions summing to exactly 1, or percentages summing to 100
    // (ZONESTAR's firmware resets a mix whose factors sum to less than 1).
    const bool percent = d.flavor == GcodeFlavor::kMarlin && p.mix_units == MixUnits::kPercent;
    for (const auto& g : mix.groups) {
      double sum = 0;
      for (double v : g) sum += v;
      EXPECT_NEAR(sum, percent ? 100.0 : 1.0, 1e-9);
      EXPECT_EQ(g.size(), static_cast<std::size_t>(n));
    }
    if (d.flavor == GcodeFlavor::kRrf) {
      EXPECT_NE(gcode.find(fmt::format("\nM567 P{} E", p.rrf_tool)), std::string::npos);
      EXPECT_EQ(prog.rrf_tool_selected, p.rrf_tool);
    } else if (d.mixing == MarlinMixing::kM163) {
      EXPECT_FALSE(mix.groups.empty());
      EXPECT_EQ(mix.m165, 0);
      // M164 commits to the virtual tool the profile names (ZONESTAR ignores a bare M164), and
      // that tool is selected in the start code.
      const std::string commit =
          p.marlin_vtool >= 0 ? fmt::format("M164 S{}", p.marlin_vtool) : std::string("M164");
      for (const std::string& c : mix.commits) EXPECT_EQ(c, commit);
      if (p.marlin_vtool >= 0) {
        EXPECT_NE(p.start_gcode.marlin.find(fmt::format("T{} ", p.marlin_vtool)),
                  std::string::npos);
      }
    } else {
      EXPECT_TRUE(mix.commits.empty());
    }
  }
}

INSTANTIATE_TEST_SUITE_P(Shipped, Profile, ::testing::ValuesIn(ProfileNames()), ProfileTestName);

TEST(PrinterProfiles, NamesAndFilesResolve) {
  EXPECT_EQ(ResolvePrinterPath("a20m"), DataFile("printers/a20m.json"));
  // Anything that looks like a path is a file, even a missing one (the loader names it).
  EXPECT_EQ(ResolvePrinterPath("my/printer"), fs::path("my/printer"));
  EXPECT_EQ(ResolvePrinterPath("mine.json"), fs::path("mine.json"));
  try {
    ResolvePrinterPath("a21m");
    ADD_FAILURE() << "no error";
  } catch (const Error& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find("printer 'a21m'"), std::string::npos) << what;
    for (const std::string& name : ProfileNames())
      EXPECT_NE(what.find(name), std::string::npos) << name << " not listed: " << what;
    EXPECT_EQ(what.find('\n'), std::string::npos);
  }
}

TEST(PrinterProfiles, ProfileKeysAreChecked) {
  nlohmann::json j = ParseJson(ReadFile(DataFile("printers/z9m4.json")), "z9m4", true);
  auto error = [&](const nlohmann::json& doc) {
    try {
      PrinterFromJson(doc, "p.json");
    } catch (const Error& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  for (const auto& [key, value, expect] :
       std::vector<std::tuple<std::string, nlohmann::json, std::string>>{
           {"mix_units", "percentage", "mix_units"},
           {"marlin_vtool", 16, "marlin_vtool"},
           {"inputs", 1, "inputs"},
           {"inputs", 9, "inputs"},
           {"materials", "", "materials"},
           {"sources", {{"bed_sise", "x"}}, "bed_sise"},
           {"sources", 3, "sources"}}) {
    nlohmann::json bad = j;
    bad[key] = value;
    EXPECT_NE(error(bad).find(expect), std::string::npos) << key << ": " << error(bad);
  }
  // A printer that names a materials file that is not there.
  PrinterDescription p = PrinterFromJson(j, "p.json");
  p.file = "/nowhere/p.json";
  p.materials = "absent-pla";
  EXPECT_THROW(PrinterDataFile(p, "materials"), Error);
}

}  // namespace
}  // namespace fusedep
