// Swatches measured from a known two-constant Kubelka-Munk model: a "true" filament set with
// random absorption and scattering per material and channel, its mixtures' colours with
// Gaussian measurement noise in CIELAB, and the single-constant start a user would begin from.
#pragma once
#include <fmt/format.h>

#include <cmath>
#include <random>
#include <string>
#include <vector>

#include "calib/swatches_csv.h"
#include "color/kubelka_munk.h"
#include "color/materials.h"

namespace fusedep::testing {

struct SyntheticTruth {
  Materials truth;         // random K and S per material and channel
  Materials start;         // each filament's own (noisy) colour, scattering 1: the unfitted model
  std::string start_json;  // the start as a materials file
};

// `names.size()` materials whose pure reflectances are `base` (one triple per material) moved
// by a random factor in [exp(-0.3), exp(0.3)], with scattering log-uniform in [0.2, 5]. The
// start is single-constant Kubelka-Munk from each pure material's true colour (scattering 1),
// as a user's file made from one reading per filament: right alone, wrong in mixtures.
inline SyntheticTruth MakeSyntheticTruth(const std::vector<std::string>& names,
                                         const std::vector<color::Vec3<double>>& base,
                                         std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> shift(-0.3, 0.3), log_s(std::log(0.2), std::log(5.0));
  std::string truth = R"({"name": "truth", "materials": [)",
              start = R"({"name": "start", "materials": [)";
  for (std::size_t i = 0; i < names.size(); ++i) {
    color::Vec3<double> r{}, s{};
    for (int c = 0; c < 3; ++c) {
      r[c] = std::clamp(base[i][c] * std::exp(shift(rng)), 0.01, 0.95);
      s[c] = std::exp(log_s(rng));
    }
    const std::string sep = i ? "," : "";
    truth += fmt::format(
        R"({}{{"name": "{}", "reflectance": [{}, {}, {}], "scattering": [{}, {}, {}]}})", sep,
        names[i], r[0], r[1], r[2], s[0], s[1], s[2]);
    start += fmt::format(R"({}{{"name": "{}", "reflectance": [{}, {}, {}]}})", sep, names[i], r[0],
                         r[1], r[2]);
  }
  start += "]}";
  return {ParseMaterials(truth + "]}", "truth.json"), ParseMaterials(start, "start.json"), start};
}

// The default file's five materials as the base of a truth.
inline SyntheticTruth MakeCmykwTruth(std::uint64_t seed) {
  const Materials def = LoadMaterials(DefaultMaterialsPath());
  std::vector<color::Vec3<double>> base;
  for (const Material& m : def.items) base.push_back(m.reflectance);
  return MakeSyntheticTruth(def.Names(), base, seed);
}

// Swatches of `mixtures` (fractions in the truth's order) as measured: truth colour plus
// N(0, sigma) in each of L*, a*, b*.
inline std::vector<Swatch> MeasureSwatches(const Materials& truth,
                                           const std::vector<std::vector<double>>& mixtures,
                                           double sigma, std::uint64_t seed) {
  const KubelkaMunk km(truth);
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> noise(0.0, sigma);
  std::vector<Swatch> out;
  for (std::size_t k = 0; k < mixtures.size(); ++k) {
    Swatch s;
    s.fractions = mixtures[k];
    s.lab = km.Lab(s.fractions.data());
    for (double& v : s.lab) v += sigma > 0 ? noise(rng) : 0.0;
    s.row = static_cast<int>(k) + 1;
    s.line = s.row + 1;
    out.push_back(std::move(s));
  }
  return out;
}

// `count` random mixtures of `n` materials: a random subset of 1 to 3 materials with uniform
// (Dirichlet(1)) fractions, as a user's held-out swatches might be.
inline std::vector<std::vector<double>> RandomMixtures(int n, int count, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::exponential_distribution<double> e(1.0);
  std::vector<std::vector<double>> out;
  for (int k = 0; k < count; ++k) {
    std::vector<double> w(n, 0.0);
    const int held = 1 + static_cast<int>(rng() % 3);
    double sum = 0;
    for (int j = 0; j < held; ++j) {
      const int i = static_cast<int>(rng() % static_cast<std::uint64_t>(n));
      const double v = e(rng);
      w[i] += v;
      sum += v;
    }
    for (double& v : w) v /= sum;
    out.push_back(std::move(w));
  }
  return out;
}

// The swatches as SWATCHES.csv text, columns in `order` (names of the materials).
inline std::string SwatchesCsvText(const std::vector<Swatch>& swatches, const Materials& m,
                                   const std::vector<std::string>& order) {
  std::string out = "L,a,b";
  for (const std::string& n : order) out += "," + n;
  out += "\n";
  for (const Swatch& s : swatches) {
    out += fmt::format("{:.3f},{:.3f},{:.3f}", s.lab[0], s.lab[1], s.lab[2]);
    for (const std::string& n : order) out += fmt::format(",{:.6g}", s.fractions[m.IndexOf(n)]);
    out += "\n";
  }
  return out;
}

}  // namespace fusedep::testing
