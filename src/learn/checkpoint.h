// The checkpoint formats of training, written and read here only: a PPO run's checkpoint.bin
// (ppo.cpp) and the imitation phase's imitation-checkpoint.bin (imitate.cpp), each a container
// (container.h) whose first part is JSON metadata with a common core (CheckpointMeta), and the
// curve rows that the metadata carries. Without LibTorch, so that the
// readers can be tested and fuzzed alone. Internal to the learn layer.
#pragma once
#include <cmath>
#include <cstdint>
#include <nlohmann/json_fwd.hpp>
#include <string>
#include <string_view>
#include <vector>

#include "learn/scoring.h"
#include "util/json.h"

namespace fusedep::learn {

inline constexpr char kPpoMagic[16] = {'F', 'U', 'S', 'E', 'D',  'E',  'P',  '-',
                                       'C', 'K', 'P', 'T', '\n', '\0', '\0', '\0'};
inline constexpr std::uint32_t kPpoVersion = 1;
inline constexpr char kImitationMagic[16] = {'F', 'U', 'S', 'E', 'D', 'E', 'P',  '-',
                                             'D', 'A', 'G', 'G', 'E', 'R', '\n', '\0'};
inline constexpr std::uint32_t kImitationVersion = 1;

// One row of curve.csv.
struct CurveRow {
  std::int64_t iteration = 0, env_steps = 0;
  double wall = 0, mean_reward = NAN, val_de76 = NAN, val_psnr = NAN, entropy = NAN,
         approx_kl = NAN, policy_loss = NAN, value_loss = NAN, clip_fraction = NAN,
         explained_variance = NAN, learning_rate = NAN, entropy_coef = NAN;
  int epochs = 0;
};

// One row of imitation.csv.
struct ImitationRow {
  int round = 0;
  std::int64_t samples = 0;  // in the aggregate after this round
  double expert_share = 0;   // probability of executing the expert's command in the rollout
  double rollout_de76 = 0;   // mean DeltaE76 of the round's deposits
  double loss = 0;           // mean imitation loss of the last epoch
  double val_de76 = 0, val_psnr = 0;
  double wall = 0;
};

// Rows as the metadata stores them (a JSON array each), and back; reading takes a checked view
// of the row (util/json.h), so a damaged row is an Error naming the file, the row and the field.
nlohmann::json RowJson(const CurveRow& r);
nlohmann::json RowJson(const ImitationRow& r);
CurveRow CurveRowFromJson(const JsonField& j);
ImitationRow ImitationRowFromJson(const JsonField& j);

// The metadata both phases' checkpoints carry (JSON keys "config", "rng", "elapsed").
struct CheckpointMeta {
  std::string config;  // the configuration the checkpoint was written with, as JSON text
  std::uint64_t rng = 0;
  double elapsed = 0;  // wall seconds of the run so far, resumed time included
};

// The JSON part of a PPO checkpoint: also "iteration", "env_steps" and "rows".
struct PpoMeta : CheckpointMeta {
  std::int64_t iteration = 0, env_steps = 0;
  std::vector<CurveRow> rows;
};

// The JSON part of an imitation checkpoint: also "round", "best_de76", "best_psnr" and "rows".
struct ImitationMeta : CheckpointMeta {
  int round = 0;
  Score best;
  std::vector<ImitationRow> rows;
};

// A PPO checkpoint's bytes: the metadata, the LibTorch archive and the environment state.
std::string PackPpoCheckpoint(const PpoMeta& meta, const std::string& torch_bytes,
                              const std::string& env_state);
// An imitation checkpoint's bytes: the metadata and the LibTorch archive.
std::string PackImitationCheckpoint(const ImitationMeta& meta, const std::string& torch_bytes);

// The parts of a PPO checkpoint (metadata, LibTorch archive, environment state) with the metadata
// read into `meta`; throws Error naming `origin` (and the field) for anything malformed.
std::vector<std::string> UnpackPpoCheckpoint(std::string_view bytes, const std::string& origin,
                                             PpoMeta& meta);
// The parts of an imitation checkpoint (metadata, LibTorch archive), the same way.
std::vector<std::string> UnpackImitationCheckpoint(std::string_view bytes,
                                                   const std::string& origin, ImitationMeta& meta);

}  // namespace fusedep::learn
