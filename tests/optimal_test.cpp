// Tests for the optimal controller: objective and gradient, solver guarantees, chunks, samples.
#include "control/optimal.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <nlohmann/json.hpp>
#include <random>
#include <string>
#include <tuple>
#include <vector>

#include "color/gamut.h"
#include "color/materials.h"
#include "eval/metrics.h"
#include "print/path.h"
#include "print/simulate.h"
#include "support/small_gamut.h"
#include "support/temp_dir.h"
#include "util/error.h"

namespace fusedep {
namespace {

namespace fs = std::filesystem;

// A bundled sample (or any image) as a print job, with the storage the job borrows.
using Print = testing::MappedJob;

// The optimal controller with these options (the rest of the tree at its defaults).
std::unique_ptr<Controller> Optimal(const OptimalOptions& o) {
  ControllerOptions options;
  options.optimal = o;
  return MakeOptimalController(options);
}

class OptimalTest : public testing::SmallGamutTest {
 protected:
  static std::unique_ptr<Print> MakePrint(const Image& image, const NozzleParams& nozzle = {}) {
    return testing::MapJob(*gamut_, *km_, image, nozzle);
  }

  static std::unique_ptr<Print> Sample(const std::string& name, int width,
                                       const NozzleParams& nozzle = {}) {
    return MakePrint(testing::SampleImage(name, width), nozzle);
  }

  static double Objective(const Print& p, const Mixtures& u) {
    return TrajectoryObjective(*km_, p.job.nozzle, p.job.target_lab, u);
  }
};

struct Scores {
  double psnr, ssim, de76;
};

Scores Score(const Print& p, const Mixtures& u) {
  const Canvas c = Simulate(p.path, u, *p.job.km, p.job.nozzle);
  return {Psnr(c.srgb, p.mapped.srgb), Ssim(c.srgb, p.mapped.srgb, c.width, c.height),
          MeanDeltaE76(c.srgb, p.mapped.srgb)};
}

// `rows` mixtures drawn from a Dirichlet(alpha) distribution (alpha >= 1 keeps them interior).
Mixtures RandomMixtures(std::mt19937& rng, std::size_t rows, int n, double alpha) {
  std::gamma_distribution<double> gamma(alpha, 1.0);
  Mixtures m(rows, n);
  for (std::size_t r = 0; r < rows; ++r) {
    double sum = 0.0;
    for (double& x : m.row(r)) sum += (x = gamma(rng) + 1e-3);
    for (double& x : m.row(r)) x /= sum;
  }
  return m;
}

void ExpectOnSimplex(const Mixtures& u, double tolerance) {
  for (std::size_t r = 0; r < u.rows(); ++r) {
    double sum = 0.0;
    for (double x : u.row(r)) {
      ASSERT_GE(x, 0.0) << "row " << r;
      sum += x;
    }
    ASSERT_NEAR(sum, 1.0, tolerance) << "row " << r;
  }
}

// The objective against an independent evaluation: the library's nozzle and bulk Kubelka-Munk.
TEST_F(OptimalTest, ObjectiveMatchesNozzleAndKubelkaMunk) {
  std::mt19937 rng(3);
  const int n = km_->materials();
  for (const NozzleParams& nozzle : {NozzleParams{}, NozzleParams{0.3, 0, {}},
                                     NozzleParams{1.0, 2, {0.1, 0.2, 0.3, 0.2, 0.2}}}) {
    const std::size_t steps = 300;
    const Mixtures u = RandomMixtures(rng, steps, n, 0.5);
    const Mixtures other = RandomMixtures(rng, steps, n, 0.5);
    std::vector<double> lab(steps * 3);
    km_->Lab(std::span<const double>(other.w), std::span<double>(lab));
    const std::vector<float> target(lab.begin(), lab.end());

    const Mixtures m = NozzleForward(nozzle, u);
    std::vector<double> deposited(steps * 3);
    km_->Lab(std::span<const double>(m.w), std::span<double>(deposited));
    double expected = 0.0;
    for (std::size_t i = 0; i < deposited.size(); ++i) {
      const double d = deposited[i] - static_cast<double>(target[i]);
      expected += d * d;
    }
    EXPECT_NEAR(TrajectoryObjective(*km_, nozzle, target, u), expected, 1e-10 * expected);
  }
}

TEST_F(OptimalTest, GradientMatchesCentralDifferences) {
  std::mt19937 rng(11);
  const int n = km_->materials();
  for (const NozzleParams& nozzle : {NozzleParams{}, NozzleParams{0.3, 0, {}},
                                     NozzleParams{0.85, 2, {0.0, 0.0, 0.5, 0.0, 0.5}}}) {
    for (int trial = 0; trial < 6; ++trial) {
      const std::size_t steps = 24;
      const Mixtures u = RandomMixtures(rng, steps, n, 1.0);
      std::vector<double> lab(steps * 3);
      const Mixtures other = RandomMixtures(rng, steps, n, 0.3);
      km_->Lab(std::span<const double>(other.w), std::span<double>(lab));
      const std::vector<float> target(lab.begin(), lab.end());
      // Trials 3 to 5 weight the steps unevenly: a run of zeros, the rest in [0.1, 3].
      std::vector<float> weight;
      if (trial >= 3) {
        std::uniform_real_distribution<float> uniform(0.1f, 3.0f);
        for (std::size_t t = 0; t < steps; ++t)
          weight.push_back(t >= 6 && t < 11 ? 0.0f : uniform(rng));
      }
      Mixtures grad;
      TrajectoryObjective(*km_, nozzle, target, weight, u, &grad);
      ASSERT_EQ(grad.w.size(), u.w.size());
      double scale = 0.0;
      std::vector<double> fd(u.w.size());
      const double h = 1e-6;
      for (std::size_t i = 0; i < u.w.size(); ++i) {
        Mixtures up = u, down = u;
        up.w[i] += h;
        down.w[i] -= h;
        fd[i] = (TrajectoryObjective(*km_, nozzle, target, weight, up) -
                 TrajectoryObjective(*km_, nozzle, target, weight, down)) /
                (2 * h);
        scale = std::max(scale, std::abs(fd[i]));
      }
      ASSERT_GT(scale, 1.0);
      for (std::size_t i = 0; i < u.w.size(); ++i) {
        const std::size_t step = i / static_cast<std::size_t>(n);
        if (step + static_cast<std::size_t>(nozzle.delay) >= steps) {
          // Commands that reach no pixel: exactly zero, and so are the differences.
          EXPECT_EQ(grad.w[i], 0.0);
          EXPECT_EQ(fd[i], 0.0);
          continue;
        }
        const double err = std::abs(grad.w[i] - fd[i]) / std::max(std::abs(fd[i]), 1e-3 * scale);
        EXPECT_LT(err, 1e-4) << "entry " << i << ": analytic " << grad.w[i] << ", differences "
                             << fd[i] << " (xi " << nozzle.xi << ", delay " << nozzle.delay
                             << ", trial " << trial << ")";
      }
    }
  }
}

// Weights of 1 are the unweighted objective bit for bit, in the objective, its gradient and the
// solve; a weight scales its step's term exactly.
TEST_F(OptimalTest, UnitWeightsAreTheUnweightedObjectiveBitForBit) {
  const auto p = Sample("coffee", 24);
  const Mixtures warm = PlainShift(p->job.inverse, p->job.nozzle);
  const std::vector<float> ones(static_cast<std::size_t>(p->job.steps()), 1.0f);
  Mixtures g_plain, g_ones;
  const double j_plain =
      TrajectoryObjective(*km_, p->job.nozzle, p->job.target_lab, warm, &g_plain);
  const double j_ones =
      TrajectoryObjective(*km_, p->job.nozzle, p->job.target_lab, ones, warm, &g_ones);
  EXPECT_EQ(j_plain, j_ones);
  EXPECT_EQ(g_plain.w, g_ones.w);
  for (const OptimalSolver solver : {OptimalSolver::kGaussNewton, OptimalSolver::kSpg}) {
    OptimalOptions o;
    o.solver = solver;
    o.iterations = 20;
    EXPECT_EQ(OptimizeCommands(*km_, p->job.nozzle, p->job.target_lab, warm, o).w,
              OptimizeCommands(*km_, p->job.nozzle, p->job.target_lab, ones, warm, o).w);
  }
  std::vector<float> twos(ones.size(), 2.0f);
  EXPECT_DOUBLE_EQ(TrajectoryObjective(*km_, p->job.nozzle, p->job.target_lab, twos, warm),
                   2.0 * j_plain);
  std::vector<float> bad = ones;
  bad[4] = -1.0f;
  EXPECT_THROW(TrajectoryObjective(*km_, p->job.nozzle, p->job.target_lab, bad, warm), Error);
  bad.pop_back();
  EXPECT_THROW(OptimizeCommands(*km_, p->job.nozzle, p->job.target_lab, bad, warm, {}), Error);
}

// With weight 0 on a run of steps (a stretch of hidden extrusion), the optimum of the weighted
// objective is lower, under that objective, than the optimum with uniform weights: the hidden
// steps are free to change the mix ahead of the visible ones, and they do.
TEST_F(OptimalTest, WeightZeroStepsAreFreeAndLowerTheWeightedObjective) {
  for (const OptimalSolver solver : {OptimalSolver::kGaussNewton, OptimalSolver::kSpg}) {
    SCOPED_TRACE(solver == OptimalSolver::kSpg ? "spg" : "gauss-newton");
    auto p = Sample("chelsea", 32);
    const std::int64_t steps = p->job.steps();
    // Hide every other run of 12 steps.
    std::vector<float> weight(static_cast<std::size_t>(steps), 1.0f);
    for (std::int64_t t = 0; t < steps; ++t)
      if ((t / 12) % 2 == 1) weight[static_cast<std::size_t>(t)] = 0.0f;
    ControllerOptions options;
    options.optimal.solver = solver;
    options.optimal.tolerance = 1e-7;
    options.optimal.iterations = solver == OptimalSolver::kSpg ? 2000 : 200;
    const Mixtures uniform = MakeOptimalController(options)->Plan(p->job);
    Job weighted = p->job;
    weighted.weight = weight;
    const Mixtures free = MakeOptimalController(options)->Plan(weighted);
    ExpectOnSimplex(free, 1e-12);
    const NozzleParams& nozzle = p->job.nozzle;
    const double j_uniform = TrajectoryObjective(*km_, nozzle, p->job.target_lab, weight, uniform);
    const double j_free = TrajectoryObjective(*km_, nozzle, p->job.target_lab, weight, free);
    EXPECT_LT(j_free, j_uniform);
    // The weighted optimum gives up colour at the hidden steps: their deposits are further from
    // their targets than under the uniform optimum.
    const double hidden_uniform =
        TrajectoryObjective(*km_, nozzle, p->job.target_lab, uniform) - j_uniform;
    const double hidden_free = TrajectoryObjective(*km_, nozzle, p->job.target_lab, free) - j_free;
    EXPECT_GT(hidden_free, hidden_uniform);
    // ... because the commands that reach them moved.
    double moved = 0;
    for (std::int64_t t = 0; t + nozzle.delay < steps; ++t)
      if (weight[static_cast<std::size_t>(t + nozzle.delay)] == 0.0f)
        for (int i = 0; i < 5; ++i)
          moved = std::max(moved, std::abs(free.w[t * 5 + i] - uniform.w[t * 5 + i]));
    EXPECT_GT(moved, 0.05);
  }
}

// Stripes of two colours along the path, each change preceded by a hidden run: the weighted
// optimum switches the mix during the hidden steps, so the visible ones lose most of their error.
TEST_F(OptimalTest, HiddenStepsBeforeEachColourChangeAbsorbTheTransition) {
  const std::size_t steps = 240;
  const double a[5] = {0.7, 0.1, 0.1, 0.05, 0.05}, b[5] = {0.05, 0.05, 0.1, 0.1, 0.7};
  Job job;
  job.km = km_;
  job.nozzle.default_mixture.assign(a, a + 5);  // the chamber starts at the first colour
  job.inverse = Mixtures(steps, 5);
  job.weight.assign(steps, 1.0f);
  for (std::size_t t = 0; t < steps; ++t) {
    const double* w = (t / 20) % 2 == 0 ? a : b;
    std::copy(w, w + 5, job.inverse.row(t).begin());
    if (t % 20 >= 12) job.weight[t] = 0.0f;  // the 8 steps before each change are not seen
  }
  std::vector<double> lab(steps * 3);
  km_->Lab(std::span<const double>(job.inverse.w), std::span<double>(lab));
  job.target_lab.assign(lab.begin(), lab.end());
  ControllerOptions options;
  options.optimal.tolerance = 1e-8;
  Job uniform_job = job;
  std::fill(uniform_job.weight.begin(), uniform_job.weight.end(), 1.0f);
  const Mixtures uniform = MakeOptimalController(options)->Plan(uniform_job);
  const Mixtures free = MakeOptimalController(options)->Plan(job);
  const double j_uniform =
      TrajectoryObjective(*km_, job.nozzle, job.target_lab, job.weight, uniform);
  const double j_free = TrajectoryObjective(*km_, job.nozzle, job.target_lab, job.weight, free);
  EXPECT_LT(j_free, 0.2 * j_uniform) << j_free << " vs " << j_uniform;
  // Delay, planning the hidden steps as the next visible one, also gains from them.
  const double j_delay = TrajectoryObjective(*km_, job.nozzle, job.target_lab, job.weight,
                                             MakeDelayController({})->Plan(job));
  const double j_delay_uniform = TrajectoryObjective(*km_, job.nozzle, job.target_lab, job.weight,
                                                     MakeDelayController({})->Plan(uniform_job));
  EXPECT_LT(j_delay, j_delay_uniform);
  EXPECT_LE(j_free, j_delay);
}

TEST_F(OptimalTest, ObjectiveNeverIncreasesAndResultStaysOnSimplex) {
  const auto p = Sample("astronaut", 48);
  const Mixtures warm = PlainShift(p->job.inverse, p->job.nozzle);
  for (OptimalSolver solver : {OptimalSolver::kGaussNewton, OptimalSolver::kSpg}) {
    OptimalOptions o;
    o.solver = solver;
    o.chunk_steps = 0;
    o.iterations = 40;
    o.tolerance = 0.0;
    OptimalStats stats;
    const Mixtures u = OptimizeCommands(*km_, p->job.nozzle, p->job.target_lab, warm, o, &stats);
    ASSERT_GE(stats.history.size(), 2u);
    EXPECT_NEAR(stats.history.front(), stats.initial_objective, 1e-9 * stats.initial_objective);
    EXPECT_NEAR(stats.history.back(), stats.objective, 1e-9 * stats.objective);
    for (std::size_t k = 1; k < stats.history.size(); ++k)
      EXPECT_LE(stats.history[k], stats.history[k - 1]) << "iteration " << k;
    EXPECT_LT(stats.objective, 0.9 * stats.initial_objective);
    EXPECT_NEAR(Objective(*p, u), stats.objective, 1e-9 * stats.objective);
    ExpectOnSimplex(u, 1e-12);
  }
}

TEST_F(OptimalTest, GaussNewtonReachesLowerObjectiveThanSpgInFewerIterations) {
  const auto p = Sample("coffee", 48);
  const Mixtures warm = PlainShift(p->job.inverse, p->job.nozzle);
  OptimalOptions o;
  o.chunk_steps = 0;
  o.tolerance = 0.0;
  o.iterations = 10;
  const double gn =
      Objective(*p, OptimizeCommands(*km_, p->job.nozzle, p->job.target_lab, warm, o));
  o.solver = OptimalSolver::kSpg;
  o.iterations = 200;
  const double spg =
      Objective(*p, OptimizeCommands(*km_, p->job.nozzle, p->job.target_lab, warm, o));
  EXPECT_LT(gn, spg);
}

TEST_F(OptimalTest, ChunkOverlapFollowsTheForgettingRate) {
  for (double xi : {0.2, 0.6, 0.9}) {
    for (double tol : {1e-3, 1e-6}) {
      const int k = ChunkOverlap(xi, tol);
      EXPECT_LE(std::pow(1.0 - xi, k), tol);
      EXPECT_GT(std::pow(1.0 - xi, k - 1), tol);
    }
  }
  EXPECT_EQ(ChunkOverlap(0.6, 1e-6), 16);  // 0.4^16 = 4.3e-7 <= 1e-6 < 0.4^15 = 1.07e-6
  EXPECT_EQ(ChunkOverlap(1.0, 1e-6), 1);
  EXPECT_THROW(ChunkOverlap(0.6, 0.0), Error);
  EXPECT_THROW(ChunkOverlap(0.0, 1e-6), Error);
}

// Chunked and unsplit optimisation agree, and the chunked result does not depend on threads.
TEST_F(OptimalTest, ChunkedMatchesUnsplitAndIgnoresThreadCount) {
  const auto p = Sample("chelsea", 64);
  const Mixtures warm = PlainShift(p->job.inverse, p->job.nozzle);
  OptimalOptions o;
  o.tolerance = 1e-8;
  o.chunk_steps = 0;
  OptimalStats whole, split1, split2;
  OptimizeCommands(*km_, p->job.nozzle, p->job.target_lab, warm, o, &whole);
  o.chunk_steps = 300;
  o.threads = 1;
  const Mixtures a = OptimizeCommands(*km_, p->job.nozzle, p->job.target_lab, warm, o, &split1);
  o.threads = 2;
  const Mixtures b = OptimizeCommands(*km_, p->job.nozzle, p->job.target_lab, warm, o, &split2);
  EXPECT_EQ(whole.chunks, 1);
  EXPECT_EQ(split1.chunks, (p->path.steps() - 5 + 299) / 300);
  EXPECT_EQ(split1.overlap, 16);
  EXPECT_LT(std::abs(split1.objective - whole.objective), 1e-3 * whole.objective)
      << split1.objective << " vs " << whole.objective;
  EXPECT_EQ(a.w, b.w);
  EXPECT_EQ(split1.objective, split2.objective);
}

// On the bundled samples: optimal beats delay on every metric, and the full optimum is at least
// as good as the receding horizon of 15 pixels, which in turn beats a horizon of 8.
TEST_F(OptimalTest, BeatsDelayOnSamplesAndFullBeatsHorizon) {
  for (const char* name : {"astronaut", "coffee", "chelsea"}) {
    SCOPED_TRACE(name);
    const auto p = Sample(name, 48);
    const Mixtures delay = MakeDelayController({})->Plan(p->job);
    OptimalOptions converged;  // the full optimum, solved to a tight tolerance
    converged.tolerance = 1e-9;
    const Mixtures full = Optimal(converged)->Plan(p->job);
    OptimalOptions h15;
    h15.horizon = 15;
    const Mixtures rh15 = Optimal(h15)->Plan(p->job);
    OptimalOptions h8 = h15;
    h8.horizon = 8;
    const Mixtures rh8 = Optimal(h8)->Plan(p->job);

    const Scores sd = Score(*p, delay), so = Score(*p, full);
    EXPECT_GT(so.psnr, sd.psnr);
    EXPECT_GT(so.ssim, sd.ssim);
    EXPECT_LT(so.de76, sd.de76);
    const double jd = Objective(*p, delay), jf = Objective(*p, full);
    const double j15 = Objective(*p, rh15), j8 = Objective(*p, rh8);
    EXPECT_LT(jf, jd);
    EXPECT_LE(jf, j15) << jf - j15;
    EXPECT_LT(j15, j8);
    EXPECT_LT(j15, jd);
    ExpectOnSimplex(rh15, 1e-12);
  }
}

TEST_F(OptimalTest, FlatColourConvergesAtOnceToTheInGamutMixture) {
  Image image;
  image.width = 32;
  image.height = 24;
  image.rgb.resize(image.Pixels() * 3);
  for (std::size_t i = 0; i < image.Pixels(); ++i) {
    image.rgb[i * 3] = 200;
    image.rgb[i * 3 + 1] = 80;
    image.rgb[i * 3 + 2] = 60;
  }
  auto p = MakePrint(image);
  const std::vector<double> w(p->job.inverse.w.begin(), p->job.inverse.w.begin() + 5);
  for (std::size_t r = 1; r < p->job.inverse.rows(); ++r)
    ASSERT_EQ(std::vector<double>(p->job.inverse.row(r).begin(), p->job.inverse.row(r).end()), w);

  // A nozzle primed with the colour: the shift is already optimal, and the solver stops at once.
  p->job.nozzle.default_mixture = w;
  OptimalOptions o;
  o.chunk_steps = 0;
  OptimalStats stats;
  const Mixtures u = OptimizeCommands(*km_, p->job.nozzle, p->job.target_lab,
                                      PlainShift(p->job.inverse, p->job.nozzle), o, &stats);
  EXPECT_LE(stats.iterations, 2);
  EXPECT_LT(stats.objective, 1e-9 * static_cast<double>(p->path.steps()));
  for (std::size_t r = 0; r < u.rows(); ++r)
    for (int i = 0; i < 5; ++i) ASSERT_NEAR(u.row(r)[i], w[i], 1e-9);

  // From the uniform default mixture: a transient, then exactly the in-gamut mixture.
  p->job.nozzle.default_mixture.clear();
  const Mixtures v = MakeOptimalController({})->Plan(p->job);
  for (std::size_t r = 40; r < v.rows(); ++r)
    for (int i = 0; i < 5; ++i) ASSERT_NEAR(v.row(r)[i], w[i], 1e-6) << "row " << r;
}

TEST_F(OptimalTest, RecedingHorizonRejectsHorizonWithinDelayAndLongHorizonIsFullOptimum) {
  const auto p = Sample("coffee", 32);
  const Mixtures warm = PlainShift(p->job.inverse, p->job.nozzle);
  OptimalOptions o;
  o.horizon = 5;  // = the delay: nothing left to optimise
  EXPECT_THROW(OptimizeCommands(*km_, p->job.nozzle, p->job.target_lab, warm, o), Error);
  o.horizon = 6;
  ExpectOnSimplex(OptimizeCommands(*km_, p->job.nozzle, p->job.target_lab, warm, o), 1e-12);
  // A window over the whole rest of the path, solved well, is the full optimum.
  o.horizon = static_cast<int>(p->path.steps()) + 5;
  o.horizon_iterations = 20;
  o.chunk_steps = 0;
  const double jr =
      Objective(*p, OptimizeCommands(*km_, p->job.nozzle, p->job.target_lab, warm, o));
  o.horizon = 0;
  o.tolerance = 1e-9;
  const double jf =
      Objective(*p, OptimizeCommands(*km_, p->job.nozzle, p->job.target_lab, warm, o));
  EXPECT_NEAR(jr, jf, 1e-4 * jf);
}

TEST_F(OptimalTest, ControllerReportsProgressAndRegisters) {
  const auto p = Sample("chelsea", 32);
  std::vector<double> fractions;
  std::vector<std::string> notes;
  OptimalOptions o;
  o.chunk_steps = 128;
  const Mixtures u = Optimal(o)->Plan(p->job, [&](double f, const std::string& note) {
    fractions.push_back(f);
    notes.push_back(note);
  });
  ExpectOnSimplex(u, 1e-12);
  ASSERT_GE(fractions.size(), 3u);
  EXPECT_TRUE(std::is_sorted(fractions.begin(), fractions.end()));
  EXPECT_DOUBLE_EQ(fractions.back(), 1.0);
  EXPECT_NE(notes.front().find("J "), std::string::npos) << notes.front();
  EXPECT_EQ(MakeOptimalController({})->name(), "optimal");

  // A built-in of the registry, made with the options tree's "optimal" branch, which it records
  // in metrics.json as given.
  ControllerOptions tree;
  tree.optimal = o;
  const std::unique_ptr<Planner> made = MakePlanner("optimal", tree);
  EXPECT_EQ(made->name(), "optimal");
  nlohmann::json metrics;
  made->Describe(metrics);
  EXPECT_EQ(metrics["optimal"], ToJson(o));
  EXPECT_THROW(RegisterController(
                   "optimal", [](const ControllerOptions& c) { return MakeOptimalController(c); }),
               Error);  // the name is taken
}

// Other material counts run other kernel instantiations: gradient and solve on CMY and CMYK.
TEST_F(OptimalTest, OtherMaterialCountsGradientAndSolve) {
  std::mt19937 rng(5);
  for (const std::vector<std::string>& names :
       {std::vector<std::string>{"cyan", "magenta", "yellow"},
        std::vector<std::string>{"cyan", "magenta", "yellow", "black"}}) {
    const KubelkaMunk km(SubsetMaterials(*materials_, names));
    const int n = km.materials();
    const NozzleParams nozzle;
    const std::size_t steps = 40;
    const Mixtures u = RandomMixtures(rng, steps, n, 1.0);
    const Mixtures other = RandomMixtures(rng, steps, n, 0.3);
    std::vector<double> lab(steps * 3);
    km.Lab(std::span<const double>(other.w), std::span<double>(lab));
    const std::vector<float> target(lab.begin(), lab.end());
    Mixtures grad;
    const double j0 = TrajectoryObjective(km, nozzle, target, u, &grad);
    const double h = 1e-6;
    for (std::size_t i = 0; i < (steps - 5) * n; i += 7) {
      Mixtures up = u, down = u;
      up.w[i] += h;
      down.w[i] -= h;
      const double fd = (TrajectoryObjective(km, nozzle, target, up) -
                         TrajectoryObjective(km, nozzle, target, down)) /
                        (2 * h);
      EXPECT_NEAR(grad.w[i], fd, 1e-4 * std::max(std::abs(fd), 1.0)) << n << " materials";
    }
    OptimalOptions o;
    o.chunk_steps = 16;  // several chunks even on this short path
    OptimalStats stats;
    const Mixtures v = OptimizeCommands(km, nozzle, target, u, o, &stats);
    EXPECT_NEAR(stats.initial_objective, j0, 1e-9 * j0);
    EXPECT_LT(stats.objective, 0.5 * j0);
    ExpectOnSimplex(v, 1e-12);
  }
}

// With an instantaneous nozzle (xi 1, no delay) pixels decouple, and every in-gamut target can
// be deposited exactly: the optimum has J = 0, whatever the start.
TEST_F(OptimalTest, InstantaneousNozzleDepositsTargetsExactly) {
  auto p = Sample("astronaut", 24, NozzleParams{1.0, 0, {}});
  Mixtures start(p->job.inverse.rows(), 5);
  std::fill(start.w.begin(), start.w.end(), 0.2);
  OptimalOptions o;
  o.tolerance = 0.0;
  o.iterations = 60;
  OptimalStats stats;
  const Mixtures u = OptimizeCommands(*km_, p->job.nozzle, p->job.target_lab, start, o, &stats);
  EXPECT_GT(stats.initial_objective, 1e5);
  EXPECT_LT(stats.objective, 1e-6 * static_cast<double>(p->path.steps()));
  ExpectOnSimplex(u, 1e-12);
}

// Euclidean projection of `v` onto the probability simplex (sort, threshold: Held, Wolfe and
// Crowder 1974), written here independently of the library's.
std::vector<double> ProjectToSimplex(std::vector<double> v) {
  std::vector<double> s = v;
  std::sort(s.begin(), s.end(), std::greater<>());
  double cumulative = 0, theta = 0;
  for (std::size_t k = 0; k < s.size(); ++k) {
    cumulative += s[k];
    const double t = (cumulative - 1.0) / static_cast<double>(k + 1);
    if (s[k] - t > 0) theta = t;
  }
  for (double& x : v) x = std::max(x - theta, 0.0);
  return v;
}

// Norm of the projected-gradient step |P(u - s g) - u| / s over all rows: zero exactly at a
// point meeting the first-order (KKT) conditions of min J over the product of simplices.
double ProjectedGradientNorm(const Mixtures& u, const Mixtures& g, double s) {
  double sum = 0;
  for (std::size_t r = 0; r < u.rows(); ++r) {
    std::vector<double> step(u.row(r).begin(), u.row(r).end());
    for (std::size_t i = 0; i < step.size(); ++i) step[i] -= s * g.row(r)[i];
    const std::vector<double> p = ProjectToSimplex(step);
    for (std::size_t i = 0; i < p.size(); ++i) sum += std::pow((p[i] - u.row(r)[i]) / s, 2);
  }
  return std::sqrt(sum);
}

// At the solution, the projected gradient vanishes: every row meets the KKT conditions of the
// simplex (the gradient is equal on the materials in use and no smaller on the others), to a
// small fraction of its size at the warm start. Both solvers, run to convergence.
TEST_F(OptimalTest, SolutionMeetsTheProjectedGradientOptimalityCondition) {
  const auto p = Sample("coffee", 16);
  const Mixtures warm = PlainShift(p->job.inverse, p->job.nozzle);
  Mixtures g_warm;
  TrajectoryObjective(*km_, p->job.nozzle, p->job.target_lab, warm, &g_warm);
  double g_max = 0;
  for (double v : g_warm.w) g_max = std::max(g_max, std::abs(v));
  const double s = 1e-2 / g_max;  // a step that moves a mixture by at most 0.01 at the start
  const double r_warm = ProjectedGradientNorm(warm, g_warm, s);
  ASSERT_GT(r_warm, 0);
  for (const auto& [solver, iterations, bound] :
       {std::tuple{OptimalSolver::kGaussNewton, 300, 1e-4},
        std::tuple{OptimalSolver::kSpg, 3000, 3e-2}}) {
    OptimalOptions o;
    o.solver = solver;
    o.chunk_steps = 0;
    o.tolerance = 0;
    o.iterations = iterations;
    const Mixtures u = OptimizeCommands(*km_, p->job.nozzle, p->job.target_lab, warm, o);
    Mixtures g;
    TrajectoryObjective(*km_, p->job.nozzle, p->job.target_lab, u, &g);
    const double r = ProjectedGradientNorm(u, g, s);
    std::printf("projected gradient: %.3g of the warm start's (solver %d)\n", r / r_warm,
                static_cast<int>(solver));
    EXPECT_LT(r, bound * r_warm) << "solver " << static_cast<int>(solver) << ": " << r << " vs "
                                 << r_warm << " at the warm start";
  }
}

TEST(OptimalOptions, JsonRoundTripAndErrors) {
  const OptimalOptions defaults;
  EXPECT_EQ(ToJson(OptimalOptionsFromJson(nlohmann::json::object())), ToJson(defaults));
  const nlohmann::json j = {
      {"solver", "spg"},         {"iterations", 7},  {"tolerance", 1e-3},         {"horizon", 15},
      {"horizon_iterations", 2}, {"chunk_steps", 0}, {"overlap_tolerance", 1e-4}, {"threads", 1}};
  const OptimalOptions o = OptimalOptionsFromJson(j);
  EXPECT_EQ(o.solver, OptimalSolver::kSpg);
  EXPECT_EQ(o.iterations, 7);
  EXPECT_EQ(o.horizon, 15);
  EXPECT_EQ(o.chunk_steps, 0);
  EXPECT_EQ(ToJson(o), j);
  EXPECT_THROW(OptimalOptionsFromJson({{"iteratons", 3}}), Error);
  EXPECT_THROW(OptimalOptionsFromJson({{"solver", "newton"}}), Error);
  EXPECT_THROW(OptimalOptionsFromJson({{"iterations", -1}}), Error);
  EXPECT_THROW(OptimalOptionsFromJson({{"iterations", "many"}}), Error);
  EXPECT_THROW(OptimalOptionsFromJson({{"overlap_tolerance", 1.0}}), Error);
  EXPECT_THROW(OptimalOptionsFromJson(nlohmann::json::array()), Error);
}

TEST_F(OptimalTest, RejectsInconsistentInputs) {
  const auto p = Sample("chelsea", 16);
  const Mixtures warm = PlainShift(p->job.inverse, p->job.nozzle);
  std::vector<float> short_target(p->job.target_lab.begin(), p->job.target_lab.end() - 3);
  EXPECT_THROW(OptimizeCommands(*km_, p->job.nozzle, short_target, warm, {}), Error);
  NozzleParams bad;
  bad.xi = 0.0;
  EXPECT_THROW(OptimizeCommands(*km_, bad, p->job.target_lab, warm, {}), Error);
  EXPECT_THROW(TrajectoryObjective(*km_, p->job.nozzle, short_target, warm), Error);
}

}  // namespace
}  // namespace fusedep
