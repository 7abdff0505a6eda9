// Tests for training: the configuration parser, PPO learning on a trivial printer, determinism
// of the curve, and resume equal to an uninterrupted run.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <sstream>

#include "learn/config.h"
#include "learn/policy.h"
#include "learn/train.h"
#include "util/error.h"
#include "util/files.h"

namespace fusedep::learn {
namespace {

std::filesystem::path TempDir(const std::string& name) {
  const auto d = std::filesystem::temp_directory_path() /
                 ("fusedep_learn_train_test_" + std::to_string(::getpid()) + "_" + name);
  std::filesystem::remove_all(d);
  return d;
}

// A test-sized configuration: tiny images, network and budget.
TrainConfig Tiny() {
  TrainConfig c = ParseTrainConfig(R"({
    "procedural_images": 3, "procedural_size": 24, "crop": 16,
    "validation_crops": 2, "validation_crop": 16, "validate_every": 2,
    "window": 5, "channels": [8, 8, 8], "hidden": 32,
    "envs": 4, "rollout_steps": 64, "total_steps": 1536, "epochs": 2, "minibatches": 2,
    "checkpoint_every": 2, "threads": 2})",
                                   "tiny");
  return c;
}

// Every column of curve.csv except wall_seconds.
std::vector<std::string> CurveWithoutWallTime(const std::filesystem::path& dir) {
  std::istringstream in(ReadFile(dir / "curve.csv"));
  std::vector<std::string> rows;
  for (std::string line; std::getline(in, line);) {
    std::vector<std::string> cells;
    std::stringstream ls(line);
    for (std::string cell; std::getline(ls, cell, ',');) cells.push_back(cell);
    cells.erase(cells.begin() + 2);
    std::string joined;
    for (const auto& c : cells) joined += c + ",";
    rows.push_back(joined);
  }
  return rows;
}

std::vector<std::vector<float>> Weights(const std::filesystem::path& file) {
  std::vector<std::vector<float>> w;
  const Policy policy = LoadPolicy(file);
  for (const auto& t : policy.tensors()) w.push_back(t.values);
  return w;
}

TEST(LearnConfig, ParsesValidatesAndRoundTrips) {
  const TrainConfig c = ParseTrainConfig(R"({"window": 9, "activation": "siren",
      "action": "residual", "image_folders": ["a", "b"]})",
                                         "cfg");
  EXPECT_EQ(c.observation.window, 9);
  EXPECT_EQ(c.network.activation, Activation::kSiren);
  EXPECT_EQ(c.observation.action, ActionMode::kResidual);
  EXPECT_EQ(c.image_folders.size(), 2u);
  EXPECT_EQ(c.learning_rate, 1e-3);  // the paper's value is the default
  const std::string text = TrainConfigToJson(c);
  EXPECT_EQ(TrainConfigToJson(ParseTrainConfig(text, "again")), text);
  EXPECT_THROW(ParseTrainConfig(R"({"windw": 9})", "typo"), Error);
  EXPECT_THROW(ParseTrainConfig(R"({"window": "9"})", "type"), Error);
  EXPECT_THROW(ParseTrainConfig(R"({"gamma": 1.5})", "range"), Error);
  EXPECT_THROW(ParseTrainConfig(R"({"activation": "tanh"})", "choice"), Error);
  EXPECT_THROW(ParseTrainConfig("[1]", "array"), Error);
  EXPECT_THROW(ParseTrainConfig("{", "syntax"), Error);
  // The shipped configurations parse.
  for (const char* f : {"configs/default.json", "configs/paper-network.json", "configs/ppo.json",
                        "configs/ppo-finetune.json", "configs/paper.json"})
    EXPECT_NO_THROW(LoadTrainConfig(std::filesystem::path(FUSEDEP_SOURCE_DIR) / f)) << f;
}

TEST(LearnTrain, LearnsTheInverseOnATrivialPrinter) {
  // xi = 1, n = 0: the deposit is the command, so the inverse mapping is optimal. The residual
  // policy starts far from it (a large random correction head) and PPO must learn to cancel it.
  TrainConfig c = Tiny();
  c.xi = 1.0;
  c.delay = 0;
  c.observation.action = ActionMode::kResidualLog;
  c.observation.observe_inverse = true;
  c.actor_head_gain = 1.0;
  c.init_log_std = -1.0;
  c.learning_rate = 3e-3;
  c.gamma = 0.0;  // without memory or delay each step is a bandit: no credit to assign
  c.epochs = 4;
  c.total_steps = 256 * 30;
  c.validate_every = 30;
  c.checkpoint_every = 100;
  const auto dir = TempDir("trivial");
  const TrainResult r = Train(c, dir, false);
  ASSERT_TRUE(r.finished);
  // On this printer naive is the inverse mapping and equals the shift rule.
  EXPECT_NEAR(r.naive_de76, r.shift_de76, 1e-9);
  std::istringstream in(ReadFile(dir / "curve.csv"));
  std::string header, first;
  std::getline(in, header);
  std::getline(in, first);
  std::stringstream fs(first);
  std::string cell;
  for (int k = 0; k < 5; ++k) std::getline(fs, cell, ',');
  const double initial = std::stod(cell);
  EXPECT_GT(initial, r.naive_de76 + 3.0);  // the initial policy is clearly wrong
  EXPECT_LT(r.val_de76, r.naive_de76 + 1.5) << "initial " << initial;
  EXPECT_LT(r.val_de76, 0.4 * initial);
  std::filesystem::remove_all(dir);
}

TEST(LearnTrain, SameSeedSameCurveAndResumeEqualsAnUninterruptedRun) {
  const TrainConfig c = Tiny();
  const auto a = TempDir("a"), b = TempDir("b"), r = TempDir("resumed");
  Train(c, a, false);
  Train(c, b, false);
  EXPECT_EQ(CurveWithoutWallTime(a), CurveWithoutWallTime(b));
  EXPECT_EQ(Weights(a / "policy.pt"), Weights(b / "policy.pt"));
  // Interrupted after 3 of 6 iterations (the checkpoint is at 2... and at the stop), resumed.
  TrainOptions stop;
  stop.stop_after = 3;
  const TrainResult part = Train(c, r, false, {}, stop);
  EXPECT_FALSE(part.finished);
  EXPECT_EQ(part.iterations, 3);
  const TrainResult rest = Train(c, r, true);
  EXPECT_TRUE(rest.finished);
  EXPECT_EQ(rest.iterations, c.Iterations());
  EXPECT_EQ(CurveWithoutWallTime(a), CurveWithoutWallTime(r));
  EXPECT_EQ(Weights(a / "policy.pt"), Weights(r / "policy.pt"));
  EXPECT_EQ(CurveWithoutWallTime(a).size(), static_cast<std::size_t>(c.Iterations() + 2));
  // Resuming with another configuration is refused.
  TrainConfig other = c;
  other.seed = 2;
  EXPECT_THROW(Train(other, r, true), Error);
  EXPECT_THROW(Train(c, TempDir("nothing"), true), Error);
  // A corrupt checkpoint is refused, not trusted.
  std::string ck = ReadFile(r / "checkpoint.bin");
  ck[ck.size() / 2] ^= 1;
  WriteFileAtomically(r / "checkpoint.bin", ck);
  EXPECT_THROW(Train(c, r, true), Error);
  for (const auto& d : {a, b, r}) std::filesystem::remove_all(d);
}

// PPO over a range of nozzles (the delay_residual policy with nozzle inputs): each crop keeps its
// drawn nozzle through the checkpoint, so an interrupted run resumes to the same weights.
TEST(LearnTrain, PpoOverANozzleRangeResumesEqualToAnUninterruptedRun) {
  TrainConfig c = Tiny();
  c.observation.nozzle_inputs = true;
  c.observation.action = ActionMode::kDelayResidual;
  c.observation.observe_inverse = true;
  c.xi_range = {0.3, 0.9};
  c.delay_range = {0, 6};
  c.mean_command = false;
  const TrainConfig config = ParseTrainConfig(TrainConfigToJson(c), "range");
  EXPECT_EQ(config.observation.delay, 6);  // the state is sized for the largest delay
  const auto a = TempDir("range-a"), r = TempDir("range-resumed");
  Train(config, a, false);
  TrainOptions stop;
  stop.stop_after = 3;
  EXPECT_FALSE(Train(config, r, false, {}, stop).finished);
  EXPECT_TRUE(Train(config, r, true).finished);
  EXPECT_EQ(CurveWithoutWallTime(a), CurveWithoutWallTime(r));
  EXPECT_EQ(Weights(a / "policy.pt"), Weights(r / "policy.pt"));
  const Policy policy = LoadPolicy(a / "policy.pt");
  EXPECT_DOUBLE_EQ(policy.info().range.xi_min, 0.3);
  EXPECT_EQ(policy.info().range.delay_max, 6);
  for (const auto& d : {a, r}) std::filesystem::remove_all(d);
}

// Without --resume, training into a folder that holds a run restarted silently: it overwrote the
// early files but kept the old checkpoint.bin, which a later resume would have continued.
TEST(LearnTrain, FolderWithARunIsRefusedWithoutResumeOrOverwrite) {
  const TrainConfig c = Tiny();
  const auto dir = TempDir("existing"), fresh = TempDir("fresh");
  TrainOptions stop;
  stop.stop_after = 2;
  Train(c, dir, false, {}, stop);
  const std::string checkpoint = ReadFile(dir / "checkpoint.bin");
  std::filesystem::create_directories(dir / "notes");
  WriteFileAtomically(dir / "notes" / "mine.txt", "kept");
  try {
    Train(c, dir, false);
    ADD_FAILURE() << "a folder with a run was trained into again";
  } catch (const Error& e) {
    for (const char* needle : {"holds a training run", "checkpoint.bin", "--resume", "--overwrite"})
      EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
  }
  EXPECT_EQ(ReadFile(dir / "checkpoint.bin"), checkpoint);  // nothing was touched
  // With overwrite the old run's files go and the run is that of an empty folder; others stay.
  TrainOptions overwrite;
  overwrite.overwrite = true;
  ASSERT_TRUE(Train(c, dir, false, {}, overwrite).finished);
  ASSERT_TRUE(Train(c, fresh, false).finished);
  EXPECT_EQ(ReadFile(dir / "policy.pt"), ReadFile(fresh / "policy.pt"));
  EXPECT_EQ(CurveWithoutWallTime(dir), CurveWithoutWallTime(fresh));
  EXPECT_EQ(ReadFile(dir / "notes" / "mine.txt"), "kept");
  for (const auto& d : {dir, fresh}) std::filesystem::remove_all(d);
}

TEST(LearnTrain, MetadataOverflowAndDepthAreErrorsNamingTheFile) {
  const auto dir = TempDir("config");
  std::filesystem::create_directories(dir);
  WriteFileAtomically(dir / "huge.json", R"({"learning_rate": 1e999})");
  WriteFileAtomically(dir / "deep.json", "{\"channels\": " + std::string(100000, '[') +
                                             std::string(100000, ']') + "}");
  for (const auto& [name, needle] :
       {std::pair{"huge.json", "out of range"}, {"deep.json", "deeper"}}) {
    try {
      LoadTrainConfig(dir / name);
      ADD_FAILURE() << name;
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find((dir / name).string()), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
    }
  }
  std::filesystem::remove_all(dir);
}

TEST(LearnTrain, WritesTheRunFiles) {
  TrainConfig c = Tiny();
  c.total_steps = 512;
  const auto dir = TempDir("files");
  const TrainResult res = Train(c, dir, false);
  for (const char* f : {"config.json", "curve.csv", "curve.svg", "checkpoint.bin", "policy.pt",
                        "best-policy.pt", "summary.json"})
    EXPECT_TRUE(std::filesystem::exists(dir / f)) << f;
  EXPECT_EQ(res.policy, dir / "policy.pt");
  const std::string svg = ReadFile(dir / "curve.svg");
  EXPECT_EQ(svg.rfind("<svg", 0), 0u);
  EXPECT_NE(svg.find("</svg>"), std::string::npos);
  EXPECT_NE(svg.find("polyline"), std::string::npos);
  const Policy p = LoadPolicy(dir / "policy.pt");
  EXPECT_EQ(p.info().observation.window, 5);
  EXPECT_EQ(p.info().material_names.size(), 5u);
  EXPECT_EQ(ParseTrainConfig(p.info().config_json, "embedded").observation.window, 5);
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace fusedep::learn
