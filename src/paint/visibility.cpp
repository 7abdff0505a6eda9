// Feature visibility weights: the defaults and "name=weight" overrides (visibility.h).
#include "paint/visibility.h"

#include <fmt/format.h>

#include <charconv>
#include <cmath>

#include "util/error.h"

namespace fusedep {

Visibility DefaultVisibility() {
  Visibility v;
  for (Feature f : {Feature::kExternalPerimeter, Feature::kOverhangPerimeter, Feature::kTopSolid,
                    Feature::kBottomSolid})
    v.weight[static_cast<std::size_t>(f)] = 1.0;
  return v;
}

Visibility ParseVisibility(const std::vector<std::string>& overrides) {
  Visibility v = DefaultVisibility();
  for (const std::string& entry : overrides) {
    const auto eq = entry.find('=');
    if (eq == std::string::npos)
      throw Error(fmt::format("visibility '{}': expected name=weight (e.g. infill=0.5)", entry));
    const std::string name = entry.substr(0, eq);
    std::size_t k = 0;
    while (k < v.weight.size() && name != FeatureName(static_cast<Feature>(k))) ++k;
    if (k == v.weight.size()) {
      std::string names;
      for (std::size_t i = 0; i < v.weight.size(); ++i)
        names += fmt::format("{}{}", i ? ", " : "", FeatureName(static_cast<Feature>(i)));
      throw Error(
          fmt::format("visibility '{}': unknown feature '{}' (valid: {})", entry, name, names));
    }
    const std::string value = entry.substr(eq + 1);
    double w = 0;
    const auto [ptr, ec] = std::from_chars(value.data(), value.data() + value.size(), w);
    if (ec != std::errc() || ptr != value.data() + value.size() || !std::isfinite(w) || w < 0 ||
        w > 1000)
      throw Error(
          fmt::format("visibility '{}': weight '{}' must be a number in [0, 1000]", entry, value));
    v.weight[k] = w;
  }
  return v;
}

}  // namespace fusedep
