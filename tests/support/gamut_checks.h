// Checks of a gamut table shared by the gamut tests (default and fitted materials).
#pragma once
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <vector>

#include "color/delta_e.h"
#include "color/gamut.h"

namespace fusedep::testing {

using color::Vec3;

// The largest change of any material's fraction between neighbouring table nodes whose
// colours both lie inside the gamut (reproduced by the node's mixture to DeltaE76 < 0.5).
inline double WorstInGamutNeighbourJump(const GamutMap& map, std::size_t* pairs) {
  const int g = map.grid(), n = map.km().materials();
  const auto& table = map.table();
  std::vector<char> inside(table.size() / n);
  for (std::size_t idx = 0; idx < inside.size(); ++idx) {
    const Vec3<double> srgb{double(idx / (g * g)) / (g - 1), double(idx / g % g) / (g - 1),
                            double(idx % g) / (g - 1)};
    std::vector<double> w(table.begin() + idx * n, table.begin() + (idx + 1) * n);
    inside[idx] = color::DeltaE76(color::SrgbToLab(srgb), map.km().Lab(w.data())) < 0.5;
  }
  double worst = 0;
  *pairs = 0;
  for (int i = 0; i < g; ++i)
    for (int j = 0; j < g; ++j)
      for (int k = 0; k < g; ++k) {
        const std::size_t a = (std::size_t(i) * g + j) * g + k;
        const std::size_t nb[3] = {a + std::size_t(g) * g, a + g, a + 1};
        const bool ok[3] = {i + 1 < g, j + 1 < g, k + 1 < g};
        for (int d = 0; d < 3; ++d) {
          if (!ok[d] || !inside[a] || !inside[nb[d]]) continue;
          ++*pairs;
          for (int m = 0; m < n; ++m)
            worst = std::max(worst, double(std::abs(table[a * n + m] - table[nb[d] * n + m])));
        }
      }
  return worst;
}

}  // namespace fusedep::testing
