// The training configuration: every hyperparameter of the learned policy in one JSON document.
//
// Each key, its default and where its value comes from is documented in docs/learning.md;
// configs/paper.json holds the paper's set-up and configs/default.json the shipped one. Unknown
// keys are an error (a typo must not silently fall back to a default).
#pragma once
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "print/nozzle.h"

namespace fusedep::learn {

// How an action becomes a feed-rate command u_t on the simplex.
enum class ActionMode {
  kSoftmax,        // u = softmax(a): the paper's set-up, the policy must learn colour inversion
  kResidual,       // u = simplex projection of (inverse mixture of pixel t + n) + a: the shift rule
                   // plus a learned correction, additive in mixture space
  kResidualLog,    // u = softmax(log(inverse mixture of pixel t + n + eps) + a): the shift rule
                   // with a learned multiplicative correction (eps = kResidualLogEps)
  kDelayResidual,  // u = D if g = 0, else softmax(log(D + eps) + g a): the delay rule's command D
                   // (control/delay.h) with a gated multiplicative correction; the gate g in
                   // [0, 1] is 0 wherever the deadbeat is feasible over the whole window, so
                   // there the policy issues exactly delay's command (learn/env.h)
};

// The floor under the inverse mixture in the log-space residual: a = 0 gives the inverse with
// every entry raised by at most this (relative 5e-6 for 5 materials), and a material absent from
// it stays absent unless the correction asks for about +11.5.
inline constexpr double kResidualLogEps = 1e-5;

enum class Activation { kRelu, kSiren, kPaper };

const char* ToString(ActionMode mode);
const char* ToString(Activation activation);
// Throw Error naming the valid choices.
ActionMode ParseActionMode(const std::string& name);
Activation ParseActivation(const std::string& name);

// What the policy observes and how it acts (also stored in every policy file).
struct ObservationSpec {
  int materials = 5;      // N
  int window = 15;        // L: pixels of the path observed (paper, section IV-A: 15)
  int window_offset = 0;  // the window starts at pixel t + offset (paper: 0, the nozzle position)
  bool nozzle_state = true;      // observe chamber, pending commands and the predicted chamber
  bool observe_inverse = false;  // observe the inverse mixtures of the window's pixels
  ActionMode action = ActionMode::kSoftmax;
  int delay = 5;  // the nozzle delay n the observation was built for (sizes the nozzle state);
                  // with nozzle_inputs the largest delay the policy accepts
  // The nozzle as an input (learn/env.h): the window starts at the pixel the command first
  // reaches (t + n + offset), and the vector beside it is [predicted chamber, delay's command,
  // gate, xi, n / kDelayInputScale], whatever n is; one policy drives any nozzle in its range.
  bool nozzle_inputs = false;

  // Channels per window position: 3 (Lab) + N if observe_inverse.
  int WindowChannels() const { return 3 + (observe_inverse ? materials : 0); }
  // Length of the vector beside the window: chamber, n pending commands, predicted chamber; or,
  // with nozzle_inputs, predicted chamber, delay's command, gate, xi and n.
  int ExtraSize() const {
    if (nozzle_inputs) return 2 * materials + 3;
    return nozzle_state ? (delay + 2) * materials : 0;
  }
};

// The delay input of a nozzle_inputs observation is n divided by this.
inline constexpr float kDelayInputScale = 10.0f;

// The nozzles a policy drives: xi in [xi_min, xi_max] and delay in [delay_min, delay_max].
struct NozzleRange {
  double xi_min = 0.6, xi_max = 0.6;
  int delay_min = 5, delay_max = 5;
  bool Contains(const NozzleParams& nozzle) const;
  bool Single() const { return xi_min == xi_max && delay_min == delay_max; }
  std::string ToString() const;  // "xi 0.3-0.9, delay 0-10 steps"
};

// Network shape (DESIGN.md, "Networks"): three 1x3 convolutions, flatten, one hidden layer.
struct NetworkSpec {
  std::vector<int> channels = {32, 64, 128};  // paper, section V: 32, 64, 128 filters
  int hidden = 512;                           // paper, section V: 512 units
  Activation activation = Activation::kRelu;
};

struct TrainConfig {
  // Printer.
  std::string materials;  // materials file; empty = the bundled default
  double xi = 0.6;        // paper, section III
  int delay = 5;          // paper, section III
  // Train over a range of nozzles (needs nozzle_inputs): each crop's nozzle is drawn uniformly,
  // xi in [xi_range[0], xi_range[1]] and the delay an integer in [delay_range[0],
  // delay_range[1]]. Empty: the one nozzle (xi, delay).
  std::vector<double> xi_range;
  std::vector<int> delay_range;
  NozzleRange Range() const;

  // Training data.
  std::uint64_t data_seed = 1;
  int procedural_images = 48;
  int procedural_size = 128;
  std::vector<std::string> image_folders;  // extra training images (PNG/JPEG), resized
  int folder_image_width = 128;
  int crop = 75;  // paper, section VI-A: 75 x 75 crops

  // Validation: fixed procedural crops from their own seed, scored deterministically.
  std::uint64_t validation_seed = 1000003;
  int validation_crops = 8;
  int validation_crop = 48;
  int validate_every = 5;  // iterations (and always the first and the last)

  // Observation, action, network.
  ObservationSpec observation;  // materials and delay are filled in from the printer
  NetworkSpec network;
  double init_log_std = -0.5;     // initial log standard deviation of the action noise
  bool mean_command = true;       // evaluate with the stochastic policy's mean command
  double actor_head_gain = 0.01;  // orthogonal-init gain of the actor's output layer (0: zero)
  double critic_head_gain = 1.0;

  // PPO.
  std::uint64_t seed = 1;
  int envs = 16;            // crops stepped together
  int rollout_steps = 256;  // steps per env per iteration
  std::int64_t total_steps = 1'000'000;
  int epochs = 4;
  int minibatches = 4;
  double learning_rate = 1e-3;  // paper, section V
  bool anneal_lr = true;        // paper: annealed linearly to 0
  double entropy_coef = 1e-4;   // paper, section V
  bool anneal_entropy = true;   // paper: annealed linearly to 0
  double gamma = 0.99;          // paper, section V
  double gae_lambda = 0.95;
  double clip = 0.2;
  bool clip_value = false;
  double value_coef = 0.5;
  double max_grad_norm = 0.5;
  double adam_eps = 1e-5;
  bool normalize_advantages = true;
  double target_kl = 0;  // stop an iteration's epochs once the approximate KL exceeds it (0: off)
  double reward_scale = 0.01;        // rewards (-DeltaE76) are multiplied by this for the critic
  int critic_warmup_iterations = 0;  // first iterations update the critic only

  // Imitation warm start (learn/imitate.h): DAgger rounds with the optimal controller as the
  // expert, run before PPO. 0 rounds: pure PPO.
  int imitation_rounds = 0;
  int imitation_crops = 16;     // crops rolled out (and labelled) per round
  double imitation_beta = 0.5;  // round r executes the expert's command with probability beta^r
  double imitation_keep = 1.0;  // fraction of the labelled states kept as samples (random)
  int imitation_epochs = 2;     // passes over the aggregated samples per round
  int imitation_batch = 256;    // samples per gradient step
  double imitation_learning_rate = 1e-3;
  double imitation_ridge = 0.01;  // added to the loss curvature Q, times its mean diagonal
  std::int64_t imitation_max_samples = 1'000'000;  // the oldest rounds' samples are dropped beyond
  int expert_horizon = 15;                         // pixels the expert optimises over
  int expert_iterations = 10;                      // its Gauss-Newton iterations

  // Run.
  int threads = 2;            // torch intra-op threads and rollout threads
  int checkpoint_every = 10;  // iterations
  std::string gamut_cache;    // gamut LUT cache folder; empty = DefaultCacheDir()

  // Derived: PPO iterations = total_steps / (envs * rollout_steps), at least 1; 0 when
  // total_steps is 0 (allowed only after imitation rounds).
  std::int64_t Iterations() const;
  std::int64_t StepsPerIteration() const { return static_cast<std::int64_t>(envs) * rollout_steps; }
};

// Parses and validates; throws Error naming the key. `origin` names the text in messages.
TrainConfig ParseTrainConfig(const std::string& json_text, const std::string& origin);
TrainConfig LoadTrainConfig(const std::filesystem::path& file);
// The full configuration (every key, defaults included) as pretty JSON.
std::string TrainConfigToJson(const TrainConfig& config);
// Throws Error if a value is out of range.
void Validate(const TrainConfig& config);

}  // namespace fusedep::learn
