// Checkpoint formats of training (checkpoint.h).
#include "learn/checkpoint.h"

#include <fmt/format.h>

#include <cmath>
#include <limits>
#include <nlohmann/json.hpp>

#include "learn/container.h"
#include "learn/train.h"
#include "util/error.h"

namespace fusedep::learn {

using nlohmann::json;

namespace {

// A non-negative int field.
int Count(const JsonField& f) {
  return static_cast<int>(f.IntegerIn(0, std::numeric_limits<int>::max()));
}

json CommonJson(const CheckpointMeta& m) {
  return {{"config", m.config}, {"rng", m.rng}, {"elapsed", m.elapsed}};
}

void ReadCommon(const JsonField& j, CheckpointMeta& m) {
  m.config = j["config"].String();
  m.rng = j["rng"].Unsigned();
  m.elapsed = j["elapsed"].Number();
}

// The metadata of a container as a checked view named after `origin`, handed to `read`.
template <class F>
void ReadMeta(const std::string& text, const std::string& origin, F&& read) {
  const json j = ParseJson(text, origin + ": metadata");
  const JsonField root(j, origin + ": metadata");
  read(root);
}

template <class Row, class F>
std::vector<Row> ReadRows(const JsonField& rows, F&& from_json) {
  std::vector<Row> out;
  const std::size_t count = rows.size();
  for (std::size_t k = 0; k < count; ++k) out.push_back(from_json(rows[k]));
  return out;
}

template <class Row>
json RowsJson(const std::vector<Row>& rows) {
  json list = json::array();
  for (const Row& r : rows) list.push_back(RowJson(r));
  return list;
}

}  // namespace

json RowJson(const CurveRow& r) {
  auto num = [](double v) { return std::isfinite(v) ? json(v) : json(nullptr); };
  return json::array({r.iteration, r.env_steps, r.wall, num(r.mean_reward), num(r.val_de76),
                      num(r.val_psnr), num(r.entropy), num(r.approx_kl), num(r.policy_loss),
                      num(r.value_loss), num(r.clip_fraction), num(r.explained_variance),
                      num(r.learning_rate), num(r.entropy_coef), r.epochs});
}

CurveRow CurveRowFromJson(const JsonField& j) {
  CurveRow r;
  r.iteration = j[0].Integer();
  r.env_steps = j[1].Integer();
  r.wall = j[2].Number();
  r.mean_reward = j[3].NumberOrNull();
  r.val_de76 = j[4].NumberOrNull();
  r.val_psnr = j[5].NumberOrNull();
  r.entropy = j[6].NumberOrNull();
  r.approx_kl = j[7].NumberOrNull();
  r.policy_loss = j[8].NumberOrNull();
  r.value_loss = j[9].NumberOrNull();
  r.clip_fraction = j[10].NumberOrNull();
  r.explained_variance = j[11].NumberOrNull();
  r.learning_rate = j[12].NumberOrNull();
  r.entropy_coef = j[13].NumberOrNull();
  r.epochs = Count(j[14]);
  return r;
}

json RowJson(const ImitationRow& r) {
  return json::array(
      {r.round, r.samples, r.expert_share, r.rollout_de76, r.loss, r.val_de76, r.val_psnr, r.wall});
}

ImitationRow ImitationRowFromJson(const JsonField& j) {
  ImitationRow r;
  r.round = Count(j[0]);
  r.samples = j[1].Integer();
  r.expert_share = j[2].Number();
  r.rollout_de76 = j[3].Number();
  r.loss = j[4].Number();
  r.val_de76 = j[5].Number();
  r.val_psnr = j[6].Number();
  r.wall = j[7].Number();
  return r;
}

std::string PackPpoCheckpoint(const PpoMeta& meta, const std::string& torch_bytes,
                              const std::string& env_state) {
  json j = CommonJson(meta);
  j["iteration"] = meta.iteration;
  j["env_steps"] = meta.env_steps;
  j["rows"] = RowsJson(meta.rows);
  return PackParts(kPpoMagic, kPpoVersion, {j.dump(), torch_bytes, env_state});
}

std::string PackImitationCheckpoint(const ImitationMeta& meta, const std::string& torch_bytes) {
  json j = CommonJson(meta);
  j["round"] = meta.round;
  j["best_de76"] = meta.best.de76;
  j["best_psnr"] = meta.best.psnr;
  j["rows"] = RowsJson(meta.rows);
  return PackParts(kImitationMagic, kImitationVersion, {j.dump(), torch_bytes});
}

std::vector<std::string> UnpackPpoCheckpoint(std::string_view bytes, const std::string& origin,
                                             PpoMeta& meta) {
  std::vector<std::string> parts = UnpackParts(bytes, kPpoMagic, kPpoVersion, 3, origin);
  ReadMeta(parts[0], origin, [&](const JsonField& j) {
    ReadCommon(j, meta);
    meta.iteration = j["iteration"].Integer();
    meta.env_steps = j["env_steps"].Integer();
    meta.rows = ReadRows<CurveRow>(j["rows"], CurveRowFromJson);
  });
  if (meta.iteration < 0 || meta.env_steps < 0)
    throw Error(fmt::format("{}: negative iteration or step count", origin));
  return parts;
}

std::vector<std::string> UnpackImitationCheckpoint(std::string_view bytes,
                                                   const std::string& origin, ImitationMeta& meta) {
  std::vector<std::string> parts =
      UnpackParts(bytes, kImitationMagic, kImitationVersion, 2, origin);
  ReadMeta(parts[0], origin, [&](const JsonField& j) {
    ReadCommon(j, meta);
    meta.round = Count(j["round"]);
    meta.best = {j["best_de76"].Number(), j["best_psnr"].Number()};
    meta.rows = ReadRows<ImitationRow>(j["rows"], ImitationRowFromJson);
  });
  return parts;
}

std::int64_t CheckTrainingCheckpoint(std::string_view bytes, const std::string& origin) {
  PpoMeta meta;
  UnpackPpoCheckpoint(bytes, origin, meta);
  return meta.iteration;
}

int CheckImitationCheckpoint(std::string_view bytes, const std::string& origin) {
  ImitationMeta meta;
  UnpackImitationCheckpoint(bytes, origin, meta);
  return meta.round;
}

}  // namespace fusedep::learn
