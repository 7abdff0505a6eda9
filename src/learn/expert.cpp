// The optimal controller's command from one state (expert.h).
#include "learn/expert.h"

#include <fmt/format.h>

#include <algorithm>
#include <vector>

#include "control/optimal.h"
#include "print/nozzle.h"
#include "print/nozzle_kernel.h"
#include "util/error.h"

namespace fusedep::learn {

void ExpertCommand(const KubelkaMunk& km, double xi, std::span<const float> target_lab,
                   std::span<const double> inverse, std::span<const double> chamber,
                   const ExpertOptions& options, double* u, double* q, Mixtures* plan) {
  const int n = km.materials();
  if (target_lab.size() % 3 != 0 || target_lab.empty())
    throw Error("expert: the targets must be a non-empty list of CIELAB triples");
  const auto count =
      static_cast<std::int64_t>(std::min<std::size_t>(target_lab.size() / 3, options.horizon));
  if (inverse.size() < static_cast<std::size_t>(count * n))
    throw Error(fmt::format("expert: {} inverse values for {} pixels of {} materials",
                            inverse.size(), count, n));
  if (chamber.size() != static_cast<std::size_t>(n))
    throw Error(fmt::format("expert: chamber of {} values for {} materials", chamber.size(), n));
  if (options.horizon < 1 || options.iterations < 1)
    throw Error("expert: horizon and iterations must be at least 1");

  // The zero-delay problem from the predicted chamber.
  NozzleParams nozzle;
  nozzle.xi = xi;
  nozzle.delay = 0;
  nozzle.default_mixture.assign(chamber.begin(), chamber.end());
  Mixtures warm(static_cast<std::size_t>(count), n);
  std::copy_n(inverse.begin(), count * n, warm.w.begin());
  OptimalOptions opt;
  opt.iterations = options.iterations;
  opt.tolerance = options.tolerance;
  opt.horizon = 0;
  opt.chunk_steps = 0;
  opt.threads = 1;
  const Mixtures best = OptimizeCommands(km, nozzle, target_lab.first(count * 3), warm, opt);
  std::copy_n(best.w.begin(), n, u);

  // Curvature in the first command along the expert's trajectory.
  std::fill(q, q + n * n, 0.0);
  std::vector<double> m(chamber.begin(), chamber.end());
  std::vector<double> jac(3 * n);
  const double keep = 1.0 - xi;
  double gain = xi;  // d M_{t+n+j} / d u_t = xi (1 - xi)^j
  for (std::int64_t j = 0; j < count; ++j) {
    const double* v = best.w.data() + j * n;
    nozzle_kernel::MixInPlace(m.data(), v, n, keep, xi);
    km.LabJacobian(m.data(), jac.data());
    const double g2 = gain * gain;
    for (int a = 0; a < n; ++a)
      for (int b = 0; b < n; ++b) {
        double s = 0;
        for (int c = 0; c < 3; ++c) s += jac[c * n + a] * jac[c * n + b];
        q[a * n + b] += g2 * s;
      }
    gain *= keep;
  }
  if (plan) *plan = best;
}

}  // namespace fusedep::learn
