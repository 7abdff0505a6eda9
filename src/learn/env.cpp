// The batched printing environment: action -> command, delayed mixing, reward, observation.
#include "learn/env.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <cstring>

#include "color/delta_e.h"
#include "color/gamut.h"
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
  if (spec.nozzle_state && spec.delay != nozzle.delay)
    throw Error(fmt::format("policy was built for nozzle delay {}, the printer has delay {}",
                            spec.delay, nozzle.delay));
  if (slots < 1) throw Error("environment needs at least one slot");
  if (spec.window < 1) throw Error("observation window must be at least 1");
  delay_ = nozzle.delay;
  window_ = spec.window;
  offset_ = spec.window_offset;
  channels_ = spec.WindowChannels();
  extra_ = spec.nozzle_state ? (delay_ + 2) * n_ : 0;
  state_size_ = (1 + delay_) * n_;
  xi_ = nozzle.xi;
  keep_ = 1.0 - nozzle.xi;
  default_ = ResolvedDefaultMixture(nozzle, n_);
  seq_.assign(slots, Sequence{});
  t_.assign(slots, 0);
  end_.assign(slots, 0);
  state_.assign(static_cast<std::size_t>(slots) * state_size_, 0.0);
  window_buf_.assign(static_cast<std::size_t>(slots) * window_size(), 0.0f);
  extra_buf_.assign(static_cast<std::size_t>(slots) * std::max(extra_, 1), 0.0f);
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
    for (int r = 0; r <= delay_; ++r) std::copy(default_.begin(), default_.end(), s + r * n_);
  }
  if (!done(slot)) Observe(slot);
}

void BatchEnv::Command(int slot, const float* a, double* u) const {
  const int n = n_;
  // Logits: the action itself, or (log-space residual) the log of the shift rule's command
  // plus the action.
  double z[kMaxMaterials];
  const Sequence& q = seq_[slot];
  // The shift rule's command: the inverse of the pixel u_t first reaches.
  const double* base = q.inverse + std::min(t_[slot] + delay_, q.length - 1) * n;
  if (spec_.action == ActionMode::kResidual) {
    for (int i = 0; i < n; ++i) u[i] = base[i] + static_cast<double>(a[i]);
    ProjectToSimplex(u, n);
    return;
  }
  for (int i = 0; i < n; ++i)
    z[i] = static_cast<double>(a[i]) +
           (spec_.action == ActionMode::kResidualLog ? std::log(base[i] + kResidualLogEps) : 0.0);
  double mx = z[0];
  for (int i = 1; i < n; ++i) mx = std::max(mx, z[i]);
  double sum = 0;
  for (int i = 0; i < n; ++i) {
    u[i] = std::exp(z[i] - mx);
    sum += u[i];
  }
  for (int i = 0; i < n; ++i) u[i] /= sum;
}

const double* BatchEnv::Mix(int slot, const double* u) {
  const int n = n_;
  double* s = state_.data() + static_cast<std::size_t>(slot) * state_size_;
  double* chamber = s;
  // The command mixed in now: the oldest pending one, or u itself without delay (the
  // arithmetic of NozzleState::Step).
  const double* src = delay_ > 0 ? s + n : u;
  nozzle_kernel::MixInPlace(chamber, src, n, keep_, xi_);
  if (delay_ > 0) {
    std::memmove(s + n, s + 2 * n, sizeof(double) * static_cast<std::size_t>((delay_ - 1) * n));
    std::copy(u, u + n, s + static_cast<std::size_t>(delay_) * n);
  }
  return chamber;
}

void BatchEnv::Advance(int slot, const double* u) {
  Mix(slot, u);
  ++t_[slot];
  if (!done(slot)) Observe(slot);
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
  std::copy(s, s + n, m);
  for (int r = 1; r <= delay_; ++r) nozzle_kernel::MixInPlace(m, s + r * n, n, keep_, xi_);
}

void BatchEnv::Observe(int slot) {
  const int n = n_;
  const Sequence& q = seq_[slot];
  const std::int64_t t = t_[slot];
  float* w = window_buf_.data() + static_cast<std::size_t>(slot) * window_size();
  for (int j = 0; j < window_; ++j) {
    const std::int64_t p = t + offset_ + j;
    const bool inside = p < q.length;
    for (int c = 0; c < 3; ++c) w[c * window_ + j] = inside ? q.lab[p * 3 + c] / kLabScale : 0.0f;
    if (spec_.observe_inverse)
      for (int i = 0; i < n; ++i)
        w[(3 + i) * window_ + j] = inside ? static_cast<float>(q.inverse[p * n + i]) : 0.0f;
  }
  if (extra_ > 0) {
    const double* s = state_.data() + static_cast<std::size_t>(slot) * state_size_;
    float* x = extra_buf_.data() + static_cast<std::size_t>(slot) * extra_;
    for (int k = 0; k < state_size_; ++k) x[k] = static_cast<float>(s[k]);
    double m[kMaxMaterials];
    PredictedChamber(slot, m);
    for (int i = 0; i < n; ++i) x[state_size_ + i] = static_cast<float>(m[i]);
  }
}

}  // namespace fusedep::learn
