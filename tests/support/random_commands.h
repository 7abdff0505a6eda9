// Random command sequences on the simplex for G-code tests: independent mixes with some exact
// zeros, so that few consecutive steps merge.
#pragma once
#include <algorithm>
#include <cstdint>
#include <random>

#include "color/mixture.h"

namespace fusedep::testing {

// `steps` independent random mixes of `n` materials, each fraction 0 with probability 0.3 and
// otherwise exponential before the row is normalised (a row of zeros becomes material t % n).
inline Mixtures JumpyCommands(std::size_t steps, int n, std::uint32_t seed) {
  std::mt19937 rng(seed);
  std::exponential_distribution<double> expo(1.0);
  std::bernoulli_distribution zero(0.3);
  Mixtures u(steps, n);
  for (std::size_t t = 0; t < steps; ++t) {
    for (int i = 0; i < n; ++i) u.row(t)[i] = zero(rng) ? 0.0 : expo(rng);
    if (std::all_of(u.row(t).begin(), u.row(t).end(), [](double v) { return v == 0; }))
      u.row(t)[static_cast<std::size_t>(t % n)] = 1.0;
    double s = 0;
    for (double& v : u.row(t)) s += (v = std::max(v, 0.0));
    for (double& v : u.row(t)) v /= s;
  }
  return u;
}

}  // namespace fusedep::testing
