// Tests of learn/checkpoint: both phases' checkpoints read back what was written, and a damaged
// metadata field (missing, of the wrong type, out of range) is an Error that names the file and
// the field, never a JSON exception.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>
#include <string>

#include "learn/checkpoint.h"
#include "learn/container.h"
#include "learn/train.h"
#include "util/error.h"

namespace fusedep::learn {
namespace {

using nlohmann::json;

PpoMeta SamplePpo() {
  PpoMeta m;
  m.config = "{\"seed\": 1}";
  m.rng = 0xfedcba9876543210ull;
  m.elapsed = 12.5;
  m.iteration = 3;
  m.env_steps = 384;
  CurveRow r;
  r.iteration = 3;
  r.env_steps = 384;
  r.wall = 1.25;
  r.val_de76 = 4.5;  // the other measurements stay NaN: written as null
  r.epochs = 2;
  m.rows = {CurveRow{}, r};
  return m;
}

ImitationMeta SampleImitation() {
  ImitationMeta m;
  m.config = "{}";
  m.rng = 7;
  m.elapsed = 3;
  m.round = 2;
  m.best = {5.25, 30.5};
  ImitationRow r;
  r.round = 2;
  r.samples = 100;
  r.val_de76 = 5.25;
  m.rows = {r};
  return m;
}

// The error of reading a PPO checkpoint whose metadata is `meta`.
std::string PpoError(const json& meta) {
  const std::string bytes = PackParts(kPpoMagic, kPpoVersion, {meta.dump(), "torch", ""});
  try {
    CheckTrainingCheckpoint(bytes, "checkpoint run/checkpoint.bin");
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

json PpoJson() {
  const std::string bytes = PackPpoCheckpoint(SamplePpo(), "torch", "");
  return json::parse(UnpackParts(bytes, kPpoMagic, kPpoVersion, 3, "x")[0]);
}

TEST(Checkpoint, PpoRoundTrip) {
  const PpoMeta in = SamplePpo();
  const std::string bytes = PackPpoCheckpoint(in, "torch bytes", "env state");
  PpoMeta out;
  const auto parts = UnpackPpoCheckpoint(bytes, "here", out);
  ASSERT_EQ(parts.size(), 3u);
  EXPECT_EQ(parts[1], "torch bytes");
  EXPECT_EQ(parts[2], "env state");
  EXPECT_EQ(out.config, in.config);
  EXPECT_EQ(out.rng, in.rng);
  EXPECT_EQ(out.elapsed, in.elapsed);
  EXPECT_EQ(out.iteration, 3);
  EXPECT_EQ(out.env_steps, 384);
  ASSERT_EQ(out.rows.size(), 2u);
  EXPECT_EQ(out.rows[1].val_de76, 4.5);
  EXPECT_TRUE(std::isnan(out.rows[1].val_psnr));
  EXPECT_EQ(out.rows[1].epochs, 2);
  EXPECT_EQ(CheckTrainingCheckpoint(bytes, "here"), 3);
}

TEST(Checkpoint, ImitationRoundTrip) {
  const std::string bytes = PackImitationCheckpoint(SampleImitation(), "torch bytes");
  ImitationMeta out;
  const auto parts = UnpackImitationCheckpoint(bytes, "here", out);
  ASSERT_EQ(parts.size(), 2u);
  EXPECT_EQ(parts[1], "torch bytes");
  EXPECT_EQ(out.round, 2);
  EXPECT_EQ(out.best.de76, 5.25);
  EXPECT_EQ(out.best.psnr, 30.5);
  ASSERT_EQ(out.rows.size(), 1u);
  EXPECT_EQ(out.rows[0].samples, 100);
  EXPECT_EQ(CheckImitationCheckpoint(bytes, "here"), 2);
}

TEST(Checkpoint, MissingFieldIsNamed) {
  for (const char* field : {"config", "rng", "elapsed", "iteration", "env_steps", "rows"}) {
    json meta = PpoJson();
    meta.erase(field);
    const std::string e = PpoError(meta);
    EXPECT_NE(e.find("checkpoint run/checkpoint.bin"), std::string::npos) << e;
    EXPECT_NE(e.find(std::string("\"") + field + "\" is missing"), std::string::npos) << e;
  }
}

TEST(Checkpoint, WrongTypeIsNamed) {
  json meta = PpoJson();
  meta["iteration"] = "three";
  std::string e = PpoError(meta);
  EXPECT_NE(e.find("checkpoint run/checkpoint.bin"), std::string::npos) << e;
  EXPECT_NE(e.find("\"iteration\" must be an integer"), std::string::npos) << e;
  meta = PpoJson();
  meta["rng"] = -1;
  e = PpoError(meta);
  EXPECT_NE(e.find("\"rng\" must be a non-negative integer"), std::string::npos) << e;
  meta = PpoJson();
  meta["rows"] = json::object();
  e = PpoError(meta);
  EXPECT_NE(e.find("\"rows\" must be an array"), std::string::npos) << e;
  // Inside a row: the row and the column are named.
  meta = PpoJson();
  meta["rows"][1][4] = "x";
  e = PpoError(meta);
  EXPECT_NE(e.find("\"rows\"[1][4] must be a number or null"), std::string::npos) << e;
  meta = PpoJson();
  meta["rows"][1].erase(14);
  e = PpoError(meta);
  EXPECT_NE(e.find("\"rows\"[1][14] is missing"), std::string::npos) << e;
  // Metadata that is not an object at all.
  e = PpoError(json::array());
  EXPECT_NE(e.find("must be an object"), std::string::npos) << e;
}

TEST(Checkpoint, ImitationFieldsAreChecked) {
  const std::string good = PackImitationCheckpoint(SampleImitation(), "t");
  json meta = json::parse(UnpackParts(good, kImitationMagic, kImitationVersion, 2, "x")[0]);
  auto error = [](const json& m) -> std::string {
    try {
      CheckImitationCheckpoint(PackParts(kImitationMagic, kImitationVersion, {m.dump(), "t"}),
                               "imitation ck.bin");
    } catch (const Error& e) {
      return e.what();
    }
    return "";
  };
  json m = meta;
  m["round"] = -1;
  std::string e = error(m);
  EXPECT_NE(e.find("imitation ck.bin"), std::string::npos) << e;
  EXPECT_NE(e.find("\"round\" = -1 is outside"), std::string::npos) << e;
  m = meta;
  m.erase("best_psnr");
  e = error(m);
  EXPECT_NE(e.find("\"best_psnr\" is missing"), std::string::npos) << e;
  m = meta;
  m["rows"][0][1] = 1.5;
  e = error(m);
  EXPECT_NE(e.find("\"rows\"[0][1] must be an integer"), std::string::npos) << e;
}

}  // namespace
}  // namespace fusedep::learn
