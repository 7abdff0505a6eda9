// Tests of the print job as a library (run/print_job.h): the pipeline without the command line,
// its reports through the callbacks, and planners reached only through the registry.
#include "run/print_job.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <mutex>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "control/controller.h"
#include "eval/report.h"
#include "image/image.h"
#include "support/temp_dir.h"
#include "util/error.h"
#include "util/files.h"

namespace fusedep {
namespace {

namespace fs = std::filesystem;

// A small colourful test image written into `dir`.
fs::path WriteTestImage(const fs::path& dir) {
  Image img;
  img.width = 24;
  img.height = 10;
  img.rgb.resize(img.Pixels() * 3);
  for (int y = 0; y < img.height; ++y)
    for (int x = 0; x < img.width; ++x) {
      std::uint8_t* p = &img.rgb[(static_cast<std::size_t>(y) * img.width + x) * 3];
      p[0] = static_cast<std::uint8_t>(10 * x);
      p[1] = static_cast<std::uint8_t>(25 * y);
      p[2] = static_cast<std::uint8_t>(x < 12 ? 200 : 40);
    }
  const fs::path file = dir / "test.png";
  SavePng(file, img);
  return file;
}

run::PrintOptions Options(const testing::TempDir& dir, const std::string& planner) {
  run::PrintOptions o;
  o.image = WriteTestImage(dir.path()).string();
  o.output = (dir.path() / ("out-" + planner)).string();
  o.planner = planner;
  o.common.lut_grid = 9;  // small for speed
  o.common.cache_dir = (dir.path() / "cache").string();
  return o;
}

// A planner only this test knows: it records the job it was given and plans like naive.
struct Recorded {
  std::mutex mutex;
  std::vector<float> weight;
  bool had_image = false;
  bool prepared = false;
};
Recorded& Record() {
  static Recorded r;
  return r;
}

class RecordingPlanner : public Controller {
 public:
  std::string name() const override { return "test-recording"; }
  void Prepare(const PlanContext& context) override {
    std::lock_guard<std::mutex> lock(Record().mutex);
    Record().prepared = context.materials != nullptr && context.load_gamut != nullptr;
  }
  PrintPlan PlanPrint(const PlanInput& input) override {
    {
      std::lock_guard<std::mutex> lock(Record().mutex);
      Record().weight = input.job->weight;
      Record().had_image = input.image && input.image->image && input.image->path;
    }
    PrintPlan plan = Controller::PlanPrint(input);
    plan.warnings.push_back("recorded");
    return plan;
  }

 protected:
  Mixtures DoPlan(const Job& job, const ControllerProgressFn& progress) override {
    if (progress) progress(1.0, "done");
    return job.inverse;
  }
};

TEST(PrintJob, RunsARegisteredPlannerByNameAndReportsThroughCallbacks) {
  RegisterController("test-recording", [](const ControllerOptions&) {
    return std::unique_ptr<Controller>(new RecordingPlanner);
  });
  const testing::TempDir dir;
  const run::PrintOptions o = Options(dir, "test-recording");
  std::vector<std::string> tasks, warnings;
  bool gamut_finished = false;
  run::Callbacks callbacks;
  callbacks.progress = [&](const run::ProgressEvent& e) {
    tasks.push_back(e.task);
    gamut_finished |= e.task == "gamut table" && e.finished;
  };
  callbacks.warning = [&](const std::string& w) { warnings.push_back(w); };
  run::PrintResult r;
  {
    OutputTransaction outputs;
    r = run::RunPrint(o, callbacks);
    outputs.Commit();
  }
  EXPECT_TRUE(gamut_finished);  // a fresh cache: the table was built and reported
  EXPECT_NE(std::find(tasks.begin(), tasks.end(), "plan"), tasks.end());
  EXPECT_EQ(warnings, std::vector<std::string>{"recorded"});
  EXPECT_EQ(r.warnings, warnings);
  {
    std::lock_guard<std::mutex> lock(Record().mutex);
    EXPECT_TRUE(Record().prepared);
    EXPECT_TRUE(Record().had_image);
    // An image is one source of jobs: every pixel counts the same.
    EXPECT_EQ(Record().weight, std::vector<float>(240, 1.0f));
  }
  // The files the result names, and scores equal to a re-scoring of the written images.
  const fs::path out = o.output;
  for (const std::string& f : r.files) EXPECT_TRUE(fs::exists(out / f)) << f;
  EXPECT_EQ(r.files, (std::vector<std::string>{"feedrates.csv", "print.gcode", "metrics.json"}));
  const Scores again = ScoreImages(LoadImage(out / "target.png"), LoadImage(out / "print.png"));
  EXPECT_EQ(again.de76, r.de76);
  EXPECT_EQ(again.psnr, r.psnr);
  const nlohmann::json m = nlohmann::json::parse(ReadFile(out / "metrics.json"));
  EXPECT_EQ(m["controller"], "test-recording");
  EXPECT_FALSE(m.contains("optimal"));  // only the optimal planner describes its options
}

TEST(PrintJob, StratifiedPlanWritesItsOwnFiles) {
  const testing::TempDir dir;
  const run::PrintOptions o = Options(dir, "sublayer");
  run::PrintResult r;
  {
    OutputTransaction outputs;
    r = run::RunPrint(o);
    outputs.Commit();
  }
  EXPECT_GE(r.strata, 1);
  EXPECT_FALSE(r.strata_note.empty());
  EXPECT_EQ(r.files, (std::vector<std::string>{"strata.json", "thickness.csv", "print.gcode",
                                               "metrics.json"}));
  const fs::path out = o.output;
  EXPECT_TRUE(fs::exists(out / "target-cmy.png"));
  EXPECT_FALSE(fs::exists(out / "feedrates.csv"));
  const nlohmann::json m = nlohmann::json::parse(ReadFile(out / "metrics.json"));
  EXPECT_EQ(m["sublayer"]["strata"], r.strata);
}

TEST(PrintJob, OptimalRecordsItsOptionsTreeAndUnknownNamesListTheValidOnes) {
  const testing::TempDir dir;
  run::PrintOptions o = Options(dir, "optimal");
  o.planner_options.optimal.iterations = 7;
  {
    OutputTransaction outputs;
    run::RunPrint(o);
    outputs.Commit();
  }
  const nlohmann::json m = nlohmann::json::parse(ReadFile(fs::path(o.output) / "metrics.json"));
  EXPECT_EQ(m["optimal"]["iterations"], 7);
  EXPECT_EQ(m["optimal"], ToJson(o.planner_options.optimal));
  o.planner = "optimul";
  try {
    run::RunPrint(o);
    FAIL() << "no error for an unknown planner";
  } catch (const Error& e) {
    for (const std::string& name : PlannerNames())
      EXPECT_NE(std::string(e.what()).find(name), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace fusedep
