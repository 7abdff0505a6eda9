// The delay controller: the shift by the nozzle delay, corrected by a deadbeat on the chamber.
//
// The rule. Let w_s be the inverse mixture of the target at step s (path order), n the delay,
// xi the mixing ratio and P_t = M_{t+n-1} the chamber that command u_t will be mixed into. P is
// known exactly, because the controller knows every command it issued: P_0 is the default
// mixture and P_{t+1} = (1 - xi) P_t + xi u_t (eq. 2 of the paper). With s = t + n:
//
//     a = w_s                          the plain shift: u_t first reaches pixel s
//     d = (w_s - (1 - xi) P_t) / xi    the deadbeat: the command that makes M_s = w_s exactly
//     v = a + beta (d - a)             beta = DelayOptions::feedback, default 1
//
// If v is on the simplex (it is wherever the target changes no faster than the chamber can
// follow: w_s >= (1 - xi) P_t componentwise), u_t = v. Otherwise there are two natural feasible
// commands: the Euclidean projection of v onto the simplex, and the largest step from a towards
// d that stays on it, a + gamma (d - a) with gamma in [0, beta]. u_t is the one whose deposit
// M_s = (1 - xi) P_t + xi u_t is nearer the target colour at s (CIELAB distance; ties go to the
// step). The last n commands reach no pixel and are the last inverse. beta = 0 is exactly the
// plain shift; n = 0 with xi = 1 is exactly naive (d = a = w_t). Cost: O(T N) plus two
// Kubelka-Munk colours per step where v is infeasible (edges).
//
// Why. The plain shift puts the deposit on time but smeared backwards: M_t = sum_k xi (1 - xi)^k
// w_{t-k}. The deadbeat removes the smear wherever the simplex allows, and because it is computed
// from the true chamber P_t (not from the previous target, as a filter inverse would be) it
// repairs its own earlier clipping instead of accumulating it. Where the simplex forbids it (a
// material has to leave the chamber faster than it can be flushed), neither fallback is right
// everywhere: the projection keeps correcting the other materials (better on photographs), the
// step keeps the mixture on the segment between the old and the new one (better at hard edges
// between unrelated colours, where a projected mixture can be a colour neither pixel has). The
// one-pixel colour check picks between them; it is not a greedy search (DESIGN.md: a one-step
// greedy choice in CIELAB loses), only an arbitration between two reasonable commands.
//
// Measured with a throwaway program that ran the real controllers and the simulator; metrics
// from eval/metrics against the gamut-mapped target (sRGB), the bundled samples resized to the
// width, default CMYKW materials, gamut grid 33, serpentine path. "plain shift" is this
// controller with feedback 0.
//
//   PSNR / SSIM / DeltaE76            astronaut            coffee               chelsea
//   xi 0.6, n 5, 128 px naive       13.42 0.1495 18.69  16.73 0.2921 15.31  19.10 0.1696 10.57
//                      plain shift 23.65 0.8800  4.08  27.69 0.9259  3.08  32.20 0.9325  2.01
//                      delay       25.18 0.9339  2.46  29.62 0.9660  1.44  38.99 0.9924  0.51
//   xi 0.6, n 5, 256 px naive       15.04 0.2953 13.95  18.67 0.4237 11.00  20.85 0.2991  8.37
//                      plain shift 25.89 0.9159  2.83  29.76 0.9358  2.24  34.38 0.9435  1.59
//                      delay       27.58 0.9591  1.50  32.11 0.9759  0.90  42.40 0.9943  0.35
//   xi 0.4, n 8, 128 px naive       12.17 0.0801 23.50  15.53 0.2369 19.63  17.73 0.1541 12.72
//                      plain shift 19.82 0.7094  7.27  23.54 0.8127  5.63  27.62 0.8079  3.65
//                      delay       20.78 0.7999  5.29  24.70 0.8929  3.39  32.70 0.9582  1.35
//   xi 0.4, n 8, 256 px naive       13.66 0.2331 17.74  16.95 0.3572 14.56  19.21 0.2236 10.46
//                      plain shift 21.85 0.7906  5.18  25.64 0.8437  4.05  29.71 0.8397  2.85
//                      delay       23.00 0.8750  3.41  27.21 0.9247  2.17  35.71 0.9712  0.89
//   xi 0.8, n 2, 128 px naive       16.71 0.3874 11.24  20.57 0.5437  8.66  22.87 0.4585  6.47
//                      plain shift 29.20 0.9703  1.84  33.67 0.9823  1.35  38.74 0.9863  0.88
//                      delay       31.80 0.9882  0.82  37.20 0.9943  0.42  45.99 0.9991  0.17
//   xi 0.8, n 2, 256 px naive       18.88 0.5452  7.91  22.61 0.6000  6.42  24.96 0.5606  5.07
//                      plain shift 31.38 0.9786  1.26  35.27 0.9833  1.02  40.88 0.9879  0.71
//                      delay       33.82 0.9913  0.49  38.69 0.9952  0.28  49.95 0.9991  0.12
//
// No cell is worse than the plain shift, nor at 64, 96 or 192 px, nor on three synthetic 96 and
// 192 px images held out from every choice above (random 5 x 7 px colour blocks, a noisy
// gradient, half of each), for any of the three nozzles.
//
// What did not make the rule (xi 0.6, n 5, 128 px; mean PSNR over the three samples unless noted;
// plain shift 27.85 dB, this rule 31.26):
//  - Aiming ahead, u_t = w interpolated at t + n + delta. For a step edge through the filter the
//    squared error is r^2 (1 - q)^2 / (1 - r^2) + q^2 with r = 1 - xi, q = xi delta (delta <= 1),
//    minimal at delta = r^2 / xi (0.267): 28.50 dB. But interpolating between very different
//    mixtures makes colours neither pixel has (Kubelka-Munk is not linear): -0.6 dB on the colour
//    blocks, and below the shift in SSIM at xi 0.8 / 256 px (coffee). The mean lag (1 - xi) / xi
//    as the advance: 28.52, with lower SSIM than r^2 / xi on every sample.
//  - A lookahead average weighted by the filter's impulse response (6 taps): 27.07.
//  - A damped deadbeat of the targets alone, open loop (w_{t+n} + 0.1 (1 - xi) / xi (w_{t+n} -
//    w_{t+n-1}), projected): 28.30.
//  - The closed-loop correction with the projection only: best at beta about 0.2 with the advance
//    above (29.32), but below the shift on the colour blocks (18.08 vs 18.34 dB, DeltaE 18.5 vs
//    16.9). With the step only: never below the shift, but 28.08 at beta 1.
//  - The correction restricted to colour-changing directions (through the Lab Jacobian): 28.96
//    at beta 0.15, and worse than the shift in DeltaE76 on two samples.
//  - Smaller beta with the colour check: 30.44 (0.5), 31.07 (0.75); adding the advance to it:
//    30.73 (beta 0.5), 30.45 (beta 1).

#include "control/delay.h"

#include <algorithm>
#include <cmath>
#include <memory>
#include <vector>

#include "color/color_space.h"
#include "color/gamut.h"
#include "color/materials.h"
#include "control/controller.h"
#include "print/nozzle_kernel.h"

namespace fusedep {
namespace {

class DelayController : public Controller {
 public:
  explicit DelayController(const DelayOptions& options) : options_(options) {}
  std::string name() const override { return "delay"; }

 protected:
  Mixtures DoPlan(const Job& job, const ControllerProgressFn& progress) override;

 private:
  DelayOptions options_;
};

// Largest gamma in [0, limit] with a + gamma (d - a) >= 0 (a is on the simplex).
double FeasibleStep(const double* a, const double* d, int n, double limit) {
  double gamma = limit;
  for (int i = 0; i < n; ++i)
    if (d[i] < a[i] && a[i] - gamma * (a[i] - d[i]) < 0.0) gamma = a[i] / (a[i] - d[i]);
  return std::max(gamma, 0.0);
}

// Squared CIELAB distance of the deposit (1 - xi) P + xi u from `target`.
double DepositError(const KubelkaMunk& km, const double* p, const double* u, int n, double keep,
                    double xi, const float* target) {
  double m[kMaxMaterials];
  for (int i = 0; i < n; ++i) m[i] = nozzle_kernel::Mix(keep, p[i], xi, u[i]);
  const color::Vec3<double> lab = km.Lab(m);
  double e = 0;
  for (int c = 0; c < 3; ++c) e += (lab[c] - target[c]) * (lab[c] - target[c]);
  return e;
}

// Entries above -kFeasible count as on the simplex (clamped to 0): rounding, not clipping.
constexpr double kFeasible = 1e-12;

}  // namespace

void DelayStep(const KubelkaMunk& km, const double* p, const double* a, const float* target, int n,
               double xi, double beta, double* out) {
  const double keep = 1.0 - xi;
  double d[kMaxMaterials], projected[kMaxMaterials];
  bool feasible = true;
  for (int i = 0; i < n; ++i) {
    d[i] = nozzle_kernel::Deadbeat(keep, p[i], xi, a[i]);
    out[i] = a[i] + beta * (d[i] - a[i]);
    feasible &= out[i] >= -kFeasible;
  }
  if (feasible) {
    for (int i = 0; i < n; ++i) out[i] = std::max(out[i], 0.0);
    return;
  }
  std::copy_n(out, n, projected);
  ProjectToSimplex(projected, n);
  const double gamma = FeasibleStep(a, d, n, beta);
  for (int i = 0; i < n; ++i) out[i] = std::max(a[i] + gamma * (d[i] - a[i]), 0.0);
  if (DepositError(km, p, projected, n, keep, xi, target) <
      DepositError(km, p, out, n, keep, xi, target))
    std::copy_n(projected, n, out);
}

namespace {

Mixtures DelayController::DoPlan(const Job& given, const ControllerProgressFn& progress) {
  Job filled;  // steps of weight 0 planned as the next step that counts
  const Job& job = FillUncountedSteps(given, filled) ? filled : given;
  const int n = job.materials();
  const std::int64_t steps = job.steps();
  const std::int64_t delay = job.nozzle.delay;
  const double xi = job.nozzle.xi;
  const double keep = 1.0 - xi;
  const double beta = options_.feedback;
  const KubelkaMunk& km = *job.km;
  const double* w = job.inverse.w.data();
  Mixtures u(static_cast<std::size_t>(steps), n);
  std::vector<double> chamber = ResolvedDefaultMixture(job.nozzle, n);  // P_0 = M_{n-1}
  double* p = chamber.data();
  for (std::int64_t t = 0; t < steps; ++t) {
    double* out = &u.w[static_cast<std::size_t>(t) * n];
    const std::int64_t s = t + delay;  // the pixel this command first reaches
    if (s >= steps) {                  // reaches none
      std::copy_n(w + (steps - 1) * n, n, out);
      continue;
    }
    const double* a = w + s * n;
    if (beta == 0.0) {  // the plain shift; the chamber is not needed
      std::copy_n(a, n, out);
      continue;
    }
    DelayStep(km, p, a, &job.target_lab[static_cast<std::size_t>(s) * 3], n, xi, beta, out);
    nozzle_kernel::MixInPlace(p, out, n, keep, xi);
  }
  if (progress) progress(1.0, "");
  return u;
}

}  // namespace

std::unique_ptr<Controller> MakeDelayController(const ControllerOptions& options) {
  return std::make_unique<DelayController>(options.delay);
}

}  // namespace fusedep
