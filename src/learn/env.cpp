// The batched printing environment: action -> command, delayed mixing, reward, observation.
#include "learn/env.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <cstring>

#include "color/delta_e.h"
#include "color/gamut.h"
#include "control/delay.h"
#include "learn/rng.h"
#include "print/nozzle_kernel.h"
#include "util/error.h"

namespace fusedep::learn {

double DepositDeltaE76(const KubelkaMunk& km, const double* m, const float* target_lab) {
  const color::Vec3<double> lab = km.Lab(m);
  const color::Vec3<double> target = {target_lab[0], target_lab[1], target_lab[2]};
  return color::DeltaE76(lab, target);
}

BatchEnv::BatchEnv(const ObservationSpec& spec, const KubelkaMunk& km, const NozzleParams& nozzle,
                   int slots)
    : spec_(spec), km_(km), slots_(slots) {
  n_ = km.materials();
  Validate(nozzle, n_);
  if (spec.materials != n_)
    throw Error(
        fmt::format("policy observes {} materials, the printer has {}", spec.materials, n_));
  if (spec.nozzle_inputs ? nozzle.delay > spec.delay
                         : spec.nozzle_state && spec.delay != nozzle.delay)
    throw Error(fmt::format("policy was built for nozzle delay {}{}, the printer has delay {}",
                            spec.nozzle_inputs ? "up to " : "", spec.delay, nozzle.delay));
  if (spec.action == ActionMode::kDelayResidual && !spec.nozzle_inputs)
    throw Error("the delay_residual action needs nozzle_inputs");
  if (slots < 1) throw Error("environment needs at least one slot");
  if (spec.window < 1) throw Error("observation window must be at least 1");
  window_ = spec.window;
  offset_ = spec.window_offset;
  channels_ = spec.WindowChannels();
  extra_ = spec.nozzle_inputs ? spec.ExtraSize() : spec.nozzle_state ? (nozzle.delay + 2) * n_ : 0;
  state_size_ = (1 + (spec.nozzle_inputs ? spec.delay : nozzle.delay)) * n_;
  nozzle_.assign(slots, nozzle);
  const std::vector<double> reset = ResolvedDefaultMixture(nozzle, n_);
  default_.resize(static_cast<std::size_t>(slots) * n_);
  for (int e = 0; e < slots; ++e) std::copy(reset.begin(), reset.end(), default_.begin() + e * n_);
  base_.assign(static_cast<std::size_t>(slots) * n_, 0.0);
  predicted_.assign(static_cast<std::size_t>(slots) * n_, 0.0);
  gate_.assign(slots, 0.0);
  seq_.assign(slots, Sequence{});
  t_.assign(slots, 0);
  end_.assign(slots, 0);
  state_.assign(static_cast<std::size_t>(slots) * state_size_, 0.0);
  window_buf_.assign(static_cast<std::size_t>(slots) * window_size(), 0.0f);
  extra_buf_.assign(static_cast<std::size_t>(slots) * std::max(extra_, 1), 0.0f);
}

void BatchEnv::SetNozzle(int slot, const NozzleParams& nozzle) {
  if (slot < 0 || slot >= slots_) throw Error("environment slot out of range");
  Validate(nozzle, n_);
  const NozzleParams& now = nozzle_[slot];
  if (!spec_.nozzle_inputs) {
    if (nozzle.xi != now.xi || nozzle.delay != now.delay)
      throw Error("this policy observes one nozzle: its environment cannot change it");
  } else if (nozzle.delay > spec_.delay) {
    throw Error(fmt::format("nozzle delay {} is above the policy's largest, {}", nozzle.delay,
                            spec_.delay));
  }
  nozzle_[slot] = nozzle;
  const std::vector<double> reset = ResolvedDefaultMixture(nozzle, n_);
  std::copy(reset.begin(), reset.end(), default_.begin() + static_cast<std::ptrdiff_t>(slot) * n_);
}

void BatchEnv::Start(int slot, const Sequence& sequence, std::int64_t begin, std::int64_t end,
                     const double* state) {
  if (slot < 0 || slot >= slots_) throw Error("environment slot out of range");
  if (begin < 0 || end < begin || end > sequence.length)
    throw Error(fmt::format("environment range [{}, {}) outside a sequence of {} steps", begin, end,
                            sequence.length));
  seq_[slot] = sequence;
  t_[slot] = begin;
  end_[slot] = end;
  double* s = state_.data() + static_cast<std::size_t>(slot) * state_size_;
  if (state) {
    std::copy(state, state + state_size_, s);
  } else {
    const double* reset = default_.data() + static_cast<std::size_t>(slot) * n_;
    std::fill(s, s + state_size_, 0.0);  // rows past the slot's delay stay 0
    for (int r = 0; r <= nozzle_[slot].delay; ++r) std::copy(reset, reset + n_, s + r * n_);
  }
  if (!done(slot)) Observe(slot);
}

namespace {

// u = softmax(z) (n values), shifted by the largest logit.
void Softmax(const double* z, int n, double* u) {
  double mx = z[0];
  for (int i = 1; i < n; ++i) mx = std::max(mx, z[i]);
  double sum = 0;
  for (int i = 0; i < n; ++i) {
    u[i] = std::exp(z[i] - mx);
    sum += u[i];
  }
  for (int i = 0; i < n; ++i) u[i] /= sum;
}

}  // namespace

void BatchEnv::Command(int slot, const float* a, double* u) const {
  const int n = n_;
  // Logits: the action itself, or (log-space residual) the log of the shift rule's command
  // plus the action.
  double z[kMaxMaterials];
  const Sequence& q = seq_[slot];
  const int delay = nozzle_[slot].delay;
  if (spec_.action == ActionMode::kDelayResidual) {
    const double* d = delay_command(slot);
    const double g = gate_[slot];
    if (g == 0.0) {  // the deadbeat is exact over the window: delay's command itself
      std::copy(d, d + n, u);
      return;
    }
    for (int i = 0; i < n; ++i)
      z[i] = std::log(d[i] + kResidualLogEps) + g * static_cast<double>(a[i]);
  } else {
    // The shift rule's command: the inverse of the pixel u_t first reaches.
    const double* base = q.inverse + std::min(t_[slot] + delay, q.length - 1) * n;
    if (spec_.action == ActionMode::kResidual) {
      for (int i = 0; i < n; ++i) u[i] = base[i] + static_cast<double>(a[i]);
      ProjectToSimplex(u, n);
      return;
    }
    for (int i = 0; i < n; ++i)
      z[i] = static_cast<double>(a[i]) +
             (spec_.action == ActionMode::kResidualLog ? std::log(base[i] + kResidualLogEps) : 0.0);
  }
  Softmax(z, n, u);
}

void BatchEnv::MeanResidualCommand(int slot, const float* a, double* u) const {
  // Command() per sample, with the logarithms of delay's command taken once.
  const int n = n_;
  const double* d = delay_command(slot);
  const double g = gate_[slot];
  std::fill(u, u + n, 0.0);
  if (g == 0.0) {
    for (int k = 0; k < kMeanCommandSamples; ++k)
      for (int i = 0; i < n; ++i) u[i] += d[i];
  } else {
    double log_d[kMaxMaterials] = {}, z[kMaxMaterials] = {}, uk[kMaxMaterials] = {};
    for (int i = 0; i < n; ++i) log_d[i] = std::log(d[i] + kResidualLogEps);
    for (int k = 0; k < kMeanCommandSamples; ++k) {
      for (int i = 0; i < n; ++i) {
        const float sample = a[i] + sigma_[i] * noise_[k * n + i];
        z[i] = log_d[i] + g * static_cast<double>(sample);
      }
      Softmax(z, n, uk);
      for (int i = 0; i < n; ++i) u[i] += uk[i];
    }
  }
  double sum = 0;
  for (int i = 0; i < n; ++i) sum += u[i];
  for (int i = 0; i < n; ++i) u[i] /= sum;
}

const double* BatchEnv::Mix(int slot, const double* u) {
  const int n = n_;
  double* s = state_.data() + static_cast<std::size_t>(slot) * state_size_;
  double* chamber = s;
  const int delay = nozzle_[slot].delay;
  const double xi = nozzle_[slot].xi;
  // The command mixed in now: the oldest pending one, or u itself without delay (the
  // arithmetic of NozzleState::Step).
  const double* src = delay > 0 ? s + n : u;
  nozzle_kernel::MixInPlace(chamber, src, n, 1.0 - xi, xi);
  if (delay > 0) {
    std::memmove(s + n, s + 2 * n, sizeof(double) * static_cast<std::size_t>((delay - 1) * n));
    std::copy(u, u + n, s + static_cast<std::size_t>(delay) * n);
  }
  return chamber;
}

const double* BatchEnv::Advance(int slot, const double* u) {
  const double* chamber = Mix(slot, u);
  ++t_[slot];
  if (!done(slot)) Observe(slot);
  return chamber;
}

void BatchEnv::DelayCommand(int slot, double* u) const {
  const int n = n_;
  const Sequence& q = seq_[slot];
  const std::int64_t s = t_[slot] + nozzle_[slot].delay;  // the pixel u_t first reaches
  if (s >= q.length) {  // reaches none: the last inverse, as the delay controller issues
    std::copy_n(q.inverse + (q.length - 1) * n, n, u);
    return;
  }
  double p[kMaxMaterials];
  PredictedChamber(slot, p);
  DelayStep(km_, p, q.inverse + s * n, q.lab + s * 3, n, nozzle_[slot].xi, 1.0, u);
}

void BatchEnv::SetMeanCommand(std::span<const float> sigma) {
  if (sigma.empty()) {
    sigma_.clear();
    return;
  }
  if (static_cast<int>(sigma.size()) != n_)
    throw Error(fmt::format("{} standard deviations for {} materials", sigma.size(), n_));
  sigma_.assign(sigma.begin(), sigma.end());
  Rng rng(0x6d65616e636d64ull);  // a fixed table: the same commands on every run
  noise_.resize(static_cast<std::size_t>(kMeanCommandSamples) * n_);
  for (int k = 0; k < kMeanCommandSamples; k += 2)
    for (int i = 0; i < n_; ++i) {
      const auto z = static_cast<float>(rng.Normal());
      noise_[k * n_ + i] = z;
      noise_[(k + 1) * n_ + i] = -z;
    }
}

void BatchEnv::Step(const float* actions, double* commands, double* deposited, float* rewards) {
  const int n = n_;
  double u[kMaxMaterials];
  for (int e = 0; e < slots_; ++e) {
    if (done(e)) continue;
    const float* a = actions + static_cast<std::size_t>(e) * n;
    if (sigma_.empty()) {
      Command(e, a, u);
    } else if (spec_.action == ActionMode::kDelayResidual) {
      MeanResidualCommand(e, a, u);
    } else {
      float sample[kMaxMaterials];
      double uk[kMaxMaterials];
      std::fill(u, u + n, 0.0);
      for (int k = 0; k < kMeanCommandSamples; ++k) {
        for (int i = 0; i < n; ++i) sample[i] = a[i] + sigma_[i] * noise_[k * n + i];
        Command(e, sample, uk);
        for (int i = 0; i < n; ++i) u[i] += uk[i];
      }
      double sum = 0;
      for (int i = 0; i < n; ++i) sum += u[i];
      for (int i = 0; i < n; ++i) u[i] /= sum;
    }
    const double* chamber = Mix(e, u);
    const std::int64_t t = t_[e];
    if (rewards)
      rewards[e] = static_cast<float>(-DepositDeltaE76(km_, chamber, seq_[e].lab + t * 3));
    if (commands) std::copy(u, u + n, commands + static_cast<std::size_t>(e) * n);
    if (deposited) std::copy(chamber, chamber + n, deposited + static_cast<std::size_t>(e) * n);
    t_[e] = t + 1;
    if (!done(e)) Observe(e);
  }
}

void BatchEnv::PredictedChamber(int slot, double* m) const {
  const int n = n_;
  const double* s = state_.data() + static_cast<std::size_t>(slot) * state_size_;
  const double xi = nozzle_[slot].xi;
  std::copy(s, s + n, m);
  for (int r = 1; r <= nozzle_[slot].delay; ++r)
    nozzle_kernel::MixInPlace(m, s + r * n, n, 1.0 - xi, xi);
}

void BatchEnv::DelayInputs(int slot) {
  const int n = n_;
  const Sequence& q = seq_[slot];
  const double xi = nozzle_[slot].xi, keep = 1.0 - xi;
  const std::int64_t s = t_[slot] + nozzle_[slot].delay;  // the pixel u_t first reaches
  double* d = base_.data() + static_cast<std::size_t>(slot) * n;
  if (s >= q.length) {  // reaches none: the last inverse, as the delay controller issues
    PredictedChamber(slot, predicted_.data() + static_cast<std::size_t>(slot) * n);
    std::copy_n(q.inverse + (q.length - 1) * n, n, d);
    gate_[slot] = 0.0;
    return;
  }
  double* p = predicted_.data() + static_cast<std::size_t>(slot) * n;
  PredictedChamber(slot, p);
  DelayStep(km_, p, q.inverse + s * n, q.lab + s * 3, n, xi, 1.0, d);
  // The most negative deadbeat entry over the window, the chamber tracking the targets.
  double worst = 0.0;
  const std::int64_t last = std::min<std::int64_t>(q.length, s + window_);
  for (std::int64_t k = s; k < last; ++k) {
    const double* w = q.inverse + k * n;
    const double* before = k == s ? p : q.inverse + (k - 1) * n;
    for (int i = 0; i < n; ++i)
      worst = std::max(worst, -nozzle_kernel::Deadbeat(keep, before[i], xi, w[i]));
  }
  constexpr double kRounding = 1e-12;  // as the delay rule's feasibility test
  gate_[slot] = worst <= kRounding ? 0.0 : std::min(1.0, worst / kGateScale);
}

void BatchEnv::Observe(int slot) {
  const int n = n_;
  const Sequence& q = seq_[slot];
  const std::int64_t t = t_[slot];
  float* w = window_buf_.data() + static_cast<std::size_t>(slot) * window_size();
  const std::int64_t first = t + offset_ + (spec_.nozzle_inputs ? nozzle_[slot].delay : 0);
  for (int j = 0; j < window_; ++j) {
    const std::int64_t p = first + j;
    const bool inside = p < q.length;
    for (int c = 0; c < 3; ++c) w[c * window_ + j] = inside ? q.lab[p * 3 + c] / kLabScale : 0.0f;
    if (spec_.observe_inverse)
      for (int i = 0; i < n; ++i)
        w[(3 + i) * window_ + j] = inside ? static_cast<float>(q.inverse[p * n + i]) : 0.0f;
  }
  if (spec_.nozzle_inputs) {
    DelayInputs(slot);
    float* x = extra_buf_.data() + static_cast<std::size_t>(slot) * extra_;
    const double* m = predicted_.data() + static_cast<std::size_t>(slot) * n;  // DelayInputs'
    const double* d = delay_command(slot);
    for (int i = 0; i < n; ++i) x[i] = static_cast<float>(m[i]);
    for (int i = 0; i < n; ++i) x[n + i] = static_cast<float>(d[i]);
    x[2 * n] = static_cast<float>(gate_[slot]);
    x[2 * n + 1] = static_cast<float>(nozzle_[slot].xi);
    x[2 * n + 2] = static_cast<float>(nozzle_[slot].delay) / kDelayInputScale;
  } else if (extra_ > 0) {
    const double* s = state_.data() + static_cast<std::size_t>(slot) * state_size_;
    float* x = extra_buf_.data() + static_cast<std::size_t>(slot) * extra_;
    for (int k = 0; k < state_size_; ++k) x[k] = static_cast<float>(s[k]);
    double m[kMaxMaterials];
    PredictedChamber(slot, m);
    for (int i = 0; i < n; ++i) x[state_size_ + i] = static_cast<float>(m[i]);
  }
}

}  // namespace fusedep::learn
