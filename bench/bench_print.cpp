// Benchmarks of the print simulation (nozzle + Kubelka-Munk + canvas) in path steps per second,
// beside a plain scalar loop over the same commands in the same run.
#include <benchmark/benchmark.h>
#include <omp.h>

#include <random>

#include "color/kubelka_munk.h"
#include "color/materials.h"
#include "print/nozzle.h"
#include "print/path.h"
#include "print/simulate.h"

namespace fusedep {
namespace {

constexpr int kSide = 1000;  // a 1000 x 1000 print, as in the target

struct Fixture {
  Materials materials = LoadMaterials(DefaultMaterialsPath());
  KubelkaMunk km{materials};
  Path path = Path::Serpentine(kSide, kSide);
  NozzleParams nozzle;  // paper values: xi 0.6, delay 5
  Mixtures commands;
  Fixture() : commands(static_cast<std::size_t>(kSide) * kSide, 5) {
    // Piecewise-constant runs of random mixtures: edges and flat regions, like an image.
    std::mt19937 rng(1);
    std::gamma_distribution<double> g(1.0, 1.0);
    std::vector<double> w(5);
    for (std::size_t t = 0; t < commands.rows(); ++t) {
      if (t % 17 == 0) {
        double s = 0;
        for (double& v : w) s += (v = g(rng));
        for (double& v : w) v /= s;
      }
      std::copy(w.begin(), w.end(), commands.row(t).begin());
    }
  }
};

Fixture& Get() {
  static Fixture f;
  return f;
}

// The library's simulator, with the given thread count.
void BM_Simulate(benchmark::State& state) {
  Fixture& f = Get();
  const int threads = static_cast<int>(state.range(0));
  omp_set_num_threads(threads);
  Canvas canvas;
  for (auto _ : state) {
    Simulate(f.path, f.commands, f.km, f.nozzle, canvas, threads);
    benchmark::DoNotOptimize(canvas.srgb.data());
  }
  state.counters["steps/s"] = benchmark::Counter(
      static_cast<double>(f.path.steps()) * state.iterations(), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_Simulate)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime();

// Baseline: a plain scalar loop, one step at a time through the streaming nozzle and the scalar
// Kubelka-Munk and colour formulas, writing the same raster.
void BM_ScalarLoop(benchmark::State& state) {
  Fixture& f = Get();
  std::vector<float> srgb(static_cast<std::size_t>(f.path.steps()) * 3);
  NozzleState nozzle(f.nozzle, 5);
  for (auto _ : state) {
    nozzle.Reset();
    double m[5];
    for (std::int64_t t = 0; t < f.path.steps(); ++t) {
      nozzle.Step(f.commands.row(static_cast<std::size_t>(t)).data(), m);
      const color::Vec3<double> lin = f.km.Reflectance(m);
      const std::size_t p = static_cast<std::size_t>(f.path.PixelAt(t));
      for (int c = 0; c < 3; ++c) srgb[3 * p + c] = static_cast<float>(color::LinearToSrgb(lin[c]));
    }
    benchmark::DoNotOptimize(srgb.data());
  }
  state.counters["steps/s"] = benchmark::Counter(
      static_cast<double>(f.path.steps()) * state.iterations(), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_ScalarLoop)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace
}  // namespace fusedep

BENCHMARK_MAIN();
