// Tests of the eval job as a library (run/eval_job.h): planners by name from the registry,
// what is left out, and its reports through the callbacks.
#include "run/eval_job.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "image/image.h"
#include "support/temp_dir.h"
#include "util/error.h"
#include "util/files.h"

namespace fusedep {
namespace {

namespace fs = std::filesystem;

void WriteImage(const fs::path& file, int shift) {
  Image img;
  img.width = 16;
  img.height = 12;
  img.rgb.resize(img.Pixels() * 3);
  for (std::size_t p = 0; p < img.Pixels(); ++p)
    for (int c = 0; c < 3; ++c)
      img.rgb[3 * p + c] = static_cast<std::uint8_t>((p * (7 + c) + shift * 40) % 256);
  SavePng(file, img);
}

run::EvalOptions Options(const testing::TempDir& dir, const std::string& planners) {
  const fs::path images = dir.path() / "images";
  fs::create_directories(images);
  WriteImage(images / "a.png", 0);
  WriteImage(images / "b.png", 1);
  std::ofstream(images / "notes.txt") << "not an image";
  run::EvalOptions o;
  o.images = images.string();
  o.output = (dir.path() / "out").string();
  o.planners = planners;
  o.common.lut_grid = 9;  // small for speed
  o.common.cache_dir = (dir.path() / "cache").string();
  return o;
}

TEST(EvalJob, EvaluatesEveryImageWithEveryAvailablePlanner) {
  const testing::TempDir dir;
  const run::EvalOptions o = Options(dir, "naive, sublayer,learned");
  std::vector<std::string> messages;
  double last_done = -1, total = 0;
  bool finished = false;
  run::Callbacks callbacks;
  callbacks.message = [&](const std::string& m) {
    if (m.rfind("eval: ", 0) == 0) messages.push_back(m);  // not the gamut tables' notes
  };
  callbacks.progress = [&](const run::ProgressEvent& e) {
    if (e.task != "eval") return;
    EXPECT_GE(e.done, last_done);
    last_done = e.done;
    total = e.total;
    finished |= e.finished;
  };
  run::EvalResult r;
  {
    OutputTransaction outputs;
    r = run::RunEval(o, callbacks);
    outputs.Commit();
  }
  const bool has_learned = IsKnownPlanner("learned") && [] {
    const std::vector<std::string> names = PlannerNames();
    return std::find(names.begin(), names.end(), "learned") != names.end();
  }();
  ASSERT_FALSE(has_learned);  // this test binary does not link the learning layer
  EXPECT_EQ(r.report.controllers, (std::vector<std::string>{"naive", "sublayer"}));
  ASSERT_EQ(r.report.unavailable_controllers.size(), 1u);
  EXPECT_EQ(r.report.unavailable_controllers[0].name, "learned");
  ASSERT_EQ(r.report.skipped_files.size(), 1u);
  EXPECT_EQ(r.skipped, 2);  // the text file and the planner
  EXPECT_EQ(messages.size(), 2u);
  ASSERT_EQ(r.report.images.size(), 2u);
  for (const ImageEval& image : r.report.images) {
    ASSERT_EQ(image.runs.size(), 2u);
    EXPECT_EQ(image.runs[1].time_factor, image.runs[1].details["strata"].get<int>());
    EXPECT_TRUE(fs::exists(fs::path(o.output) / image.strip_figure));
  }
  EXPECT_TRUE(finished);
  EXPECT_EQ(last_done, 4.0);
  EXPECT_EQ(total, 4.0);
  EXPECT_EQ(r.figures, 4);
  for (const char* f : {"results.json", "table.md", "index.html"})
    EXPECT_TRUE(fs::exists(fs::path(o.output) / f)) << f;
  EXPECT_EQ(ReadFile(fs::path(o.output) / "table.md"), r.table);
}

TEST(EvalJob, UnknownPlannerIsAnErrorBeforeAnyWork) {
  const testing::TempDir dir;
  EXPECT_THROW(run::RunEval(Options(dir, "naive,nope")), Error);
  EXPECT_FALSE(fs::exists(dir.path() / "cache"));  // no gamut table was built
  EXPECT_THROW(run::ParsePlannerList("naive,,delay"), Error);
  EXPECT_THROW(run::ParsePlannerList("naive,naive"), Error);
  EXPECT_EQ(run::ParsePlannerList(" naive ,delay"), (std::vector<std::string>{"naive", "delay"}));
}

}  // namespace
}  // namespace fusedep
