// The optimal controller: feed-rate commands optimised through the exact printer model.
//
// Problem (DESIGN.md, "Controllers"; issue 4). For commands u (T x N, path order, each row on
// the simplex) the nozzle deposits M = A u + b (print/nozzle.h) and pixel t gets the colour
// KM(M_t). The objective is the plain sum of squared CIE 1976 colour differences
//
//     J(u) = sum_t q_t |Lab(KM(M_t)) - target_t|^2    (target: the gamut-mapped colour)
//
// with the job's per-step weights q_t >= 0 (Job::weight: 1 for every pixel of an image, 0 for a
// step whose colour is not seen, whose command then serves only the steps after it).
// minimised over all u on the simplex. Squared DeltaE76 rather than a robust variant: it is
// smooth everywhere (DeltaE itself has a kink at zero error, where most in-gamut pixels end up),
// it is a least-squares objective, which the Gauss-Newton step below needs, and PSNR, the
// headline metric, is itself a squared error. The gradient is exact: the analytic
// Kubelka-Munk/CIELAB derivative per pixel (reverse mode), then the nozzle's adjoint over the path.
//
// Delay. Command u_s first reaches pixel s + n, so the first n pixels deposit the default
// mixture whatever the commands, and the last n commands reach no pixel (they are returned as
// given). Shifted by n, the problem is a zero-delay one: commands v_j = u_j drive the chamber
// M_{j+n} = (1 - xi) M_{j+n-1} + xi v_j from M_{n-1} = m_default. Everything below works on that
// form, so the delay never enters the coupling between commands.
//
// Solver. Projected Gauss-Newton whose step is solved exactly as a linear-quadratic control
// problem along the path (a Riccati recursion: the nozzle is linear, the colour model is
// linearised per pixel), with the simplex handled by an active set and a row-wise projection,
// and Levenberg-Marquardt damping. It won a comparison with spectral projected gradient (SPG,
// kept as an option) by orders of magnitude in iterations and time (docs/optimal.md). A trial
// point is accepted only if it lowers J (Armijo), and every iterate is projected onto the
// simplex, so J never increases and every row stays on the simplex. A solve stops when an
// iteration lowers J by less than `tolerance` times J, after `iterations` iterations, or when J
// is negligible (1e-10 per pixel, below the float rounding of the targets).
//
// Chunks. The chamber forgets at rate 1 - xi per step, so a command's influence on pixels k
// steps away decays like (1 - xi)^k. The path is cut into chunks of `chunk_steps` commands;
// each is optimised independently over itself plus `overlap` commands on either side (the
// chamber entering the window taken from the warm start), and keeps only its own commands.
// The overlap is the smallest k with (1 - xi)^k <= overlap_tolerance (ChunkOverlap). Chunk
// boundaries depend only on the path length and the options, never on the thread count, so the
// result is the same bit for bit with any number of threads.
//
// Receding horizon (horizon H > 0). At step t the controller sees the targets of the H pixels
// t .. t + H - 1 (what the learned policy sees, DESIGN.md "Learning") and the nozzle state.
// Pixels t .. t + n - 1 are already fixed by the pending commands, so it optimises the next
// H - n commands over the pixels they reach inside the window, commits the first and moves on.
// Each window starts from the previous window's solution shifted by one step (and the warm
// start for the new last command) and runs `horizon_iterations` solver iterations. H must exceed
// the delay; H >= the path length gives a window reaching the end of the path at every step.
// Chunks work as above, each starting `overlap` steps early from the warm start's chamber.
#pragma once
#include <cstdint>
#include <functional>
#include <memory>
#include <nlohmann/json_fwd.hpp>
#include <span>
#include <vector>

#include "color/kubelka_munk.h"
#include "color/mixture.h"
#include "control/controller.h"
#include "control/optimal_options.h"
#include "print/nozzle.h"

namespace fusedep {

// What a solve did. Objectives are J above, over the whole path.
struct OptimalStats {
  double initial_objective = 0;  // of the warm start
  double objective = 0;          // of the result
  int iterations = 0;            // the most iterations any chunk took (full optimum)
  std::int64_t chunks = 0;
  int overlap = 0;  // commands shared with each neighbouring chunk
  // For an unsplit full solve (one chunk): the objective before iteration 1 and after each
  // iteration, and the seconds elapsed at each of those points.
  std::vector<double> history;
  std::vector<double> seconds;
};

// Called as chunks finish, with the fraction of the path done and an estimate of the current
// objective (finished chunks at their optimum, the rest at the warm start). Calls are
// serialised but may come from any of the solver's threads.
using OptimalProgressFn = std::function<void(double fraction, double objective)>;

// J(u) for commands u (T x N, T = target_lab.size() / 3 rows, path order) and, if `gradient`
// is non-null, dJ/du into it (resized to T x N; zero for the last n commands). Throws Error if
// the sizes disagree or the nozzle parameters are invalid.
double TrajectoryObjective(const KubelkaMunk& km, const NozzleParams& nozzle,
                           std::span<const float> target_lab, const Mixtures& u,
                           Mixtures* gradient = nullptr);
// The weighted objective J_q(u) = sum_t q_t |Lab(KM(M_t)) - target_t|^2 (Job::weight: T values
// >= 0, finite; empty means every q_t = 1, the objective above bit for bit) and its gradient.
double TrajectoryObjective(const KubelkaMunk& km, const NozzleParams& nozzle,
                           std::span<const float> target_lab, std::span<const float> weight,
                           const Mixtures& u, Mixtures* gradient = nullptr);

// The commands minimising J (or its receding-horizon approximation), starting from
// `warm_start` (T x N, rows on the simplex: the delay controller's output, or PlainShift).
// Throws Error for inconsistent sizes, invalid options or nozzle parameters.
Mixtures OptimizeCommands(const KubelkaMunk& km, const NozzleParams& nozzle,
                          std::span<const float> target_lab, const Mixtures& warm_start,
                          const OptimalOptions& options, OptimalStats* stats = nullptr,
                          const OptimalProgressFn& progress = {});
// The same for the weighted objective J_q (weights as TrajectoryObjective takes them; a step of
// weight 0 counts for nothing, so its command only serves the steps after it).
Mixtures OptimizeCommands(const KubelkaMunk& km, const NozzleParams& nozzle,
                          std::span<const float> target_lab, std::span<const float> weight,
                          const Mixtures& warm_start, const OptimalOptions& options,
                          OptimalStats* stats = nullptr, const OptimalProgressFn& progress = {});

// The plain shift by the delay: u_t = inverse_{t+n}, and the last inverse for the last n steps.
Mixtures PlainShift(const Mixtures& inverse, const NozzleParams& nozzle);

// The controller ("optimal"), a built-in of MakePlanner: warm start from the delay controller
// (ControllerOptions::delay), then OptimizeCommands with ControllerOptions::optimal and the
// job's weights. ControllerOptions::threads is used where optimal.threads is 0. The progress note
// is the objective estimate, e.g. "J 1.234e+05".
std::unique_ptr<Controller> MakeOptimalController(const ControllerOptions& options);

// The chunk overlap for a mixing ratio: the smallest k >= 1 with (1 - xi)^k <= tolerance
// (1 for xi = 1). Throws Error unless 0 < tolerance < 1.
int ChunkOverlap(double xi, double tolerance);

}  // namespace fusedep
