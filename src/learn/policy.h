// A trained deposition policy: its file format, validation on load, and a fast deterministic
// rollout along a whole print path (the `learned` controller). No LibTorch in this interface.
//
// File format (version 1), little-endian:
//   16 bytes  magic "FUSEDEP-POLICY\n\0"
//   u32       format version
//   u64       length of the metadata JSON, then the JSON: materials (count and names), nozzle
//             (xi, delay), observation (window, window_offset, nozzle_state, observe_inverse,
//             action), network (channels, hidden, activation), the tensor list (name, shape),
//             the training config and a training summary
//   float32   the actor's tensors, in the listed order
//   u64       FNV-1a 64 of every preceding byte
// Loading checks every part (magic, version, sizes, checksum, JSON fields, tensor names and
// shapes against the declared network, finite values) and throws Error saying what is wrong.
//
// Rollout. The policy runs causally along the path: at step t it observes the next `window`
// targets and the nozzle state, and its deterministic command u_t is the mean command of the
// stochastic policy (BatchEnv::SetMeanCommand; or, with mean_command off, the command of the
// mean action).
// For speed the path is cut into segments stepped together as one batch: each segment starts
// from a guess of the nozzle state (the policy run over `warmup` steps before it from the reset
// state); then, in path order, a segment whose guess differs from the true state (the previous
// segment's end) is re-run from the true state until its trajectory meets the first run's, bit
// for bit (the nozzle forgets, so this takes a few dozen steps). The result is exactly the
// sequential rollout's, whatever the segment length or thread count (tests check it).
#pragma once
#include <cstdint>
#include <filesystem>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "color/kubelka_munk.h"
#include "color/mixture.h"
#include "learn/config.h"
#include "learn/kernel.h"
#include "print/nozzle.h"

namespace fusedep::learn {

struct PolicyInfo {
  ObservationSpec observation;  // materials, window, offset, flags, action mode, delay
  NetworkSpec network;
  double xi = 0.6;  // the nozzle the policy was trained for
  // The nozzles it was trained for (file field "nozzle_range"; files without one: xi and, when
  // the nozzle state is observed, the delay). With observation.nozzle_inputs the learned
  // planner refuses a nozzle outside it.
  NozzleRange range;
  // Deterministic commands are the stochastic policy's mean command (BatchEnv::SetMeanCommand)
  // rather than the command of the mean action.
  bool mean_command = true;
  std::vector<std::string> material_names;
  std::string config_json;   // the training configuration, as written by TrainConfigToJson
  std::string summary_json;  // training summary (iterations, env steps, validation), may be {}
};

struct PolicyRunOptions {
  int threads = 0;                    // 0: all cores
  std::int64_t segment_steps = 2048;  // 0: one segment (the plain sequential rollout)
  int warmup = 64;                    // steps run before a segment to guess its nozzle state
};

struct PolicyRunStats {
  std::int64_t segments = 0;
  std::int64_t rerun_segments = 0;  // segments whose guessed start state was not exact
  std::int64_t rerun_steps = 0;     // steps re-run sequentially to make them exact
  std::int64_t unconverged = 0;     // re-runs that never met the first run (still exact)
};

// What the policy did at each step of a rollout (Policy::Commands).
struct PolicyTrace {
  // The network's deterministic action (T x N): zero where delay_residual's gate was closed.
  std::vector<float> actions;
  // 1 where the command was exactly the delay rule's (delay_residual's gate closed), else 0.
  std::vector<unsigned char> delay;
};

class Policy {
 public:
  Policy(PolicyInfo info, std::vector<TensorData> actor);
  Policy(Policy&&) noexcept;
  Policy& operator=(Policy&&) noexcept;
  ~Policy();

  const PolicyInfo& info() const;

  // Throws Error if the policy cannot drive this printer: a different number of materials, a
  // nozzle outside its range (nozzle_inputs) or (when it observes the nozzle state without
  // nozzle inputs) a different delay.
  void CheckCompatible(int materials, const NozzleParams& nozzle) const;

  // The command sequence (T x N, path order) for path-ordered targets (T x 3 CIELAB, the
  // gamut-mapped target) and their inverse mixtures (T x N). Deterministic. With `trace`, also
  // what the policy did at each step (PolicyTrace).
  Mixtures Commands(std::span<const float> target_lab, const Mixtures& inverse,
                    const KubelkaMunk& km, const NozzleParams& nozzle,
                    const PolicyRunOptions& options = {}, PolicyRunStats* stats = nullptr,
                    PolicyTrace* trace = nullptr) const;

  // Deterministic action means for a batch of observations (BatchEnv layout).
  void Act(const float* window, const float* extra, int batch, float* mean, int threads = 1) const;

  // The standard deviations used for the mean command (empty when mean_command is off).
  std::vector<float> Sigma() const;

  // Writes the file atomically (temporary file, then rename).
  void Save(const std::filesystem::path& file) const;
  // The file's bytes.
  std::string Serialize() const;

  // The actor's parameters (names and shapes as NetShapes gives them).
  const std::vector<TensorData>& tensors() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// Throws Error naming the file and the problem for anything but a valid policy file.
Policy LoadPolicy(const std::filesystem::path& file);
// The same from bytes already read; `origin` names them in messages.
Policy ParsePolicy(const std::string& bytes, const std::string& origin);

// The bundled default policy (models/default-policy.pt in the source tree or install prefix).
std::filesystem::path DefaultPolicyPath();

}  // namespace fusedep::learn
