// Tests of the printer description loader: the default file, flavour names, and validation
// errors that name the file and the field.
#include "print/printer.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <numbers>
#include <string>

#include "util/error.h"
#include "util/files.h"

namespace fusedep {
namespace {

using nlohmann::json;

const std::string kDefaultFile = std::string(FUSEDEP_SOURCE_DIR) + "/data/printers/mixing-5.json";

json DefaultJson() { return json::parse(ReadFile(kDefaultFile)); }

// Expects PrinterFromJson to throw Error whose message contains every needle.
void ExpectError(const json& j, std::initializer_list<std::string> needles) {
  try {
    PrinterFromJson(j, "test.json");
    ADD_FAILURE() << "no error for " << j.dump();
  } catch (const Error& e) {
    for (const std::string& needle : needles)
      EXPECT_NE(std::string(e.what()).find(needle), std::string::npos)
          << "'" << needle << "' not in: " << e.what();
  }
}

TEST(Printer, DefaultFileLoadsAndIsAFiveInputMixingPrinter) {
  const PrinterDescription p = LoadPrinter(kDefaultFile);
  EXPECT_EQ(p.flavor, GcodeFlavor::kMarlin);
  EXPECT_GT(p.pixel_pitch, 0);
  EXPECT_GT(p.line_width, 0);
  EXPECT_GT(p.layer_height, 0);
  EXPECT_DOUBLE_EQ(p.filament_diameter, 1.75);
  EXPECT_GT(p.origin[2], 0);
  ASSERT_TRUE(p.bed_size.has_value());
  for (GcodeFlavor f : {GcodeFlavor::kMarlin, GcodeFlavor::kRrf}) {
    const std::string& start = p.start_gcode.For(f);
    EXPECT_NE(start.find("G28"), std::string::npos) << "start code homes";
    EXPECT_FALSE(p.end_gcode.For(f).empty());
  }
  EXPECT_NE(p.start_gcode.marlin.find("M109"), std::string::npos) << "waits for the nozzle";
  EXPECT_NE(p.start_gcode.rrf.find("M116"), std::string::npos) << "waits for the heaters";
}

TEST(Printer, FilamentPerStepIsTheBeadVolumeOverTheCrossSection) {
  PrinterDescription p;
  p.pixel_pitch = 0.5;
  p.line_width = 0.45;
  p.layer_height = 0.25;
  p.filament_diameter = 2.85;
  const double area = std::numbers::pi * 2.85 * 2.85 / 4;
  EXPECT_NEAR(p.FilamentArea(), area, 1e-12);
  EXPECT_NEAR(p.FilamentPerStep(), 0.5 * 0.45 * 0.25 / area, 1e-15);
}

TEST(Printer, FlavourNamesFollowTheSlicers) {
  EXPECT_EQ(ParseGcodeFlavor("marlin"), GcodeFlavor::kMarlin);
  EXPECT_EQ(ParseGcodeFlavor("Marlin2"), GcodeFlavor::kMarlin);
  EXPECT_EQ(ParseGcodeFlavor("rrf"), GcodeFlavor::kRrf);
  EXPECT_EQ(ParseGcodeFlavor("reprapfirmware"), GcodeFlavor::kRrf);
  for (GcodeFlavor f : {GcodeFlavor::kMarlin, GcodeFlavor::kRrf})
    EXPECT_EQ(ParseGcodeFlavor(GcodeFlavorName(f)), f);
  try {
    ParseGcodeFlavor("klipper");
    ADD_FAILURE() << "klipper accepted";
  } catch (const Error& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("klipper"), std::string::npos) << m;
    EXPECT_NE(m.find("marlin"), std::string::npos) << m;
    EXPECT_NE(m.find("rrf"), std::string::npos) << m;
  }
  for (MarlinMixing mm : {MarlinMixing::kG1, MarlinMixing::kM165, MarlinMixing::kM163})
    EXPECT_EQ(ParseMarlinMixing(MarlinMixingName(mm)), mm);
  EXPECT_THROW(ParseMarlinMixing("m166"), Error);
}

TEST(Printer, MissingRequiredFieldsAreNamed) {
  for (const char* field :
       {"gcode_flavor", "pixel_pitch", "line_width", "layer_height", "filament_diameter",
        "print_speed", "travel_speed", "origin", "start_gcode", "end_gcode"}) {
    json j = DefaultJson();
    j.erase(field);
    ExpectError(j, {"test.json", field, "missing"});
  }
}

TEST(Printer, NonPositiveOrNonNumericValuesAreNamed) {
  for (const char* field : {"pixel_pitch", "line_width", "layer_height", "filament_diameter",
                            "print_speed", "travel_speed"}) {
    json j = DefaultJson();
    j[field] = -0.2;
    ExpectError(j, {"test.json", field, "positive"});
    j[field] = 0;
    ExpectError(j, {field, "positive"});
    j[field] = "0.4";
    ExpectError(j, {field, "number"});
  }
  json j = DefaultJson();
  j["origin"] = {10, 10, -0.2};
  ExpectError(j, {"origin", "positive"});
  j["origin"] = {10, 10};
  ExpectError(j, {"origin", "3 numbers"});
  j = DefaultJson();
  j["merge_tolerance"] = -0.01;
  ExpectError(j, {"merge_tolerance", "negative"});
  j["merge_tolerance"] = 1.5;
  ExpectError(j, {"merge_tolerance", "below 1"});
  j = DefaultJson();
  j["travel_lift"] = -1;
  ExpectError(j, {"travel_lift"});
  j = DefaultJson();
  j["mix_decimals"] = 12;
  ExpectError(j, {"mix_decimals"});
  j = DefaultJson();
  j["rrf_tool"] = 0.5;
  ExpectError(j, {"rrf_tool", "integer"});
  j = DefaultJson();
  j["bed_size"] = {220, -1};
  ExpectError(j, {"bed_size", "positive"});
}

TEST(Printer, BadNamesAndCodeAreNamed) {
  json j = DefaultJson();
  j["gcode_flavor"] = "sailfish";
  ExpectError(j, {"gcode_flavor", "sailfish", "marlin", "rrf"});
  j = DefaultJson();
  j["marlin_mixing"] = "m167";
  ExpectError(j, {"marlin_mixing", "g1", "m165", "m163"});
  j = DefaultJson();
  j["start_gcode"] = {"G28", 5};
  ExpectError(j, {"start_gcode", "line 2"});
  j = DefaultJson();
  j["end_gcode"] = {{"marlin", "M84"}};
  ExpectError(j, {"end_gcode", "rrf"});
  j = DefaultJson();
  j["layer_heigth"] = 0.2;
  ExpectError(j, {"unknown field", "layer_heigth"});
}

TEST(Printer, OneCodeServesBothFlavoursAndDefaultsApply) {
  json j = DefaultJson();
  j["start_gcode"] = "G28\nM109 S200";
  j["end_gcode"] = {"M104 S0", "M84"};
  for (const char* optional : {"merge_tolerance", "marlin_mixing", "rrf_tool", "travel_lift",
                               "mix_decimals", "bed_size", "name", "notes"})
    j.erase(optional);
  const PrinterDescription p = PrinterFromJson(j);
  EXPECT_EQ(p.start_gcode.marlin, "G28\nM109 S200");
  EXPECT_EQ(p.start_gcode.rrf, p.start_gcode.marlin);
  EXPECT_EQ(p.end_gcode.marlin, "M104 S0\nM84");
  EXPECT_DOUBLE_EQ(p.merge_tolerance, 0.01);
  EXPECT_EQ(p.marlin_mixing, MarlinMixing::kM165);
  EXPECT_FALSE(p.bed_size.has_value());
}

TEST(Printer, FileErrorsNameTheFile) {
  const auto dir = std::filesystem::temp_directory_path() / "fusedep_printer_test";
  std::filesystem::create_directories(dir);
  const auto bad = dir / "negative.json";
  json j = DefaultJson();
  j["layer_height"] = -0.2;
  WriteFileAtomically(bad, j.dump());
  try {
    LoadPrinter(bad);
    ADD_FAILURE() << "negative layer height accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(bad.string()), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("layer_height"), std::string::npos) << e.what();
  }
  const auto broken = dir / "broken.json";
  WriteFileAtomically(broken, "{\"pixel_pitch\": 0.4,");
  EXPECT_THROW(LoadPrinter(broken), Error);
  EXPECT_THROW(LoadPrinter(dir / "absent.json"), Error);
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace fusedep
