// Whole-program tests of hostile input to `paint` and `calibrate`: the classes of defect a probe
// of bad and extreme inputs found. Each case ends with one line naming the problem and exit
// status 1 (or succeeds) in bounded time, and leaves no output behind on failure.
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>

#include "support/run_cli.h"
#include "support/temp_dir.h"
#include "util/files.h"

namespace fusedep {
namespace {

namespace fs = std::filesystem;
using testing::Quote;
using testing::RunFusedep;

const std::string kSource = FUSEDEP_SOURCE_DIR;

// A 20 x 20 mm box of `layers` external perimeters at 0.2 mm (about 7.7 mm^3 a layer), written
// the way PrusaSlicer marks it; `feature` is its ;TYPE:.
std::string Box(int layers, const std::string& feature = "External perimeter") {
  std::string g = "M83\nG1 X0 Y0 F3000\n";
  for (int l = 1; l <= layers; ++l)
    g += ";LAYER_CHANGE\n;Z:" + std::to_string(0.2 * l) + "\n;TYPE:" + feature +
         "\n;WIDTH:0.45\nG1 Z" + std::to_string(0.2 * l) +
         "\nG1 X20 Y0 E0.8\nG1 X20 Y20 E0.8\nG1 X0 Y20 E0.8\nG1 X0 Y0 E0.8\n";
  return g;
}

class CliPaintCalibrateBounds : public ::testing::Test {
 protected:
  fs::path Write(const std::string& name, const std::string& text) const {
    std::ofstream(dir_ / name, std::ios::binary) << text;
    return dir_ / name;
  }
  // `fusedep ARGS` with this test's gamut cache, ended after `seconds` by timeout(1) (status 124).
  testing::CliResult Run(const std::string& args, int seconds = 60) const {
    return RunFusedep(args, "FUSEDEP_CACHE_DIR=" + Quote((dir_ / "cache").string()) + " timeout " +
                                std::to_string(seconds));
  }
  std::string Paint(const fs::path& gcode, const fs::path& out) const {
    return "paint " + Quote(gcode.string()) + " --color 'gradient:z:#e02020,#2040e0' -o " +
           Quote(out.string()) + " --lut-grid 9";
  }
  // Exit status 1, the output ending in one short line naming the problem, containing `message`
  // (progress bars of the stages before it may come first).
  static void ExpectOneLineError(const testing::CliResult& r, const std::string& message) {
    EXPECT_EQ(r.status, 1) << r.output;
    const auto at = r.output.find("fusedep: error: ");
    ASSERT_NE(at, std::string::npos) << r.output;
    const std::string line = r.output.substr(at);
    EXPECT_NE(line.find(message), std::string::npos) << r.output;
    EXPECT_EQ(line.find('\n'), line.size() - 1) << r.output;
    EXPECT_LT(line.size(), 400u) << r.output;
  }
  testing::TempDir dir_;
};

// Class 6: "nan" kept the default without a word, "-1" wrapped to 2^64 - 1, a range was stated
// in 309 digits and a word was "not in range".
TEST_F(CliPaintCalibrateBounds, NumberOptionsRefuseWhatIsNotAFiniteNumberInRange) {
  const fs::path gcode = Write("box.gcode", Box(2));
  const std::string paint = Paint(gcode, dir_ / "out");
  // (Each fusedep run costs a second here; one case per command, the checks are shared.)
  const struct {
    std::string args, message;
  } cases[] = {
      {paint + " --step-volume nan",
       "--step-volume: must be a number > 0 and at most 10000 "
       "(mm^3), not 'nan'"},
      {"calibrate plate -o " + Quote((dir_ / "p").string()) + " --bead-width 0",
       "--bead-width: must be a number > 0 and at most 10 (mm), not '0'"},
      {"calibrate colors x.csv -o " + Quote((dir_ / "c.json").string()) + " --seed -1",
       "--seed: must be a whole number from 0 to 9223372036854775807, not '-1'"},
  };
  for (const auto& c : cases) {
    const auto r = Run(c.args);
    ExpectOneLineError(r, c.message);
    EXPECT_EQ(r.output.find("179769"), std::string::npos) << r.output;  // DBL_MAX's digits
  }
  EXPECT_FALSE(fs::exists(dir_ / "out"));
}

// Class 2: a file whose every step is hidden was an internal error (a null in a printf).
TEST_F(CliPaintCalibrateBounds, NothingSeenIsAnErrorNamingTheVisibility) {
  const fs::path infill = Write("infill.gcode", Box(2, "Internal infill"));
  ExpectOneLineError(Run(Paint(infill, dir_ / "out")), "no step is seen");
  const fs::path walls = Write("walls.gcode", Box(2));
  ExpectOneLineError(Run(Paint(walls, dir_ / "out") + " --visibility external_perimeter=0"),
                     "--visibility infill=1");
  EXPECT_FALSE(fs::exists(dir_ / "out" / "painted.gcode"));
}

// Class 4: a 281-byte file asked for 2.3 GB; the step bound holds after the conversions.
TEST_F(CliPaintCalibrateBounds, OneHugeMoveIsRefusedBeforeTheWork) {
  const fs::path gcode = Write("huge.gcode",
                               "M83\n;TYPE:External perimeter\nG1 Z0.2\n"
                               "G1 X20 Y20 E2000000\n");
  ExpectOneLineError(Run(Paint(gcode, dir_ / "out"), 30), "more than the 4000000");
}

// Class 11: output folders that are files were filesystem_error exceptions (exit status 2).
TEST_F(CliPaintCalibrateBounds, OutputFoldersThatAreFilesAreOneLineErrors) {
  const fs::path file = Write("file", "x");
  ExpectOneLineError(Run("calibrate swatches -o " + Quote(file.string())), "is not a folder");
  // calibrate colors: the fitted file inside a file, and a report folder that is a file.
  const fs::path csv = kSource + "/fuzz/corpus/swatches_csv/measured.csv";
  ExpectOneLineError(Run("calibrate colors " + Quote(csv.string()) + " -o " +
                         Quote((file / "x.json").string()) + " --iterations 2"),
                     "is not a folder");
  ExpectOneLineError(Run("calibrate colors " + Quote(csv.string()) + " -o " +
                         Quote((dir_ / "fitted.json").string()) + " --iterations 2 --report " +
                         Quote(file.string())),
                     "is not a folder");
  EXPECT_FALSE(fs::exists(dir_ / "fitted.json"));
}

// Class 12: a one-row file said "--folds 5 must be in [2, 1]".
TEST_F(CliPaintCalibrateBounds, ASingleSwatchSaysWhatTheFitNeeds) {
  const fs::path one = Write("one.csv", "L,a,b,cyan,white\n60,-20,-20,0.5,0.5\n");
  ExpectOneLineError(
      Run("calibrate colors " + Quote(one.string()) + " -o " + Quote((dir_ / "f.json").string())),
      "1 swatch; the cross-validation needs at least 2");
  const fs::path three = Write("three.csv",
                               "L,a,b,cyan,white\n60,-20,-20,0.5,0.5\n80,-5,-5,0.1,0.9\n"
                               "50,-30,-30,0.9,0.1\n");
  ExpectOneLineError(Run("calibrate colors " + Quote(three.string()) + " -o " +
                         Quote((dir_ / "f.json").string()) + " --folds 5"),
                     "--folds 5 is more than the 3 swatches");
}

// Class 16: Ceres' glog warnings reached the terminal (one per fit with --threads above what its
// build supports).
TEST_F(CliPaintCalibrateBounds, TheSolverLogsNothing) {
  const fs::path csv = kSource + "/fuzz/corpus/swatches_csv/measured.csv";
  const auto r = Run("calibrate colors " + Quote(csv.string()) + " -o " +
                     Quote((dir_ / "fitted.json").string()) + " --iterations 3 --threads 64");
  EXPECT_EQ(r.status, 0) << r.output;
  EXPECT_EQ(r.output.find("InitGoogleLogging"), std::string::npos) << r.output;
  EXPECT_EQ(r.output.find("num_threads"), std::string::npos) << r.output;
}

// Class 9: every --lag-volume of 60 mm^3 or more spun forever in the plate's simulation.
TEST_F(CliPaintCalibrateBounds, PlatesForSlowNozzlesAreWritten) {
  const auto r = Run("calibrate plate -o " + Quote((dir_ / "plate").string()) +
                         " --lag-volume 79",  // what the fit recommends for a slow nozzle
                     60);
  EXPECT_EQ(r.status, 0) << r.output;
  EXPECT_TRUE(fs::is_regular_file(dir_ / "plate" / "preview.png"));
  ExpectOneLineError(
      Run("calibrate plate -o " + Quote((dir_ / "fine").string()) + " --bead-width 0.0001", 30),
      "would hold");
}

// Class 13: a layout's materials_file was opened wherever it pointed (and its first byte shown).
// A layout names its materials beside it; the plate writes them there.
TEST_F(CliPaintCalibrateBounds, ALayoutReadsMaterialsOnlyFromItsFolder) {
  const fs::path plate = dir_ / "plate";
  ASSERT_EQ(Run("calibrate plate -o " + Quote(plate.string())).status, 0);
  EXPECT_TRUE(fs::is_regular_file(plate / "materials.json"));
  const fs::path layout = plate / "layout.json";
  nlohmann::json j = nlohmann::json::parse(ReadFile(layout));
  EXPECT_EQ(j["materials_file"], "materials.json");
  const std::string render =
      "calibrate render --layout " + Quote(layout.string()) + " --dpi 20 -o ";
  // The same materials outside the layout's folder: refused, never opened (the other forms, '..'
  // and links, are files_test's).
  fs::copy_file(plate / "materials.json", dir_ / "outside.json");
  const std::string named = (dir_ / "outside.json").string();
  j["materials_file"] = named;
  std::ofstream(layout) << j.dump();
  ExpectOneLineError(Run(render + Quote((dir_ / "b.png").string())),
                     "materials_file '" + named + "' is not a file inside the folder");
  EXPECT_FALSE(fs::exists(dir_ / "b.png"));
  // --materials names them from the command line; the plate's own copy is read without it
  // (cli_calibrate_nozzle_test renders and fits plates that way).
  EXPECT_EQ(Run(render + Quote((dir_ / "b.png").string()) + " --materials " + Quote(named)).status,
            0);
}

// Class 15: SIGKILL left painted.gcode.PID.tmp forever; the next paint into the folder removes
// the temporaries of processes that are gone.
TEST_F(CliPaintCalibrateBounds, TemporariesOfKilledRunsAreRemoved) {
  const pid_t child = ::fork();
  ASSERT_GE(child, 0);
  if (child == 0) ::_exit(0);
  ASSERT_EQ(::waitpid(child, nullptr, 0), child);
  const fs::path out = dir_ / "out";
  fs::create_directories(out);
  const std::string stale = "painted.gcode." + std::to_string(child) + ".tmp";
  std::ofstream(out / stale) << "G1 X1 E1\n";
  const fs::path gcode = Write("box.gcode", Box(2));
  ASSERT_EQ(Run(Paint(gcode, out)).status, 0);
  EXPECT_FALSE(fs::exists(out / stale));
  EXPECT_TRUE(fs::is_regular_file(out / "painted.gcode"));
}

}  // namespace
}  // namespace fusedep
