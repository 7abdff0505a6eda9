// The shield (shield.h): chunk-by-chunk model checks of a proposed plan against the delay rule.
#include "learn/shield.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <vector>

#include "color/color_space.h"
#include "color/delta_e.h"
#include "learn/env.h"
#include "learn/policy.h"
#include "util/error.h"

namespace fusedep::learn {
namespace {

// An environment spec that observes next to nothing: the shield only mixes and scores.
ObservationSpec PlainSpec(int materials, int delay) {
  ObservationSpec spec;
  spec.materials = materials;
  spec.window = 1;
  spec.nozzle_state = false;
  spec.observe_inverse = false;
  spec.delay = delay;
  return spec;
}

Sequence SequenceOf(const Job& job) {
  return {job.target_lab.data(), job.inverse.w.data(), job.steps()};
}

// SSIM's sensitivity to an error at each step, per sRGB channel c (eval/metrics.h computes SSIM
// on sRGB in [0, 1]): 1 / (2 mu_c^2 + C1) + 1 / (2 s_c^2 + C2), mu_c and s_c^2 the local mean and
// variance of the target along the path (SSIM's Gaussian window, sigma 1.5 over 11 steps), C1 and
// C2 SSIM's constants. For small errors these are the weights of a squared error in SSIM's
// luminance and structure terms: an error where the image is flat or dark costs SSIM more than
// the same error on a bright edge.
struct StructureWeights {
  std::vector<double> target;  // T x 3 sRGB
  std::vector<double> weight;  // T x 3
};

color::Vec3<double> DisplaySrgb(const color::Vec3<double>& lab) {
  color::Vec3<double> rgb = color::LabToSrgb(lab);
  for (double& c : rgb) c = std::clamp(c, 0.0, 1.0);
  return rgb;
}

StructureWeights MakeStructureWeights(const Job& job) {
  constexpr int kHalf = 5;
  constexpr double kSigma = 1.5, kC1 = 0.01 * 0.01, kC2 = 0.03 * 0.03;
  const std::int64_t steps = job.steps();
  StructureWeights out;
  out.target.resize(static_cast<std::size_t>(steps) * 3);
  out.weight.resize(static_cast<std::size_t>(steps) * 3);
  for (std::int64_t t = 0; t < steps; ++t) {
    const float* lab = job.target_lab.data() + t * 3;
    const color::Vec3<double> rgb = DisplaySrgb({lab[0], lab[1], lab[2]});
    std::copy(rgb.begin(), rgb.end(), out.target.begin() + t * 3);
  }
  for (std::int64_t t = 0; t < steps; ++t) {
    double wsum = 0.0, mean[3] = {}, second[3] = {};
    for (std::int64_t k = std::max<std::int64_t>(0, t - kHalf);
         k <= std::min(steps - 1, t + kHalf); ++k) {
      const double d = static_cast<double>(k - t);
      const double g = std::exp(-d * d / (2.0 * kSigma * kSigma));
      wsum += g;
      for (int c = 0; c < 3; ++c) {
        const double x = out.target[static_cast<std::size_t>(k * 3 + c)];
        mean[c] += g * x;
        second[c] += g * x * x;
      }
    }
    for (int c = 0; c < 3; ++c) {
      const double mu = mean[c] / wsum;
      const double variance = std::max(0.0, second[c] / wsum - mu * mu);
      out.weight[static_cast<std::size_t>(t * 3 + c)] =
          1.0 / (2.0 * mu * mu + kC1) + 1.0 / (2.0 * variance + kC2);
    }
  }
  return out;
}

// A candidate's colour error, summed three ways.
struct Cost {
  double sum = 0.0;         // sum w e (mean DeltaE76)
  double squared = 0.0;     // sum w e^2 (PSNR)
  double structural = 0.0;  // sum w (SSIM-weighted squared sRGB error)
  bool NoWorseThan(const Cost& o) const {
    return sum <= o.sum && squared <= o.squared && structural <= o.structural;
  }
};

struct Scorer {
  const Job& job;
  StructureWeights structure;
  void Add(Cost& cost, std::int64_t t, const double* deposit) const {
    const auto i = static_cast<std::size_t>(t);
    const double w = job.weight[i];
    if (w == 0.0) return;
    const color::Vec3<double> lab = job.km->Lab(deposit);
    const float* target = job.target_lab.data() + t * 3;
    const double e = color::DeltaE76(lab, color::Vec3<double>{target[0], target[1], target[2]});
    cost.sum += w * e;
    cost.squared += w * e * e;
    const color::Vec3<double> rgb = DisplaySrgb(lab);
    double s = 0.0;
    for (int c = 0; c < 3; ++c) {
      const double d = rgb[c] - structure.target[i * 3 + c];
      s += d * d * structure.weight[i * 3 + c];
    }
    cost.structural += w * s;
  }
  // Steps `env` with the delay rule's commands up to `end`, adding the errors.
  void RunDelay(BatchEnv& env, std::int64_t end, Cost& cost) const {
    double u[kMaxMaterials];
    while (env.step(0) < end) {
      const std::int64_t t = env.step(0);
      env.DelayCommand(0, u);
      Add(cost, t, env.Advance(0, u));
    }
  }
};

void CopyState(const BatchEnv& env, std::vector<double>& into) {
  const auto s = env.state(0);
  into.assign(s.begin(), s.end());
}

// The policy as a proposal (ShieldPolicy).
class PolicyProposal : public Proposal {
 public:
  PolicyProposal(const Job& job, const Policy& policy, const Mixtures& learned,
                 std::int64_t chunk)
      : learned_(learned),
        chunk_(chunk),
        seq_(SequenceOf(job)),
        stepper_(policy, *job.km, job.nozzle),
        shadow_(policy.info().observation, *job.km, job.nozzle, 1) {
    const ObservationSpec& spec = policy.info().observation;
    const bool gated = spec.action == ActionMode::kDelayResidual && spec.nozzle_inputs;
    // The policy's own trajectory: its state at every chunk's start, and where its gate was
    // closed (its command then is exactly the delay rule's).
    // A policy with nozzle inputs keeps room for its largest delay in its state; the shield's
    // states hold the nozzle's own (chamber, then n pending commands): the same values, and
    // those the policy's environment never reads past.
    const std::int64_t steps = seq_.length;
    state_size_ = (1 + job.nozzle.delay) * job.materials();
    padded_.assign(static_cast<std::size_t>(shadow_.state_size()), 0.0);
    own_.resize(static_cast<std::size_t>((steps + chunk - 1) / chunk) * state_size_);
    closed_.assign(static_cast<std::size_t>(steps), 0);
    shadow_.Start(0, seq_, 0, steps);
    for (std::int64_t t = 0; t < steps; ++t) {
      if (t % chunk == 0) {
        const auto s = shadow_.state(0);
        std::copy_n(s.begin(), state_size_, own_.begin() + (t / chunk) * state_size_);
      }
      closed_[static_cast<std::size_t>(t)] = gated && shadow_.gate(0) == 0.0 ? 1 : 0;
      shadow_.Advance(0, learned_.row(static_cast<std::size_t>(t)).data());
    }
    gated_ = gated;
  }

  void Start(std::int64_t t, std::int64_t end, std::span<const double> state) override {
    if (t % chunk_ != 0 || static_cast<int>(state.size()) != state_size_)
      throw Error("policy proposal: restarted off a chunk boundary or with a foreign state");
    t_ = t;
    const double* own = own_.data() + (t / chunk_) * state_size_;
    replay_ = std::memcmp(state.data(), own, sizeof(double) * state.size()) == 0;
    if (replay_) return;
    std::copy(state.begin(), state.end(), padded_.begin());
    stepper_.env().Start(0, seq_, t, end, padded_.data());
    std::copy_n(own, state_size_, padded_.begin());
    shadow_.Start(0, seq_, t, end, padded_.data());
  }

  bool Next(double* u) override {
    const std::int64_t t = t_++;
    const auto row = static_cast<std::size_t>(t);
    if (!replay_ && std::memcmp(stepper_.env().state(0).data(), shadow_.state(0).data(),
                                sizeof(double) * state_size_) == 0)
      replay_ = true;  // met its own trajectory: the rest is the first run's
    const int n = learned_.materials;
    if (replay_) {
      std::copy_n(learned_.row(row).begin(), n, u);
      return closed_[row] != 0;
    }
    const bool closed = gated_ && stepper_.env().gate(0) == 0.0;
    stepper_.Step(u);
    shadow_.Advance(0, learned_.row(row).data());
    ++rerun_steps_;
    return closed;
  }

  std::int64_t rerun_steps() const { return rerun_steps_; }

 private:
  const Mixtures& learned_;
  std::int64_t chunk_;
  Sequence seq_;
  PolicyStepper stepper_;
  BatchEnv shadow_;  // the policy's own trajectory, replayed
  int state_size_ = 0;
  bool gated_ = false;
  std::vector<double> own_;  // the policy's state at each chunk's start (shield layout)
  std::vector<double> padded_;
  std::vector<unsigned char> closed_;
  std::int64_t t_ = 0;
  bool replay_ = true;
  std::int64_t rerun_steps_ = 0;
};

}  // namespace

Mixtures Shield(const Job& job, Proposal& proposal, const ShieldOptions& options,
                ShieldStats* stats) {
  Validate(job);
  if (options.chunk < 1)
    throw Error(fmt::format("shield: chunk must be at least 1 step, got {}", options.chunk));
  if (options.lookahead < -1)
    throw Error(fmt::format("shield: lookahead must be >= 0 (or -1, automatic), got {}",
                            options.lookahead));
  const int n = job.materials();
  const std::int64_t steps = job.steps();
  const std::int64_t chunk = options.chunk;
  const std::int64_t lookahead =
      options.lookahead >= 0 ? options.lookahead : 2 * std::int64_t{job.nozzle.delay} + 16;
  Mixtures out(static_cast<std::size_t>(steps), n);
  ShieldStats local;
  const Sequence seq = SequenceOf(job);
  const Scorer score{job, MakeStructureWeights(job)};
  const ObservationSpec spec = PlainSpec(n, job.nozzle.delay);
  BatchEnv cand(spec, *job.km, job.nozzle, 1), base(spec, *job.km, job.nozzle, 1);
  std::vector<double> state, cand_end, base_end;
  if (steps > 0) {
    base.Start(0, seq, 0, steps);
    CopyState(base, state);  // the reset state
  }
  std::vector<double> cand_u(static_cast<std::size_t>(chunk) * n);
  std::vector<double> base_u(static_cast<std::size_t>(chunk) * n);
  for (std::int64_t a = 0; a < steps; a += chunk) {
    const std::int64_t b = std::min(steps, a + chunk);
    const std::int64_t e = std::min(steps, b + lookahead);
    ++local.chunks;
    auto commit = [&](const std::vector<double>& u, const std::vector<double>& end_state) {
      std::copy_n(u.begin(), (b - a) * n, out.w.begin() + a * n);
      state = end_state;
    };
    proposal.Start(a, b, state);
    cand.Start(0, seq, a, e, state.data());
    bool same = true;
    Cost proposed;
    for (std::int64_t t = a; t < b; ++t) {
      double* u = cand_u.data() + (t - a) * n;
      same = proposal.Next(u) && same;
      score.Add(proposed, t, cand.Advance(0, u));
    }
    CopyState(cand, cand_end);
    if (same) {  // the delay rule's own commands: nothing to compare
      ++local.kept;
      ++local.identical;
      commit(cand_u, cand_end);
      continue;
    }
    score.RunDelay(cand, e, proposed);
    base.Start(0, seq, a, e, state.data());
    Cost rule;
    for (std::int64_t t = a; t < b; ++t) {
      double* u = base_u.data() + (t - a) * n;
      base.DelayCommand(0, u);
      score.Add(rule, t, base.Advance(0, u));
    }
    CopyState(base, base_end);
    score.RunDelay(base, e, rule);
    if (proposed.NoWorseThan(rule)) {
      ++local.kept;
      commit(cand_u, cand_end);
    } else {
      ++local.replaced;
      commit(base_u, base_end);
    }
  }
  if (stats) *stats = local;
  return out;
}

Mixtures ShieldPolicy(const Job& job, const Policy& policy, const Mixtures& learned,
                      const ShieldOptions& options, ShieldStats* stats) {
  Validate(job);
  if (learned.rows() != static_cast<std::size_t>(job.steps()) ||
      learned.materials != job.materials())
    throw Error(fmt::format("shield: the policy's plan has {} x {} commands, the job {} x {}",
                            learned.rows(), learned.materials, job.steps(), job.materials()));
  if (options.chunk < 1)
    throw Error(fmt::format("shield: chunk must be at least 1 step, got {}", options.chunk));
  PolicyProposal proposal(job, policy, learned, options.chunk);
  Mixtures out = Shield(job, proposal, options, stats);
  if (stats) stats->rerun_steps = proposal.rerun_steps();
  return out;
}

}  // namespace fusedep::learn
