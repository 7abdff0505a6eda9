// The batched printing environment of the learned policy (DESIGN.md, "Learning"): many slots,
// each printing a path-ordered sequence, stepped together into preallocated buffers.
//
// Step t of a slot: the policy has seen the observation of state t and chosen an action a_t
// (materials floats); the action becomes the command u_t (ActionMode), the nozzle mixes
// (print/nozzle.h, with the same arithmetic as NozzleState), the chamber M_t is deposited at
// pixel t and the reward is -DeltaE76(KM(M_t), target_t).
//
// Observation of state t (ObservationSpec):
//   window  [channels][L]: for the pixels p = t + offset + j, j < L: target Lab scaled by 1/100,
//           then (observe_inverse) the inverse mixture; zeros (black, no mixture) past the end.
//   extra   [(n + 2) N] (nozzle_state): the chamber M_{t-1}, the n pending commands oldest first
//           (u_{t-n} .. u_{t-1}), and the predicted chamber M_{t+n-1}, which the pending
//           commands alone determine: the chamber u_t mixes into.
//
// With nozzle_inputs the observation does not depend on the delay's size: the window's pixels
// are p = t + n + offset + j (from the pixel u_t first reaches), and extra is [2 N + 3]: the
// predicted chamber P = M_{t+n-1}, delay's command D (control/delay.h, feedback 1, for P and
// pixel t + n), the gate g, xi and n / kDelayInputScale. From P on, the problem is the zero-delay
// one (learn/expert.h), so n only shifts the window; each slot may have its own nozzle
// (SetNozzle), up to the spec's delay.
//
// The gate (action delay_residual). With perfect tracking the deadbeat commands over the window
// are d_0 = (w_s - (1 - xi) P) / xi and d_j = (w_{s+j} - (1 - xi) w_{s+j-1}) / xi (s = t + n,
// w the inverse mixtures). If every one is on the simplex, delay's commands put every deposit of
// the window exactly on target, which no plan can improve: g = 0 and the command is D itself.
// Otherwise g = min(1, (the most negative entry's size) / kGateScale), a continuous measure of
// how far the window is from what the deadbeat can follow.
// Nothing is allocated after construction; slots are independent (no shared state).
#pragma once
#include <cstdint>
#include <span>
#include <vector>

#include "color/kubelka_munk.h"
#include "learn/config.h"
#include "print/nozzle.h"

namespace fusedep::learn {

// Path-ordered data one slot prints: `length` steps of target Lab (3 floats) and inverse
// mixtures (materials doubles). Not owned.
struct Sequence {
  const float* lab = nullptr;
  const double* inverse = nullptr;
  std::int64_t length = 0;
};

class BatchEnv {
 public:
  // Throws Error if the spec does not match the materials or the nozzle.
  BatchEnv(const ObservationSpec& spec, const KubelkaMunk& km, const NozzleParams& nozzle,
           int slots);

  int slots() const { return slots_; }
  int materials() const { return n_; }
  int window_size() const { return channels_ * window_; }  // floats per slot
  int extra_size() const { return extra_; }
  // Floats of nozzle state per slot: chamber then pending commands.
  int state_size() const { return state_size_; }
  const ObservationSpec& spec() const { return spec_; }

  // Gives `slot` its own nozzle (spec nozzle_inputs, delay at most the spec's; otherwise only
  // the constructor's nozzle is accepted). Takes effect at the next Start.
  void SetNozzle(int slot, const NozzleParams& nozzle);
  const NozzleParams& nozzle(int slot) const { return nozzle_[slot]; }
  // delay_residual's gate and delay's command in the slot's current state (nozzle_inputs).
  double gate(int slot) const { return gate_[slot]; }
  // Whether the slot's command in its current state is delay's command itself, whatever the
  // action: delay_residual with the gate closed.
  bool CommandIsDelays(int slot) const {
    return spec_.action == ActionMode::kDelayResidual && gate_[slot] == 0.0;
  }
  const double* delay_command(int slot) const {
    return base_.data() + static_cast<std::size_t>(slot) * n_;
  }

  // Starts `slot` on `sequence` at step `begin`, stopping at `end` (<= length), from the
  // nozzle's reset state or, if `state` is non-null, from that state (state_size() doubles).
  void Start(int slot, const Sequence& sequence, std::int64_t begin, std::int64_t end,
             const double* state = nullptr);

  // Steps every slot that is not done with actions (slots x materials, row per slot). For each
  // stepped slot writes, when the pointer is non-null, the command (slots x materials), the
  // deposited mixture (slots x materials) and the reward (slots). Finished slots are skipped
  // and their outputs left untouched.
  void Step(const float* actions, double* commands, double* deposited, float* rewards);

  bool done(int slot) const { return t_[slot] >= end_[slot]; }
  std::int64_t step(int slot) const { return t_[slot]; }
  // Observation buffers: slots x window_size() and slots x extra_size().
  const float* window() const { return window_buf_.data(); }
  const float* extra() const { return extra_buf_.data(); }
  std::span<const float> window(int slot) const {
    return {window_buf_.data() + static_cast<std::size_t>(slot) * window_size(),
            static_cast<std::size_t>(window_size())};
  }
  // The nozzle state of a slot: chamber M_{t-1} then the pending commands, oldest first.
  std::span<const double> state(int slot) const {
    return {state_.data() + static_cast<std::size_t>(slot) * state_size_,
            static_cast<std::size_t>(state_size_)};
  }

  // The predicted chamber M_{t+n-1} of `slot` (materials values): the pending commands mixed
  // into the chamber in order, the chamber the next command mixes into.
  void PredictedChamber(int slot, double* m) const;

  // Deterministic evaluation of a stochastic policy: with `sigma` (materials values, the
  // policy's standard deviations) set, Step treats each action as the policy's mean m and issues
  // the mean command of the policy, (1/K) sum_k Command(m + sigma * e_k), over a fixed table of
  // K = kMeanCommandSamples antithetic standard-normal vectors e_k. Because the command map is
  // nonlinear (projection, softmax), Command(m) is not the command the trained stochastic
  // policy issues on average, and training optimises the latter. Empty sigma: Command(m).
  void SetMeanCommand(std::span<const float> sigma);

  // Steps one slot (not done) with a command u (materials values) instead of an action; returns
  // the deposited chamber (materials values, valid until the slot is stepped or started again).
  const double* Advance(int slot, const double* u);

  // The delay rule's command (control/delay.h, feedback 1) in the slot's current state, for any
  // spec: the command the delay controller issues in this state (the shield's fallback).
  void DelayCommand(int slot, double* u) const;

  // The command an action gives in state t of `slot` (for evaluation without stepping).
  void Command(int slot, const float* action, double* u) const;

 private:
  // SetMeanCommand's command for a delay_residual action mean a (as Command per sample).
  void MeanResidualCommand(int slot, const float* a, double* u) const;
  // Mixes command u into the slot's nozzle state; returns the deposited chamber.
  const double* Mix(int slot, const double* u);
  void Observe(int slot);

  // The predicted chamber, the delay rule's command and the gate for the slot's state
  // (nozzle_inputs).
  void DelayInputs(int slot);

  ObservationSpec spec_;
  const KubelkaMunk& km_;
  int slots_ = 0;
  int n_ = 0;
  int window_ = 0;
  int offset_ = 0;
  int channels_ = 0;
  int extra_ = 0;
  int state_size_ = 0;
  std::vector<NozzleParams> nozzle_;  // per slot
  std::vector<double> default_;       // per slot: its nozzle's reset mixture
  std::vector<double> base_;          // per slot: delay's command (nozzle_inputs)
  std::vector<double> predicted_;     // per slot: the predicted chamber it was computed for
  std::vector<double> gate_;          // per slot
  std::vector<Sequence> seq_;
  std::vector<std::int64_t> t_;
  std::vector<std::int64_t> end_;
  std::vector<double> state_;  // slots x (N + n N)
  std::vector<float> window_buf_;
  std::vector<float> extra_buf_;
  std::vector<float> sigma_;  // mean-command mode when non-empty
  std::vector<float> noise_;  // kMeanCommandSamples x materials
};

// The colour error of a deposit: CIE 1976 DeltaE (color::DeltaE76) between the Kubelka-Munk
// colour of mixture m (materials values) and a target CIELAB triple. The environment's reward is
// its negative; imitation's rollout error is its mean.
double DepositDeltaE76(const KubelkaMunk& km, const double* m, const float* target_lab);

// Samples of the fixed table behind SetMeanCommand (pairs e, -e).
inline constexpr int kMeanCommandSamples = 32;

// Lab values are divided by this in observations.
inline constexpr float kLabScale = 100.0f;

// The infeasibility (most negative deadbeat entry over the window) at which the gate opens
// fully: a mixture fraction of 2 %.
inline constexpr double kGateScale = 0.02;

}  // namespace fusedep::learn
