// The shield (shield.h): chunk-by-chunk model checks of a proposed plan against the delay rule.
#include "learn/shield.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <exception>
#include <thread>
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

// SSIM along the path, to first order. eval/metrics.h computes SSIM per sRGB channel in [0, 1];
// for a small error d (print minus target) the loss 1 - SSIM of a window is about
//   m^2 / (2 mu^2 + C1) + v / (2 s^2 + C2),
// m and v the window's mean and variance of d (luminance and structure terms), mu and s^2 the
// target's local mean and variance, C1 and C2 SSIM's constants. Here the windows are SSIM's
// Gaussian (sigma 1.5, 11 taps) along the path: a bias on a flat or dark stretch costs more than
// the same error on a bright edge, and an error that changes within a window costs the
// structure term.
constexpr int kHalf = 5;

struct StructureWeights {
  std::vector<double> target;     // T x 3 sRGB
  std::vector<double> luminance;  // T x 3: 1 / (2 mu^2 + C1)
  std::vector<double> structure;  // T x 3: 1 / (2 s^2 + C2)
  std::vector<double> norm;       // T: 1 / the window's weight inside the path
  double gauss[2 * kHalf + 1] = {};
};

color::Vec3<double> DisplaySrgb(const color::Vec3<double>& lab) {
  color::Vec3<double> rgb = color::LabToSrgb(lab);
  for (double& c : rgb) c = std::clamp(c, 0.0, 1.0);
  return rgb;
}

StructureWeights MakeStructureWeights(const Job& job, int threads) {
  constexpr double kSigma = 1.5, kC1 = 0.01 * 0.01, kC2 = 0.03 * 0.03;
  const std::int64_t steps = job.steps();
  StructureWeights out;
  const auto cells = static_cast<std::size_t>(steps) * 3;
  out.target.resize(cells);
  out.luminance.resize(cells);
  out.structure.resize(cells);
  out.norm.resize(static_cast<std::size_t>(steps));
#pragma omp parallel for num_threads(threads) schedule(static)
  for (std::int64_t t = 0; t < steps; ++t) {
    const float* lab = job.target_lab.data() + t * 3;
    const color::Vec3<double> rgb = DisplaySrgb({lab[0], lab[1], lab[2]});
    std::copy(rgb.begin(), rgb.end(), out.target.begin() + t * 3);
  }
  for (int d = -kHalf; d <= kHalf; ++d)
    out.gauss[d + kHalf] = std::exp(-d * d / (2 * kSigma * kSigma));
#pragma omp parallel for num_threads(threads) schedule(static)
  for (std::int64_t t = 0; t < steps; ++t) {
    double wsum = 0.0, mean[3] = {}, second[3] = {};
    for (std::int64_t k = std::max<std::int64_t>(0, t - kHalf); k <= std::min(steps - 1, t + kHalf);
         ++k) {
      const double g = out.gauss[k - t + kHalf];
      wsum += g;
      for (int c = 0; c < 3; ++c) {
        const double x = out.target[static_cast<std::size_t>(k * 3 + c)];
        mean[c] += g * x;
        second[c] += g * x * x;
      }
    }
    out.norm[static_cast<std::size_t>(t)] = 1.0 / wsum;
    for (int c = 0; c < 3; ++c) {
      const double mu = mean[c] / wsum;
      const double variance = std::max(0.0, second[c] / wsum - mu * mu);
      const auto i = static_cast<std::size_t>(t * 3 + c);
      out.luminance[i] = 1.0 / (2.0 * mu * mu + kC1);
      out.structure[i] = 1.0 / (2.0 * variance + kC2);
    }
  }
  return out;
}

// A candidate's colour error over steps [begin, begin + errors / 3), summed five ways.
struct Cost {
  std::int64_t begin = 0;
  double sum = 0.0;            // sum w e (mean DeltaE76)
  double squared = 0.0;        // sum w e^2
  double rgb = 0.0;            // sum w |sRGB error|^2 (PSNR's squared error)
  double sensitive = 0.0;      // the same, each channel weighted by both SSIM terms' weights
  double structural = 0.0;     // the first-order SSIM loss along the path (Scorer::Finish)
  std::vector<double> errors;  // the signed sRGB error of each step, times w
  void Reset(std::int64_t at) {
    begin = at;
    sum = squared = rgb = sensitive = structural = 0.0;
    errors.clear();
  }
  // The sums that grow step by step (all but the structural one).
  bool RunningNoWorseThan(const Cost& o) const {
    return sum <= o.sum && squared <= o.squared && rgb <= o.rgb && sensitive <= o.sensitive;
  }
  bool NoWorseThan(const Cost& o) const {
    return RunningNoWorseThan(o) && structural <= o.structural;
  }
};

struct Scorer {
  const Job& job;
  StructureWeights ssim;
  void Add(Cost& cost, std::int64_t t, const double* deposit) const {
    const auto i = static_cast<std::size_t>(t);
    const double w = job.weight[i];
    const color::Vec3<double> lab = job.km->Lab(deposit);
    const float* target = job.target_lab.data() + t * 3;
    const double e = color::DeltaE76(lab, color::Vec3<double>{target[0], target[1], target[2]});
    cost.sum += w * e;
    cost.squared += w * e * e;
    const color::Vec3<double> rgb = DisplaySrgb(lab);
    for (int c = 0; c < 3; ++c) {
      const double d = rgb[c] - ssim.target[i * 3 + c];
      cost.rgb += w * d * d;
      cost.sensitive += w * d * d * (ssim.luminance[i * 3 + c] + ssim.structure[i * 3 + c]);
      cost.errors.push_back(w * d);
    }
  }
  // The structural sum of `cost`'s errors, every step outside them counted as no error (the
  // same for both candidates of a chunk).
  void Finish(Cost& cost) const {
    const auto count = static_cast<std::int64_t>(cost.errors.size() / 3);
    double total = 0.0;
    for (std::int64_t j = 0; j < count; ++j) {
      const auto i = static_cast<std::size_t>(cost.begin + j);
      for (int c = 0; c < 3; ++c) {
        double m = 0.0, q = 0.0;
        for (std::int64_t k = std::max<std::int64_t>(0, j - kHalf);
             k <= std::min(count - 1, j + kHalf); ++k) {
          const double g = ssim.gauss[k - j + kHalf];
          const double d = cost.errors[static_cast<std::size_t>(k * 3 + c)];
          m += g * d;
          q += g * d * d;
        }
        m *= ssim.norm[i];
        q *= ssim.norm[i];
        total += m * m * ssim.luminance[i * 3 + c] +
                 std::max(0.0, q - m * m) * ssim.structure[i * 3 + c];
      }
    }
    cost.structural = total;
  }
  // Steps `env` with the delay rule's commands up to `end`, adding the errors. With `bound`,
  // stops and returns false as soon as a running sum exceeds the bound's.
  bool RunDelay(BatchEnv& env, std::int64_t end, Cost& cost, const Cost* bound = nullptr) const {
    double u[kMaxMaterials];
    while (env.step(0) < end) {
      const std::int64_t t = env.step(0);
      env.DelayCommand(0, u);
      Add(cost, t, env.Advance(0, u));
      if (bound && !cost.RunningNoWorseThan(*bound)) return false;
    }
    return true;
  }
};

void CopyState(const BatchEnv& env, std::vector<double>& into) {
  const auto s = env.state(0);
  into.assign(s.begin(), s.end());
}

// The policy's own trajectory, shared by the proposals of every thread: its state at each
// chunk's start (the shield's layout: chamber, then the nozzle's n pending commands) and its
// trace.
struct PolicyTrajectory {
  const Mixtures& learned;
  const PolicyTrace& trace;
  std::int64_t chunk;
  int state_size;
  std::vector<double> starts;
};

// The policy as a proposal (ShieldPolicy): on the policy's own trajectory, its plan; from any
// other state, its actions of the first run at the same steps applied to the delay rule's command
// for the state reached (the delay_residual action corrects delay's command by a factor).
class PolicyProposal : public Proposal {
 public:
  PolicyProposal(const Job& job, const Policy& policy, const PolicyTrajectory& own)
      : own_(own),
        seq_(SequenceOf(job)),
        rerun_(policy.info().observation, *job.km, job.nozzle, 1),
        shadow_(PlainSpec(job.materials(), job.nozzle.delay), *job.km, job.nozzle, 1) {
    rerun_.SetMeanCommand(policy.Sigma());
    // A policy with nozzle inputs keeps room for its largest delay in its state; the values past
    // the nozzle's own n pending commands are never read.
    padded_.assign(static_cast<std::size_t>(rerun_.state_size()), 0.0);
  }

  void Start(std::int64_t t, std::int64_t end, std::span<const double> state) override {
    if (t % own_.chunk != 0 || static_cast<int>(state.size()) != own_.state_size)
      throw Error("policy proposal: restarted off a chunk boundary or with a foreign state");
    t_ = t;
    const double* own = own_.starts.data() + (t / own_.chunk) * own_.state_size;
    replay_ = std::memcmp(state.data(), own, sizeof(double) * state.size()) == 0;
    if (replay_) return;
    std::copy(state.begin(), state.end(), padded_.begin());
    rerun_.Start(0, seq_, t, end, padded_.data());
    shadow_.Start(0, seq_, t, end, own);
  }

  bool Next(double* u) override {
    const std::int64_t t = t_++;
    const auto row = static_cast<std::size_t>(t);
    const int n = own_.learned.materials;
    if (!replay_ && std::memcmp(rerun_.state(0).data(), shadow_.state(0).data(),
                                sizeof(double) * own_.state_size) == 0)
      replay_ = true;  // met its own trajectory: the rest is the first run's
    if (replay_) {
      std::copy_n(own_.learned.row(row).begin(), n, u);
      return own_.trace.delay[row] != 0;
    }
    const bool delay = rerun_.CommandIsDelays(0);
    rerun_.Step(own_.trace.actions.data() + row * n, u, nullptr, nullptr);
    shadow_.Advance(0, own_.learned.row(row).data());
    return delay;
  }

 private:
  const PolicyTrajectory& own_;
  Sequence seq_;
  BatchEnv rerun_;   // the corrections applied from a state of the shield's
  BatchEnv shadow_;  // the policy's own trajectory, replayed (mixing only)
  std::vector<double> padded_;
  std::int64_t t_ = 0;
  bool replay_ = true;
};

enum class Decision : unsigned char { kIdentical, kKept, kReplaced };

// Shields one chunk at a time with one proposal and its own environments.
class ChunkRunner {
 public:
  ChunkRunner(const Job& job, const Scorer& score, Proposal& proposal, std::int64_t chunk,
              std::int64_t lookahead)
      : job_(job),
        score_(score),
        proposal_(proposal),
        seq_(SequenceOf(job)),
        cand_(PlainSpec(job.materials(), job.nozzle.delay), *job.km, job.nozzle, 1),
        base_(PlainSpec(job.materials(), job.nozzle.delay), *job.km, job.nozzle, 1),
        chunk_(chunk),
        lookahead_(lookahead),
        cand_u_(static_cast<std::size_t>(chunk) * job.materials()),
        base_u_(static_cast<std::size_t>(chunk) * job.materials()) {}

  // Chunk k from `state` (left at the chunk's end state); its commands go into `out` when it is
  // not null.
  Decision Run(std::int64_t k, std::vector<double>& state, Mixtures* out) {
    const int n = job_.materials();
    const std::int64_t steps = job_.steps();
    const std::int64_t a = k * chunk_, b = std::min(steps, a + chunk_);
    const std::int64_t e = std::min(steps, b + lookahead_);
    auto commit = [&](const std::vector<double>& u, const std::vector<double>& end_state) {
      if (out) std::copy_n(u.begin(), (b - a) * n, out->w.begin() + a * n);
      state = end_state;
    };
    proposal_.Start(a, b, state);
    cand_.Start(0, seq_, a, e, state.data());
    bool same = true;
    Cost& proposed = proposed_;
    proposed.Reset(a);
    for (std::int64_t t = a; t < b; ++t) {
      double* u = cand_u_.data() + (t - a) * n;
      same = proposal_.Next(u) && same;
      score_.Add(proposed, t, cand_.Advance(0, u));
    }
    CopyState(cand_, cand_end_);
    if (same) {  // the delay rule's own commands: nothing to compare
      commit(cand_u_, cand_end_);
      return Decision::kIdentical;
    }
    // Delay's candidate, then the proposal's continuation, given up as soon as one of its running
    // sums (each only grows) exceeds delay's.
    base_.Start(0, seq_, a, e, state.data());
    Cost& rule = rule_;
    rule.Reset(a);
    for (std::int64_t t = a; t < b; ++t) {
      double* u = base_u_.data() + (t - a) * n;
      base_.DelayCommand(0, u);
      score_.Add(rule, t, base_.Advance(0, u));
    }
    CopyState(base_, base_end_);
    score_.RunDelay(base_, e, rule);
    if (proposed.RunningNoWorseThan(rule) && score_.RunDelay(cand_, e, proposed, &rule)) {
      score_.Finish(proposed);
      score_.Finish(rule);
      if (proposed.NoWorseThan(rule)) {
        commit(cand_u_, cand_end_);
        return Decision::kKept;
      }
    }
    commit(base_u_, base_end_);
    return Decision::kReplaced;
  }

 private:
  const Job& job_;
  const Scorer& score_;
  Proposal& proposal_;
  Sequence seq_;
  BatchEnv cand_, base_;
  std::int64_t chunk_, lookahead_;
  std::vector<double> cand_u_, base_u_, cand_end_, base_end_;
  Cost proposed_, rule_;
};

void CheckOptions(const ShieldOptions& options) {
  if (options.chunk < 1)
    throw Error(fmt::format("shield: chunk must be at least 1 step, got {}", options.chunk));
  if (options.lookahead < -1)
    throw Error(fmt::format("shield: lookahead must be >= 0 (or -1, automatic), got {}",
                            options.lookahead));
  if (options.threads < 0 || options.warmup < 0)
    throw Error(fmt::format("shield: threads and warmup must be >= 0, got {} and {}",
                            options.threads, options.warmup));
}

}  // namespace

Mixtures Shield(const Job& job, const ProposalFactory& make, const ShieldOptions& options,
                ShieldStats* stats) {
  Validate(job);
  CheckOptions(options);
  const int n = job.materials();
  const std::int64_t steps = job.steps();
  const std::int64_t chunk = options.chunk;
  const std::int64_t lookahead =
      options.lookahead >= 0 ? options.lookahead : 2 * std::int64_t{job.nozzle.delay} + 16;
  Mixtures out(static_cast<std::size_t>(steps), n);
  ShieldStats local;
  const std::int64_t chunks = (steps + chunk - 1) / chunk;
  if (chunks == 0) {
    if (stats) *stats = local;
    return out;
  }
  const int threads = options.threads > 0
                          ? options.threads
                          : static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  const Scorer score{job, MakeStructureWeights(job, threads)};
  std::vector<double> reset;
  {
    BatchEnv env(PlainSpec(n, job.nozzle.delay), *job.km, job.nozzle, 1);
    env.Start(0, SequenceOf(job), 0, steps);
    CopyState(env, reset);
  }
  const auto state_size = static_cast<std::int64_t>(reset.size());
  const int parts = static_cast<int>(std::min<std::int64_t>(threads, chunks));
  auto part_begin = [&](int p) { return chunks * p / parts; };
  std::vector<Decision> decisions(static_cast<std::size_t>(chunks));
  std::vector<double> starts(static_cast<std::size_t>(chunks * state_size));
  std::vector<std::vector<double>> ends(static_cast<std::size_t>(parts));
  std::exception_ptr failure;
#pragma omp parallel for num_threads(parts) schedule(static, 1)
  for (int p = 0; p < parts; ++p) {
    try {
      const std::unique_ptr<Proposal> proposal = make();
      ChunkRunner runner(job, score, *proposal, chunk, lookahead);
      std::vector<double> state = reset;
      const std::int64_t k0 = part_begin(p), k1 = part_begin(p + 1);
      for (std::int64_t k = std::max<std::int64_t>(0, k0 - options.warmup); k < k0; ++k)
        runner.Run(k, state, nullptr);
      for (std::int64_t k = k0; k < k1; ++k) {
        std::copy(state.begin(), state.end(), starts.begin() + k * state_size);
        decisions[static_cast<std::size_t>(k)] = runner.Run(k, state, &out);
      }
      ends[static_cast<std::size_t>(p)] = std::move(state);
    } catch (...) {
#pragma omp critical(fusedep_shield_failure)
      failure = std::current_exception();
    }
  }
  if (failure) std::rethrow_exception(failure);
  // Repair, in path order, from the true end state of the part before.
  if (parts > 1) {
    const std::unique_ptr<Proposal> proposal = make();
    ChunkRunner runner(job, score, *proposal, chunk, lookahead);
    std::vector<double> truth = ends[0];
    for (int p = 1; p < parts; ++p) {
      std::int64_t k = part_begin(p);
      const std::int64_t k1 = part_begin(p + 1);
      while (k < k1 && std::memcmp(truth.data(), starts.data() + k * state_size,
                                   sizeof(double) * state_size) != 0) {
        decisions[static_cast<std::size_t>(k)] = runner.Run(k, truth, &out);
        ++local.rerun_chunks;
        ++k;
      }
      if (k < k1) truth = ends[static_cast<std::size_t>(p)];
    }
  }
  local.chunks = chunks;
  for (const Decision d : decisions) {
    local.kept += d != Decision::kReplaced ? 1 : 0;
    local.identical += d == Decision::kIdentical ? 1 : 0;
    local.replaced += d == Decision::kReplaced ? 1 : 0;
  }
  if (stats) *stats = local;
  return out;
}

Mixtures ShieldPolicy(const Job& job, const Policy& policy, const Mixtures& learned,
                      const PolicyTrace& trace, const ShieldOptions& options, ShieldStats* stats) {
  Validate(job);
  CheckOptions(options);
  const int n = job.materials();
  const std::int64_t steps = job.steps();
  if (learned.rows() != static_cast<std::size_t>(steps) || learned.materials != n)
    throw Error(fmt::format("shield: the policy's plan has {} x {} commands, the job {} x {}",
                            learned.rows(), learned.materials, steps, n));
  if (trace.actions.size() != learned.w.size() ||
      trace.delay.size() != static_cast<std::size_t>(steps))
    throw Error(fmt::format("shield: a trace of {} actions and {} steps for {} x {} commands",
                            trace.actions.size(), trace.delay.size(), steps, n));
  policy.CheckCompatible(n, job.nozzle);
  PolicyTrajectory own{learned, trace, options.chunk, (1 + job.nozzle.delay) * n, {}};
  {
    BatchEnv env(PlainSpec(n, job.nozzle.delay), *job.km, job.nozzle, 1);
    const Sequence seq = SequenceOf(job);
    own.starts.resize(static_cast<std::size_t>((steps + options.chunk - 1) / options.chunk) *
                      own.state_size);
    if (steps > 0) env.Start(0, seq, 0, steps);
    for (std::int64_t t = 0; t < steps; ++t) {
      if (t % options.chunk == 0) {
        const auto s = env.state(0);
        std::copy(s.begin(), s.end(), own.starts.begin() + (t / options.chunk) * own.state_size);
      }
      env.Advance(0, learned.row(static_cast<std::size_t>(t)).data());
    }
  }
  return Shield(
      job, [&] { return std::unique_ptr<Proposal>(new PolicyProposal(job, policy, own)); }, options,
      stats);
}

}  // namespace fusedep::learn
