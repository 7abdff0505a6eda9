// Tests for the controller interface, the factory and registry, and the naive and delay rules.
#include "control/controller.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <numbers>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

#include "color/gamut.h"
#include "color/materials.h"
#include "control/optimal.h"
#include "eval/metrics.h"
#include "print/simulate.h"
#include "support/small_gamut.h"
#include "util/error.h"

namespace fusedep {
namespace {

namespace fs = std::filesystem;

// A job from a bundled sample at `width` px, with its path kept alive alongside.
using SampleJob = testing::MappedJob;

class ControllerTest : public testing::SmallGamutTest {
 protected:
  static std::unique_ptr<SampleJob> Sample(const std::string& name, int width,
                                           const NozzleParams& nozzle = {}) {
    return testing::MapJob(*gamut_, *km_, testing::SampleImage(name, width), nozzle);
  }
};

struct Scores {
  double psnr, ssim, de76;
};

Scores Score(const SampleJob& s, const Mixtures& u) {
  const Canvas c = Simulate(s.path, u, *s.job.km, s.job.nozzle);
  return {Psnr(c.srgb, s.mapped.srgb), Ssim(c.srgb, s.mapped.srgb, c.width, c.height),
          MeanDeltaE76(c.srgb, s.mapped.srgb)};
}

// The plain shift written out: u_t = inverse_{min(t + n, T - 1)}.
Mixtures PlainShiftReference(const Job& job) {
  const std::size_t steps = job.inverse.rows();
  const int n = job.inverse.materials;
  Mixtures u(steps, n);
  for (std::size_t t = 0; t < steps; ++t) {
    const std::size_t src = std::min(steps - 1, t + static_cast<std::size_t>(job.nozzle.delay));
    for (int i = 0; i < n; ++i) u.w[t * n + i] = job.inverse.w[src * n + i];
  }
  return u;
}

// A test controller: a constant uniform mixture.
class Constant : public Controller {
 public:
  std::string name() const override { return "test-constant"; }

 protected:
  Mixtures DoPlan(const Job& job, const ControllerProgressFn&) override {
    Mixtures u(static_cast<std::size_t>(job.steps()), job.materials());
    std::fill(u.w.begin(), u.w.end(), 1.0 / job.materials());
    return u;
  }
};

// A broken one: one row short.
class Short : public Controller {
 public:
  std::string name() const override { return "test-short"; }

 protected:
  Mixtures DoPlan(const Job& job, const ControllerProgressFn&) override {
    Mixtures u = job.inverse;
    u.w.resize(u.w.size() - static_cast<std::size_t>(u.materials));
    return u;
  }
};

TEST(ControllerFactory, MakesTheBuiltInsByName) {
  const std::vector<std::string> names = ControllerNames();
  EXPECT_TRUE(std::is_sorted(names.begin(), names.end()));
  for (const char* name : {"naive", "delay"}) {
    EXPECT_NE(std::find(names.begin(), names.end(), name), names.end()) << name;
    const auto c = MakeController(name);
    ASSERT_NE(c, nullptr);
    EXPECT_EQ(c->name(), name);
  }
}

TEST(ControllerFactory, UnknownNameListsTheValidOnes) {
  try {
    MakeController("deley");
    FAIL() << "no error for an unknown controller";
  } catch (const Error& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find("deley"), std::string::npos) << what;
    for (const std::string& name : ControllerNames())
      EXPECT_NE(what.find(name), std::string::npos) << name << " missing from: " << what;
  }
  EXPECT_THROW(MakeController(""), Error);
  EXPECT_THROW(MakeController("Naive"), Error);  // names are exact
  // A controller DESIGN.md names but this build lacks says so (or is there, once registered).
  for (const char* planned : {"optimal", "learned", "sublayer"}) {
    const std::vector<std::string> names = ControllerNames();
    if (std::find(names.begin(), names.end(), planned) != names.end()) continue;
    try {
      MakeController(planned);
      FAIL() << planned;
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find("not available"), std::string::npos) << e.what();
    }
  }
}

TEST(ControllerFactory, RegistryAddsControllersAndRefusesClashes) {
  RegisterController("test-constant", [](const ControllerOptions&) {
    return std::unique_ptr<Controller>(new Constant);
  });
  const std::vector<std::string> names = ControllerNames();
  EXPECT_NE(std::find(names.begin(), names.end(), "test-constant"), names.end());
  EXPECT_TRUE(std::is_sorted(names.begin(), names.end()));
  EXPECT_EQ(MakeController("test-constant")->name(), "test-constant");
  const auto make = [](const ControllerOptions&) {
    return std::unique_ptr<Controller>(new Constant);
  };
  EXPECT_THROW(RegisterController("test-constant", make), Error);  // taken
  EXPECT_THROW(RegisterController("naive", make), Error);          // built-in
  EXPECT_THROW(RegisterController("", make), Error);
  EXPECT_THROW(RegisterController("test-empty", ControllerFactory{}), Error);
  RegisterController("test-null",
                     [](const ControllerOptions&) { return std::unique_ptr<Controller>(); });
  EXPECT_THROW(MakeController("test-null"), Error);
}

TEST(ControllerOptions, JsonRoundTripDefaultsAndErrors) {
  const ControllerOptions defaults;
  EXPECT_EQ(defaults.threads, 0);
  EXPECT_EQ(defaults.delay.feedback, 1.0);
  EXPECT_TRUE(defaults.policy.empty());
  const nlohmann::json empty = nlohmann::json::object();
  const ControllerOptions from_empty = ControllerOptionsFromJson(empty);
  EXPECT_EQ(ToJson(from_empty), ToJson(defaults));

  nlohmann::json j = {{"threads", 3},
                      {"policy", "p.pt"},
                      {"learned", {{"shield", false}, {"chunk", 16}, {"lookahead", 7}}},
                      {"delay", {{"feedback", 0.25}}},
                      {"optimal", {{"iterations", 9}, {"solver", "spg"}}}};
  const ControllerOptions o = ControllerOptionsFromJson(j);
  EXPECT_EQ(o.threads, 3);
  EXPECT_EQ(o.policy, "p.pt");
  EXPECT_FALSE(o.learned.shield);
  EXPECT_EQ(o.learned.chunk, 16);
  EXPECT_EQ(o.learned.lookahead, 7);
  EXPECT_TRUE(defaults.learned.shield);
  EXPECT_EQ(o.delay.feedback, 0.25);
  EXPECT_EQ(o.optimal.iterations, 9);  // the optimal branch of the one tree
  EXPECT_EQ(o.optimal.solver, OptimalSolver::kSpg);
  j["optimal"] = ToJson(o.optimal);  // every key written, the rest at their defaults
  EXPECT_EQ(ToJson(o), j);
  EXPECT_EQ(ToJson(ControllerOptionsFromJson(ToJson(o))), j);
  EXPECT_THROW(ControllerOptionsFromJson({{"optimal", {{"iteration", 9}}}}), Error);  // typo
  EXPECT_THROW(ControllerOptionsFromJson({{"optimal", {{"tolerance", -1}}}}), Error);

  EXPECT_THROW(ControllerOptionsFromJson({{"thread", 1}}), Error);  // typo
  EXPECT_THROW(ControllerOptionsFromJson({{"delay", {{"feedbak", 1}}}}), Error);
  EXPECT_THROW(ControllerOptionsFromJson({{"threads", "two"}}), Error);  // type
  EXPECT_THROW(ControllerOptionsFromJson({{"delay", 1}}), Error);
  EXPECT_THROW(ControllerOptionsFromJson({{"delay", {{"feedback", 1.5}}}}), Error);  // range
  EXPECT_THROW(ControllerOptionsFromJson({{"threads", -1}}), Error);
  EXPECT_THROW(ControllerOptionsFromJson(nlohmann::json::array()), Error);
  ControllerOptions bad;
  bad.delay.feedback = -0.1;
  EXPECT_THROW(MakeController("delay", bad), Error);
}

TEST_F(ControllerTest, PlanRejectsIncompleteJobsAndBrokenOutput) {
  auto s = Sample("coffee", 24);
  Job short_weight = s->job;
  short_weight.weight.pop_back();
  EXPECT_THROW(MakeController("naive")->Plan(short_weight), Error);
  for (const float bad : {-1.0f, NAN, INFINITY}) {
    Job bad_weight = s->job;
    bad_weight.weight[3] = bad;
    EXPECT_THROW(MakeController("delay")->Plan(bad_weight), Error) << bad;
  }
  Job no_km = s->job;
  no_km.km = nullptr;
  EXPECT_THROW(MakeController("naive")->Plan(no_km), Error);
  Job short_lab = s->job;
  short_lab.target_lab.pop_back();
  EXPECT_THROW(MakeController("delay")->Plan(short_lab), Error);
  Job short_inverse = s->job;
  short_inverse.inverse.w.resize(short_inverse.inverse.w.size() - 5);
  EXPECT_THROW(MakeController("delay")->Plan(short_inverse), Error);
  Job bad_nozzle = s->job;
  bad_nozzle.nozzle.xi = 1.5;
  EXPECT_THROW(MakeController("delay")->Plan(bad_nozzle), Error);
  Short broken;  // the contract is checked for every controller; breaking it is a bug
  EXPECT_THROW(broken.Plan(s->job), std::logic_error);
  // The command checker itself.
  Mixtures u = s->job.inverse;
  EXPECT_NO_THROW(ValidateCommands(s->job, u));
  u.w[7] += 0.01;  // a row no longer sums to 1
  EXPECT_THROW(ValidateCommands(s->job, u), Error);
  u = s->job.inverse;
  u.w[3] = -0.5;
  u.w[4] += 0.5;
  EXPECT_THROW(ValidateCommands(s->job, u), Error);
  u = s->job.inverse;
  u.w[0] = NAN;
  EXPECT_THROW(ValidateCommands(s->job, u), Error);
}

// A planner's result scaled by `factor` (its rows then sum to `factor`).
class Scaled : public Controller {
 public:
  explicit Scaled(double factor) : factor_(factor) {}
  std::string name() const override { return "test-scaled"; }

 protected:
  Mixtures DoPlan(const Job& job, const ControllerProgressFn&) override {
    Mixtures u = job.inverse;
    for (double& w : u.w) w *= factor_;
    return u;
  }

 private:
  double factor_;
};

// `paint --step-volume 0.0005` stopped with "error: commands: step 352616 sums to
// 1.000000001728822, not 1": a planner's rounding (a deadbeat divided by a xi of 1e-4) shown as
// the user's error. Rounding is put back on the simplex; a real departure is an internal error.
TEST_F(ControllerTest, PlanRoundsArithmeticDriftAndCallsABrokenContractABug) {
  auto s = Sample("coffee", 24);
  Scaled drift(1.000000001728822);
  const Mixtures u = drift.Plan(s->job);
  for (std::size_t t = 0; t < u.rows(); ++t) {
    double sum = 0;
    for (int i = 0; i < u.materials; ++i) sum += u.row(t)[i];
    ASSERT_NEAR(sum, 1.0, 1e-15) << t;
    for (int i = 0; i < u.materials; ++i)  // the mix itself is unchanged to 2e-9
      EXPECT_NEAR(u.row(t)[i], s->job.inverse.row(t)[i], 2e-9);
  }
  Scaled within(1 + 5e-10);  // inside ValidateCommands' tolerance: left exactly as planned
  EXPECT_EQ(within.Plan(s->job).w[3], s->job.inverse.w[3] * (1 + 5e-10));
  Scaled off(1.01);
  EXPECT_THROW(off.Plan(s->job), std::logic_error);
  try {
    off.Plan(s->job);
  } catch (const Error&) {
    ADD_FAILURE() << "a planner's broken contract is reported as the user's error";
  } catch (const std::logic_error& e) {
    EXPECT_NE(std::string(e.what()).find("planner 'test-scaled'"), std::string::npos) << e.what();
  }
}

TEST_F(ControllerTest, EveryControllerReturnsTRowsOnTheSimplex) {
  // Every library planner whose plan is a command sequence, optimal included ("learned" registers
  // itself from the learning layer and is checked by cli_regression_test; the sublayer planners
  // plan strata).
  auto registered = [](const std::string& name) {
    const std::vector<std::string> names = ControllerNames();
    return std::find(names.begin(), names.end(), name) != names.end();
  };
  for (const char* name : {"naive", "delay", "optimal"}) ASSERT_TRUE(registered(name)) << name;
  auto s = Sample("chelsea", 40);
  for (const NozzleParams& nozzle :
       {NozzleParams{}, NozzleParams{0.3, 11, {}}, NozzleParams{1.0, 0, {}}}) {
    s->job.nozzle = nozzle;
    for (const std::string& name : ControllerNames()) {
      if (name == "test-null") continue;  // the registry test's deliberately broken factory
      if (name.rfind("sublayer", 0) == 0) continue;  // strata, not commands
      const Mixtures u = MakeController(name)->Plan(s->job);
      ASSERT_EQ(u.materials, 5) << name;
      ASSERT_EQ(static_cast<std::int64_t>(u.rows()), s->job.steps()) << name;
      for (std::size_t t = 0; t < u.rows(); ++t) {
        double sum = 0;
        for (int i = 0; i < 5; ++i) {
          ASSERT_GE(u.w[t * 5 + i], 0.0) << name << " step " << t;
          sum += u.w[t * 5 + i];
        }
        ASSERT_NEAR(sum, 1.0, 1e-9) << name << " step " << t;
      }
    }
  }
}

TEST_F(ControllerTest, NaiveIsExactOnAnInstantNozzle) {
  NozzleParams instant;
  instant.xi = 1.0;
  instant.delay = 0;
  auto s = Sample("astronaut", 48, instant);
  const Mixtures u = MakeController("naive")->Plan(s->job);
  EXPECT_EQ(u.w, s->job.inverse.w);
  const Canvas c = Simulate(s->path, u, *km_, instant);
  double worst = 0;
  for (std::size_t i = 0; i < c.lab.size(); ++i)
    worst = std::max(worst, double(std::abs(c.lab[i] - s->mapped.lab[i])));
  EXPECT_LE(worst, 2e-5);  // the target colours, to float rounding
  EXPECT_EQ(QuantizeSrgb(c.srgb, c.width, c.height).rgb,
            QuantizeSrgb(s->mapped.srgb, c.width, c.height).rgb);
}

TEST_F(ControllerTest, DelayEqualsNaiveWithoutDelayOrMemory) {
  NozzleParams instant;
  instant.xi = 1.0;
  instant.delay = 0;
  auto s = Sample("coffee", 48, instant);
  EXPECT_EQ(MakeController("delay")->Plan(s->job).w, MakeController("naive")->Plan(s->job).w);
}

TEST_F(ControllerTest, DelayWithoutFeedbackIsThePlainShift) {
  ControllerOptions o;
  o.delay.feedback = 0.0;
  for (const int delay : {0, 5, 17}) {
    NozzleParams p;
    p.delay = delay;
    auto s = Sample("chelsea", 32, p);
    const Mixtures u = MakeController("delay", o)->Plan(s->job);
    EXPECT_EQ(u.w, PlainShiftReference(s->job).w) << "delay " << delay;
  }
}

TEST_F(ControllerTest, DelayIsDeadbeatWhereTheTargetChangesSlowly) {
  // Inverse mixtures drifting slowly from near the nozzle's default (every share >= 0.05, each
  // step moving by at most 0.002), so the deadbeat command stays on the simplex throughout: the
  // deposit then equals the target mixture exactly at every pixel the commands reach.
  const Path path = Path::Serpentine(60, 20);
  const std::size_t steps = static_cast<std::size_t>(path.steps());
  Job job;
  job.km = km_;
  job.nozzle.xi = 0.6;
  job.nozzle.delay = 5;
  job.nozzle.default_mixture = {0.3, 0.1, 0.2, 0.15, 0.25};
  job.inverse = Mixtures(steps, 5);
  for (std::size_t t = 0; t < steps; ++t) {
    const double phase = 2.0 * std::numbers::pi * static_cast<double>(t) / 900.0;
    double* w = &job.inverse.w[t * 5];
    w[0] = 0.3 + 0.1 * std::sin(phase);
    w[1] = 0.1 + 0.05 * std::sin(2 * phase);
    w[2] = 0.2 - 0.1 * std::sin(phase);
    w[3] = 0.15 - 0.05 * std::sin(2 * phase);
    w[4] = 0.25;
  }
  job.target_lab.resize(steps * 3);
  job.weight.assign(steps, 1.0f);
  std::vector<float> srgb(steps * 3);
  MixtureColors(*km_, job.inverse.w, srgb, job.target_lab);
  const Mixtures u = MakeController("delay")->Plan(job);
  const Mixtures m = NozzleForward(job.nozzle, u);
  for (std::size_t t = static_cast<std::size_t>(job.nozzle.delay); t < steps; ++t)
    for (int i = 0; i < 5; ++i)
      ASSERT_NEAR(m.w[t * 5 + i], job.inverse.w[t * 5 + i], 1e-12) << "step " << t;
  // The plain shift only lags behind.
  const Mixtures lag = NozzleForward(job.nozzle, PlainShiftReference(job));
  double worst = 0;
  for (std::size_t t = 5; t < steps; ++t)
    worst = std::max(worst, std::abs(lag.w[t * 5] - job.inverse.w[t * 5]));
  EXPECT_GT(worst, 1e-4);
  // Commands that reach no pixel repeat the last inverse.
  for (std::size_t t = steps - 5; t < steps; ++t)
    for (int i = 0; i < 5; ++i) EXPECT_EQ(u.w[t * 5 + i], job.inverse.w[(steps - 1) * 5 + i]);
}

TEST_F(ControllerTest, DelayBeatsNaiveAndThePlainShiftOnTheSamples) {
  ControllerOptions shift_options;
  shift_options.delay.feedback = 0.0;
  for (const char* name : {"astronaut", "coffee", "chelsea"}) {
    auto s = Sample(name, 64);  // the paper's nozzle: xi 0.6, n 5
    const Scores naive = Score(*s, MakeController("naive")->Plan(s->job));
    const Scores shift = Score(*s, MakeController("delay", shift_options)->Plan(s->job));
    const Scores delay = Score(*s, MakeController("delay")->Plan(s->job));
    EXPECT_GT(delay.psnr, naive.psnr + 3.0) << name;
    EXPECT_GT(delay.ssim, naive.ssim) << name;
    EXPECT_LT(delay.de76, naive.de76) << name;
    EXPECT_GT(delay.psnr, shift.psnr) << name;
    EXPECT_GT(delay.ssim, shift.ssim) << name;
    EXPECT_LT(delay.de76, shift.de76) << name;
  }
}

// Naive and delay ignore the colour of steps of weight 0: such a step is planned as the next step
// that counts, so the mix moves towards it while nothing is seen.
TEST_F(ControllerTest, NaiveAndDelayPlanUncountedStepsAsTheNextCountedOne) {
  auto s = Sample("coffee", 20);
  Job filled;
  EXPECT_FALSE(FillUncountedSteps(s->job, filled));  // every pixel of an image counts
  Job job = s->job;
  const std::int64_t steps = job.steps();
  for (std::int64_t t = 0; t < steps; ++t)
    if (t % 10 >= 6 || t >= steps - 3) job.weight[t] = 0.0f;  // runs of 4, and the last 3
  ASSERT_TRUE(FillUncountedSteps(job, filled));
  const Mixtures naive = MakeController("naive")->Plan(job);
  std::int64_t last = steps - 1;  // the last step that counts
  while (job.weight[last] == 0.0f) --last;
  for (std::int64_t t = 0; t < steps; ++t) {
    std::int64_t source = t;  // the step whose inverse naive issues at t
    while (source < steps && job.weight[source] == 0.0f) ++source;
    if (source == steps) source = last;  // past the last counted step: that step
    for (int i = 0; i < 5; ++i)
      ASSERT_EQ(naive.w[t * 5 + i], job.inverse.w[source * 5 + i]) << "step " << t;
    for (int c = 0; c < 3; ++c)
      ASSERT_EQ(filled.target_lab[t * 3 + c], job.target_lab[source * 3 + c]) << "step " << t;
  }
  // Delay plans the filled job; its commands change only where the weights do.
  const Mixtures delay = MakeController("delay")->Plan(job);
  EXPECT_EQ(delay.w, MakeController("delay")->Plan(filled).w);
  EXPECT_NE(delay.w, MakeController("delay")->Plan(s->job).w);
  // Nothing counts: any plan is as good, and the targets are kept.
  Job none = s->job;
  std::fill(none.weight.begin(), none.weight.end(), 0.0f);
  EXPECT_EQ(MakeController("naive")->Plan(none).w, none.inverse.w);
}

}  // namespace
}  // namespace fusedep
