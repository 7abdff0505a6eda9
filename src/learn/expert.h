// The expert of the imitation warm start: the optimal controller asked, at one state of a print,
// which command it would issue now. No LibTorch in this interface.
//
// At step t the command u_t first reaches pixel t + n; the pending commands alone fix the
// chamber M_{t+n-1} (the "predicted chamber" of the observation). From there the problem is a
// zero-delay one: commands v_j = u_{t+j} drive M_{t+n+j} = (1 - xi) M_{t+n+j-1} + xi v_j. The
// expert solves it exactly (control/optimal.h, projected Gauss-Newton) over the `horizon` pixels
// t + n .. t + n + horizon - 1, which is what the policy observes with window_offset = n and
// window = horizon, and returns the first command. The influence of a command on pixels k steps
// on decays like (1 - xi)^k, so with the paper's xi = 0.6 and a horizon of 15 the truncation
// changes the first command by about 0.4^15 ~ 1e-6: the expert is the full optimum's command
// from that state.
//
// It also returns the curvature of the objective in the first command, holding the others
// fixed (the Gauss-Newton Hessian): Q = sum_j (xi (1 - xi)^j)^2 J_j^T J_j, J_j = d Lab / d M at
// the expert's deposit of pixel t + n + j. (u - u*)^T Q (u - u*) is then, to second order, the
// squared CIE 1976 colour error a command u adds over the expert's u*: the imitation loss.
#pragma once
#include <span>

#include "color/kubelka_munk.h"
#include "color/mixture.h"

namespace fusedep::learn {

struct ExpertOptions {
  int horizon = 15;     // pixels optimised over
  int iterations = 10;  // Gauss-Newton iterations at most
  double tolerance = 1e-7;
};

// For the targets of pixels t + n onwards (CIELAB, 3 per pixel; fewer than `horizon` near the
// end of the path, at least one), their inverse mixtures (the warm start, N per pixel) and the
// predicted chamber M_{t+n-1} (N values on the simplex): the expert command u (N values) and
// Q (N x N, row-major). Throws Error for inconsistent sizes or an invalid chamber.
// If `plan` is non-null it receives the expert's whole plan over the horizon (first row = u).
void ExpertCommand(const KubelkaMunk& km, double xi, std::span<const float> target_lab,
                   std::span<const double> inverse, std::span<const double> chamber,
                   const ExpertOptions& options, double* u, double* q, Mixtures* plan = nullptr);

}  // namespace fusedep::learn
