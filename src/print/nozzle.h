// The fusion-nozzle model: delayed exponential mixing of feed-rate commands (paper eq. 2).
//
// Model (DESIGN.md, "Nozzle"; the paper's section III, eq. 2, made precise). Path step t
// deposits the chamber mixture M_t, which mixes in the command issued `delay` steps earlier:
//
//     M_t = (1 - xi) M_{t-1} + xi u_{t-n},   u_i = m_default for i < 0,   M_{-1} = m_default
//
// so M is an affine function of the commands u: M = A u + b, with
//
//     (A u)_t = sum_{s = 0}^{t-n} xi (1 - xi)^{t-n-s} u_s          (zero for t < n)
//     b_t     = m_default (1 - sum of those weights)  = m_default (1 - xi)^{max(0, t-n+1)}
//
// `u` and `M` are row-major T x N arrays (one row per path step, one column per material), as in
// Mixtures. If every u_t and m_default lie on the simplex, so does every M_t (up to rounding).
// NozzleAdjoint is the exact adjoint (transpose) of the linear part A, so that for a loss L(M)
// with g = dL/dM the gradient with respect to the commands is dL/du = A^T g.
//
// The batch functions and NozzleState evaluate each step with the same arithmetic, so stepping
// a NozzleState command by command reproduces NozzleForward<double> bit for bit.
#pragma once
#include <cstdint>
#include <span>
#include <vector>

#include "color/mixture.h"

namespace fusedep {

// The largest delay accepted, in path steps, so that a typo cannot ask NozzleState for
// gigabytes of ring buffer. Far above any physical nozzle (the paper's is 5).
inline constexpr int kMaxNozzleDelay = 1 << 20;

struct NozzleParams {
  // Mixing ratio: the fraction of the chamber replaced by the incoming command each step.
  // In (0, 1]; 1 means no memory. Paper, section III: xi = 0.6.
  double xi = 0.6;
  // Delay n between a command and its first effect on the deposit, in path steps, >= 0.
  // Paper, section III: n = 5.
  int delay = 5;
  // Chamber contents before the first step, and the command assumed before step 0 (the
  // paper's "m_i, i < 0, set to a default value"). Empty means uniform: 1/N of each material.
  std::vector<double> default_mixture;
};

// Throws Error naming the offending parameter if materials < 1, xi is NaN or outside (0, 1],
// delay is negative or above kMaxNozzleDelay, or a non-empty default mixture has the wrong
// length, a negative or non-finite entry, or does not sum to 1 (within 1e-6).
void Validate(const NozzleParams& params, int materials);

// The default mixture with the "empty means uniform" rule applied (validates first).
std::vector<double> ResolvedDefaultMixture(const NozzleParams& params, int materials);

// Forward pass over a whole sequence: m = A u + b for T = u.size() / materials steps.
// u.size() must be a multiple of materials and m.size() == u.size(); u and m must not overlap
// (M_t needs u_{t-n} after step t-n has been written). Throws Error otherwise. Instantiated for
// float and double; the recursion runs in T.
template <class T>
void NozzleForward(const NozzleParams& params, int materials, std::span<const T> u, std::span<T> m);

// Adjoint of the linear part: du = A^T g, i.e. du_s = xi * lambda_{s+n} (zero if s + n >= T)
// with lambda_t = g_t + (1 - xi) lambda_{t+1}, lambda_T = 0 (a reverse-time recursion).
// Same size and overlap rules as NozzleForward. Instantiated for float and double.
template <class T>
void NozzleAdjoint(const NozzleParams& params, int materials, std::span<const T> g,
                   std::span<T> du);

// Convenience forms on Mixtures (the number of materials is u.materials / g.materials).
Mixtures NozzleForward(const NozzleParams& params, const Mixtures& u);
Mixtures NozzleAdjoint(const NozzleParams& params, const Mixtures& g);

// The nozzle stepped one command at a time, for a causal controller or the learning
// environment: the chamber mixture and a ring buffer of the `delay` commands issued but not yet
// mixed in. Step allocates nothing.
class NozzleState {
 public:
  // Validates the parameters and starts in the reset state.
  NozzleState(const NozzleParams& params, int materials);

  // Back to before step 0: chamber = m_default, every pending command = m_default.
  void Reset();

  // Issues command u (materials values) and writes the mixture deposited at this step, M_t,
  // to m_out (materials values). u and m_out may be the same array.
  void Step(const double* u, double* m_out);

  int materials() const { return materials_; }
  int delay() const { return delay_; }
  double xi() const { return xi_; }
  // Steps taken since construction or Reset().
  std::int64_t steps() const { return steps_; }
  const std::vector<double>& default_mixture() const { return default_; }

  // The chamber mixture: the last one deposited (m_default after Reset()).
  std::span<const double> chamber() const { return chamber_; }
  // The k-th pending command, k in [0, delay): k = 0 is the oldest, mixed in at the next step.
  std::span<const double> Pending(int k) const;
  // Writes all delay * materials pending values, oldest first (for building observations).
  void CopyPending(double* out) const;

 private:
  int materials_ = 0;
  int delay_ = 0;
  double xi_ = 0;
  double keep_ = 0;  // 1 - xi
  std::int64_t steps_ = 0;
  std::vector<double> default_;
  std::vector<double> chamber_;
  std::vector<double> scratch_;  // the previous chamber during Step
  std::vector<double> ring_;     // delay_ rows of materials_ values
  int head_ = 0;                 // ring row of the oldest pending command
};

}  // namespace fusedep
