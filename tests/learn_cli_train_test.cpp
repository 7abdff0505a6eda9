// Whole-program tests of `fusedep train`: --config, --stop-after and --resume from the command
// line, a run stopped inside the imitation phase and resumed giving what an uninterrupted run
// gives, the program training what the library trains, and errors exiting with status 1.
#include <dlfcn.h>
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <functional>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "learn/checkpoint.h"
#include "learn/config.h"
#include "learn/container.h"
#include "learn/train.h"
#include "support/run_cli.h"
#include "support/run_files.h"
#include "support/temp_dir.h"
#include "util/files.h"

namespace fusedep {
namespace {

using testing::Quote;
using testing::RunFusedep;

// A test-sized imitation-only run: 3 rounds on tiny crops with a tiny network.
constexpr const char* kTinyConfig = R"({
  "procedural_images": 3, "procedural_size": 24, "crop": 16,
  "validation_crops": 2, "validation_crop": 16, "validate_every": 1,
  "window": 5, "window_offset": 5, "channels": [8, 8, 8], "hidden": 32,
  "observe_inverse": true, "action": "residual_log", "mean_command": false,
  "total_steps": 0, "imitation_rounds": 3, "imitation_crops": 4, "imitation_epochs": 2,
  "imitation_batch": 64, "expert_horizon": 5, "expert_iterations": 5,
  "checkpoint_every": 1, "threads": 2})";

std::vector<std::vector<std::string>> RowsWithoutWallTime(const std::filesystem::path& file) {
  return testing::CsvWithout(file, "wall_seconds");
}

class CliTrainTest : public ::testing::Test {
 protected:
  CliTrainTest() { std::ofstream(dir_ / "tiny.json") << kTinyConfig; }
  testing::CliResult Train(const std::string& run, const std::string& extra) const {
    return RunFusedep("train --config " + Quote((dir_ / "tiny.json").string()) + " -o " +
                      Quote((dir_ / run).string()) + " " + extra);
  }
  testing::TempDir dir_;
};

TEST_F(CliTrainTest, StoppedMidImitationAndResumedEqualsAnUninterruptedRun) {
  const auto whole = Train("whole", "");
  ASSERT_EQ(whole.status, 0) << whole.output;
  EXPECT_NE(whole.output.find("trained 3 imitation rounds"), std::string::npos) << whole.output;
  ASSERT_TRUE(std::filesystem::exists(dir_ / "whole" / "policy.pt"));

  const auto part = Train("resumed", "--stop-after 1");
  ASSERT_EQ(part.status, 0) << part.output;
  EXPECT_NE(part.output.find("stopped after 1 imitation rounds"), std::string::npos) << part.output;
  EXPECT_NE(part.output.find("--resume"), std::string::npos);
  EXPECT_EQ(RowsWithoutWallTime(dir_ / "resumed" / "imitation.csv").size(), 2u)
      << "the header and round 1";
  EXPECT_FALSE(std::filesystem::exists(dir_ / "resumed" / "policy.pt")) << "not finished";

  const auto rest = Train("resumed", "--resume");
  ASSERT_EQ(rest.status, 0) << rest.output;
  EXPECT_NE(rest.output.find("trained 3 imitation rounds"), std::string::npos) << rest.output;
  EXPECT_EQ(RowsWithoutWallTime(dir_ / "whole" / "imitation.csv"),
            RowsWithoutWallTime(dir_ / "resumed" / "imitation.csv"));
  EXPECT_EQ(testing::PolicyWeights(dir_ / "whole" / "policy.pt"),
            testing::PolicyWeights(dir_ / "resumed" / "policy.pt"));
  // The configuration written into the run is the one given with --config.
  EXPECT_EQ(ReadFile(dir_ / "whole" / "config.json"), ReadFile(dir_ / "resumed" / "config.json"));
  EXPECT_NE(ReadFile(dir_ / "whole" / "config.json").find("\"imitation_rounds\": 3"),
            std::string::npos);
}

// `fusedep train` and the library (here, in this process) train the same policy bit for bit. The
// program once took its BLAS from ATLAS, which Debian's Ceres linked into it ahead of the
// system's libblas (CMakeLists.txt), and trained a different policy from the same configuration.
TEST_F(CliTrainTest, TrainsWhatTheLibraryTrainsBitForBit) {
  const auto cli = Train("program", "");
  ASSERT_EQ(cli.status, 0) << cli.output;
  learn::Train(learn::ParseTrainConfig(kTinyConfig, "tiny config"), dir_ / "library", false);
  EXPECT_TRUE(ReadFile(dir_ / "program" / "policy.pt") == ReadFile(dir_ / "library" / "policy.pt"))
      << "the policy files differ";
  EXPECT_EQ(RowsWithoutWallTime(dir_ / "program" / "imitation.csv"),
            RowsWithoutWallTime(dir_ / "library" / "imitation.csv"));
}

// This process's BLAS (LibTorch's matrix products) is the system's libblas.so.3, the library
// scripts/install-deps.sh points at OpenBLAS, not one linked ahead of it.
TEST(Blas, IsTheSystemsLibblas) {
  void* blas = dlopen("libblas.so.3", RTLD_NOW | RTLD_NOLOAD);
  ASSERT_NE(blas, nullptr) << "libblas.so.3 is not loaded";
  void* used = dlsym(RTLD_DEFAULT, "sgemm_");
  ASSERT_NE(used, nullptr);
  Dl_info where{};
  ASSERT_NE(dladdr(used, &where), 0);
  EXPECT_EQ(used, dlsym(blas, "sgemm_")) << "sgemm_ comes from " << where.dli_fname;
  dlclose(blas);
}

// README: errors print one line naming the problem and exit with status 1.
TEST_F(CliTrainTest, ErrorsExitWithStatusOne) {
  auto r = Train("nothing", "--resume");  // no checkpoint to resume from
  EXPECT_EQ(r.status, 1) << r.output;
  r = RunFusedep("train --config " + Quote((dir_ / "absent.json").string()) + " -o " +
                 Quote((dir_ / "x").string()));
  EXPECT_EQ(r.status, 1) << r.output;
  EXPECT_NE(r.output.find("absent.json"), std::string::npos) << r.output;
  std::ofstream(dir_ / "bad.json") << R"({"imitation_roundz": 3})";
  r = RunFusedep("train --config " + Quote((dir_ / "bad.json").string()) + " -o " +
                 Quote((dir_ / "y").string()));
  EXPECT_EQ(r.status, 1) << r.output;
  EXPECT_NE(r.output.find("imitation_roundz"), std::string::npos) << r.output;
}

// A checkpoint whose checksum is right but whose metadata lacks a field or holds one of the wrong
// type is refused with status 1 and a message naming the file and the field (not an internal
// error).
TEST_F(CliTrainTest, DamagedCheckpointMetadataNamesTheFileAndTheField) {
  ASSERT_EQ(Train("damaged", "--stop-after 1").status, 0);
  const std::filesystem::path file = dir_ / "damaged" / "imitation-checkpoint.bin";
  const std::string good = ReadFile(file);
  auto rewrite = [&](const std::function<void(nlohmann::json&)>& damage) {
    std::vector<std::string> parts =
        learn::UnpackParts(good, learn::kImitationMagic, learn::kImitationVersion, 2, "test");
    nlohmann::json meta = nlohmann::json::parse(parts[0]);
    damage(meta);
    parts[0] = meta.dump();
    WriteFileAtomically(file,
                        learn::PackParts(learn::kImitationMagic, learn::kImitationVersion, parts));
  };
  rewrite([](nlohmann::json& m) { m.erase("rng"); });
  auto r = Train("damaged", "--resume");
  EXPECT_EQ(r.status, 1) << r.output;
  EXPECT_NE(r.output.find(file.string()), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("\"rng\" is missing"), std::string::npos) << r.output;
  rewrite([](nlohmann::json& m) { m["round"] = "one"; });
  r = Train("damaged", "--resume");
  EXPECT_EQ(r.status, 1) << r.output;
  EXPECT_NE(r.output.find(file.string()), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("\"round\" must be an integer"), std::string::npos) << r.output;
}

}  // namespace
}  // namespace fusedep
