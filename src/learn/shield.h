// The shield of the learned planner: a proposed plan checked through the model, chunk by chunk,
// against the delay rule, so that what is printed is never worse than the hand-made rule the
// policy is meant to beat, wherever the network is imprecise.
//
// The path is cut into chunks of `chunk` steps. From the nozzle state the plan reaches at a
// chunk's start, two candidates are simulated (BatchEnv: the nozzle arithmetic of the printer's
// simulator and the Kubelka-Munk colour of each deposit):
//   the proposal over the chunk, then the delay rule over the next `lookahead` steps;
//   the delay rule over the chunk and the same lookahead.
// Each step's colour error counts with the job's weight w_t and is summed five ways, one proxy
// per metric the evaluation reports: sum w e and sum w e^2 with e = DeltaE76(deposit, target)
// (mean DeltaE76), the squared sRGB error (PSNR), that error weighted per channel by SSIM's
// sensitivity to the target's local mean and variance, and SSIM's first-order luminance and
// structure loss along the path (docs/learning.md, "The shield"). The proposal's chunk is kept
// when none of its sums exceeds delay's; otherwise the chunk is delay's. Only the chunk is
// committed. The lookahead makes a candidate pay for what its last commands do after the chunk (the
// dead volume holds them back n steps, the chamber mixes them in over more), judged by the same
// continuation for both.
//
// Why the whole plan is then no worse than delay's own: each choice is at most as costly as
// running delay from the same state to the lookahead's end, and delay forgets its start state
// within about n steps wherever its deadbeat is feasible, so the chunk-by-chunk comparison adds
// up to one against delay's plan from the reset state (tests check the sums on procedural images
// across the nozzle range; a lookahead too short for a nozzle that forgets slowly weakens it).
//
// Where the proposal issues the delay rule's own command at every step of a chunk, the two
// candidates are the same plan and nothing is simulated twice.
//
// In parallel, as the policy's rollout (learn/policy.h): the chunks are split into one part per
// thread, each part shielded from a guess of its start state (the shield run over a few chunks
// before it from the reset state); then, in path order, a part whose guess was not the state the
// plan truly reaches is shielded again from the true state until, at a chunk's start, its state
// equals the first run's bit for bit. A proposal is a function of the step and the state, so the
// result is the sequential one whatever the thread count (tested).
#pragma once
#include <cstdint>
#include <functional>
#include <memory>
#include <span>
#include <vector>

#include "color/mixture.h"
#include "control/controller.h"

namespace fusedep::learn {

class Policy;
struct PolicyTrace;

// A plan proposed step by step from any nozzle state (BatchEnv's state layout). Its commands
// must depend only on the step and the state it is started from.
class Proposal {
 public:
  virtual ~Proposal() = default;
  // Restarts at step `t` (a chunk's start) from nozzle state `state`, for steps up to `end`.
  virtual void Start(std::int64_t t, std::int64_t end, std::span<const double> state) = 0;
  // The command for the current step into u (materials values), then steps on. Returns true
  // when u is exactly the delay rule's command for the current state.
  virtual bool Next(double* u) = 0;
};

// Makes one proposal per thread.
using ProposalFactory = std::function<std::unique_ptr<Proposal>()>;

struct ShieldOptions {
  std::int64_t chunk = 32;      // steps per decision, >= 1 (LearnedOptions::chunk)
  std::int64_t lookahead = -1;  // steps of delay after a chunk; -1: 2 n + 16
  int threads = 1;              // 0: all cores; the plan does not depend on it
  std::int64_t warmup = 4;      // chunks shielded from the reset state to guess a part's start
};

struct ShieldStats {
  std::int64_t chunks = 0;
  std::int64_t kept = 0;          // chunks of the proposal's (identical ones included)
  std::int64_t identical = 0;     // chunks where the proposal issued delay's commands throughout
  std::int64_t replaced = 0;      // chunks replaced by delay's
  std::int64_t rerun_chunks = 0;  // chunks shielded again from the true state (parallel runs)
};

// The shielded plan (T x N) of `job` for the proposals `make` gives. Throws Error for invalid
// options.
Mixtures Shield(const Job& job, const ProposalFactory& make, const ShieldOptions& options = {},
                ShieldStats* stats = nullptr);

// The policy's own plan `learned` and its trace (Policy::Commands for the job), shielded. On
// the policy's trajectory the proposal is the policy's plan; from any other state (after a chunk
// of delay's) it is the policy's actions of those steps applied to the delay rule's command for
// the state reached (delay_residual corrects delay's command by a factor; the network is not run
// again), until the plan meets the policy's trajectory again.
Mixtures ShieldPolicy(const Job& job, const Policy& policy, const Mixtures& learned,
                      const PolicyTrace& trace, const ShieldOptions& options = {},
                      ShieldStats* stats = nullptr);

}  // namespace fusedep::learn
