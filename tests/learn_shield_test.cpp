// The shield of the learned planner (learn/shield.h): its fallback is the delay controller's own
// plan, every chunk it commits is the policy's correction or delay's command from the state the
// plan reached, the plan does not depend on the thread count, and the shielded plan of the shipped
// policy is no worse than delay's on the sums it checks, scored by the printer's simulator, for
// nozzles across the policy's range.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "color/delta_e.h"
#include "control/controller.h"
#include "learn/data.h"
#include "learn/env.h"
#include "learn/policy.h"
#include "learn/shield.h"
#include "print/nozzle.h"
#include "support/run_cli.h"
#include "support/small_gamut.h"
#include "support/temp_dir.h"
#include "util/error.h"

namespace fusedep::learn {
namespace {

class Shield : public testing::SmallGamutTest {};

// A proposal that issues either the inverse mixtures (naive, worse than delay wherever the
// target changes) or delay's own commands, from its own copy of the nozzle state.
class RuleProposal : public Proposal {
 public:
  RuleProposal(const Job& job, bool delay)
      : job_(job), env_(Spec(job), *job.km, job.nozzle, 1), delay_(delay) {}
  static ObservationSpec Spec(const Job& job) {
    ObservationSpec spec;
    spec.materials = job.materials();
    spec.window = 1;
    spec.nozzle_state = false;
    spec.delay = job.nozzle.delay;
    return spec;
  }
  void Start(std::int64_t t, std::int64_t end, std::span<const double> state) override {
    env_.Start(0, {job_.target_lab.data(), job_.inverse.w.data(), job_.steps()}, t, end,
               state.data());
  }
  bool Next(double* u) override {
    const std::int64_t t = env_.step(0);
    if (delay_) {
      env_.DelayCommand(0, u);
    } else {
      std::copy_n(job_.inverse.row(static_cast<std::size_t>(t)).begin(), job_.materials(), u);
    }
    env_.Advance(0, u);
    return delay_;
  }

 private:
  const Job& job_;
  BatchEnv env_;
  bool delay_;
};

ProposalFactory Rule(const Job& job, bool delay) {
  return [&job, delay] { return std::unique_ptr<Proposal>(new RuleProposal(job, delay)); };
}

struct Sums {
  double sum = 0, squared = 0;
};

// The plan's colour errors through the printer's model (print/nozzle.h), not the shield's
// environment, each step's weighted by the job's weight.
Sums Score(const KubelkaMunk& km, const Job& job, const Mixtures& u) {
  const Mixtures m = NozzleForward(job.nozzle, u);
  Sums s;
  for (std::size_t t = 0; t < m.rows(); ++t) {
    const double e = color::DeltaE76(
        km.Lab(m.row(t).data()),
        {job.target_lab[t * 3], job.target_lab[t * 3 + 1], job.target_lab[t * 3 + 2]});
    s.sum += job.weight[t] * e;
    s.squared += job.weight[t] * e * e;
  }
  return s;
}

NozzleParams Nozzle(double xi, int delay) {
  return {.xi = xi, .delay = delay, .default_mixture = {}};
}

TEST_F(Shield, FallsBackToTheDelayControllersPlan) {
  const Image image = ProceduralImage(7100001, 40, 24);
  for (const auto& [xi, delay] : {std::pair{0.6, 5}, {0.3, 2}, {0.9, 0}}) {
    const auto mapped = testing::MapJob(*gamut_, *km_, image, Nozzle(xi, delay));
    const Job& job = mapped->job;
    const Mixtures rule = MakeController("delay")->Plan(job);
    // Delay proposed: every chunk identical, the plan delay's bit for bit.
    ShieldStats stats;
    const Mixtures echoed = learn::Shield(job, Rule(job, true), {}, &stats);
    EXPECT_EQ(echoed.w, rule.w) << "xi " << xi << " n " << delay;
    EXPECT_EQ(stats.identical, stats.chunks);
    // Naive proposed: replaced wherever it would be worse; the plan is delay's.
    ShieldOptions options;
    options.chunk = 16;
    const Mixtures shielded = learn::Shield(job, Rule(job, false), options, &stats);
    EXPECT_GT(stats.replaced, 0);
    ASSERT_EQ(shielded.w.size(), rule.w.size());
    for (std::size_t i = 0; i < rule.w.size(); ++i)
      ASSERT_NEAR(shielded.w[i], rule.w[i], 1e-9) << "xi " << xi << " n " << delay << " at " << i;
  }
}

// Each committed chunk is, bit for bit, the policy's correction (its traced actions applied to
// delay's command, as the policy's environment applies them) or delay's command, from the state
// the plan reached at the chunk's start; both kinds occur; and the plan is the same on 1, 2 or 3
// threads (parts shielded from guessed states, then repaired).
TEST_F(Shield, CommitsThePolicysOrDelaysChunkFromTheTrueState) {
  const Policy policy = LoadPolicy(DefaultPolicyPath());
  const NozzleParams nozzle = Nozzle(0.6, 5);
  const auto mapped = testing::MapJob(*gamut_, *km_, ProceduralImage(7100010, 48, 32), nozzle);
  const Job& job = mapped->job;
  PolicyTrace trace;
  const Mixtures learned =
      policy.Commands(job.target_lab, job.inverse, *km_, nozzle, {}, nullptr, &trace);
  ShieldOptions options;
  options.chunk = 24;
  ShieldStats stats;
  const Mixtures plan = ShieldPolicy(job, policy, learned, trace, options, &stats);
  EXPECT_GT(stats.kept - stats.identical, 0)
      << stats.chunks << " chunks, " << stats.kept << " kept, " << stats.identical << " identical, "
      << stats.replaced << " replaced";
  EXPECT_GT(stats.replaced, 0);
  EXPECT_EQ(stats.kept + stats.replaced, stats.chunks);
  std::int64_t repaired = 0;
  for (const int threads : {2, 3, 5}) {
    ShieldOptions parallel = options;
    parallel.threads = threads;
    parallel.warmup = threads == 5 ? 0 : 4;  // without warm-up every part starts off the truth
    ShieldStats st;
    EXPECT_EQ(ShieldPolicy(job, policy, learned, trace, parallel, &st).w, plan.w) << threads;
    repaired += st.rerun_chunks;
  }
  EXPECT_GT(repaired, 0);  // some part's guessed start state was not the true one

  const int n = km_->materials();
  const Sequence seq{job.target_lab.data(), job.inverse.w.data(), job.steps()};
  BatchEnv corrected(policy.info().observation, *km_, nozzle, 1);
  corrected.SetMeanCommand(policy.Sigma());
  BatchEnv truth(RuleProposal::Spec(job), *km_, nozzle, 1);
  BatchEnv rule(RuleProposal::Spec(job), *km_, nozzle, 1);
  truth.Start(0, seq, 0, job.steps());
  std::vector<double> padded(static_cast<std::size_t>(corrected.state_size()), 0.0);
  std::vector<double> u(n);
  int policy_chunks = 0;
  for (std::int64_t a = 0; a < job.steps(); a += options.chunk) {
    const std::int64_t b = std::min(job.steps(), a + options.chunk);
    const auto s = truth.state(0);
    std::copy(s.begin(), s.end(), padded.begin());
    corrected.Start(0, seq, a, b, padded.data());
    rule.Start(0, seq, a, b, s.data());
    bool is_policy = true, is_delay = true;
    for (std::int64_t t = a; t < b; ++t) {
      const double* want = plan.row(static_cast<std::size_t>(t)).data();
      corrected.Step(trace.actions.data() + t * n, u.data(), nullptr, nullptr);
      is_policy = is_policy && std::memcmp(u.data(), want, sizeof(double) * n) == 0;
      rule.DelayCommand(0, u.data());
      is_delay = is_delay && std::memcmp(u.data(), want, sizeof(double) * n) == 0;
      rule.Advance(0, u.data());
      truth.Advance(0, want);
    }
    EXPECT_TRUE(is_policy || is_delay) << "chunk at step " << a;
    policy_chunks += is_policy && !is_delay ? 1 : 0;
  }
  EXPECT_GT(policy_chunks, 0);
}

TEST_F(Shield, ShippedPolicyShieldedIsNoWorseThanDelay) {
  const Policy policy = LoadPolicy(DefaultPolicyPath());
  int compared = 0, better = 0;
  for (const std::uint64_t seed : {7100003u, 7100004u, 7100005u})
    for (const auto& [xi, delay] : {std::pair{0.3, 2}, {0.6, 5}, {0.9, 8}}) {
      const NozzleParams nozzle = Nozzle(xi, delay);
      const auto mapped = testing::MapJob(*gamut_, *km_, ProceduralImage(seed, 48, 32), nozzle);
      const Job& job = mapped->job;
      PolicyTrace trace;
      const Mixtures learned =
          policy.Commands(job.target_lab, job.inverse, *km_, nozzle, {}, nullptr, &trace);
      const Sums shielded = Score(*km_, job, ShieldPolicy(job, policy, learned, trace));
      const Sums rule = Score(*km_, job, MakeController("delay")->Plan(job));
      const std::string where = "seed " + std::to_string(seed) + " xi " + std::to_string(xi) +
                                " n " + std::to_string(delay);
      EXPECT_LE(shielded.sum, rule.sum * (1 + 1e-6)) << where;
      EXPECT_LE(shielded.squared, rule.squared * (1 + 1e-6)) << where;
      ++compared;
      better += shielded.squared < rule.squared * 0.99 ? 1 : 0;
    }
  // The shield does not just return delay's plan: the policy improves most prints.
  EXPECT_GE(better, compared / 2);
}

// A job with steps that do not count (travel, hidden faces): planned on the job with those steps
// filled from the next visible one (as the learned planner does), the shield's fallback is the
// delay controller's plan of the weighted job, and the shielded policy is no worse than it on the
// weighted sums.
TEST_F(Shield, OnAWeightedJobItsDelayIsTheDelayControllers) {
  const Policy policy = LoadPolicy(DefaultPolicyPath());
  const NozzleParams nozzle = Nozzle(0.6, 5);
  const auto mapped = testing::MapJob(*gamut_, *km_, ProceduralImage(7100011, 48, 32), nozzle);
  Job job = mapped->job;
  for (std::int64_t t = 0; t < job.steps(); ++t)
    job.weight[static_cast<std::size_t>(t)] = t % 40 < 12 ? 0.0f : t % 40 < 30 ? 1.0f : 0.5f;
  Job filled;
  ASSERT_TRUE(FillUncountedSteps(job, filled));
  const Mixtures rule = MakeController("delay")->Plan(job);
  const Mixtures fallback = learn::Shield(filled, Rule(filled, false));
  ASSERT_EQ(fallback.w.size(), rule.w.size());
  for (std::size_t i = 0; i < rule.w.size(); ++i) ASSERT_NEAR(fallback.w[i], rule.w[i], 1e-9) << i;
  PolicyTrace trace;
  const Mixtures learned =
      policy.Commands(filled.target_lab, filled.inverse, *km_, nozzle, {}, nullptr, &trace);
  const Sums shielded = Score(*km_, job, ShieldPolicy(filled, policy, learned, trace));
  const Sums delay = Score(*km_, job, rule);
  EXPECT_LE(shielded.sum, delay.sum * (1 + 1e-6));
  EXPECT_LE(shielded.squared, delay.squared * (1 + 1e-6));
}

TEST_F(Shield, RejectsBadOptionsAndMismatchedPlans) {
  const NozzleParams nozzle = Nozzle(0.6, 5);
  const auto mapped = testing::MapJob(*gamut_, *km_, ProceduralImage(7100006, 16, 12), nozzle);
  const Job& job = mapped->job;
  const Policy policy = LoadPolicy(DefaultPolicyPath());
  PolicyTrace trace;
  const Mixtures learned =
      policy.Commands(job.target_lab, job.inverse, *km_, nozzle, {}, nullptr, &trace);
  ShieldOptions zero;
  zero.chunk = 0;
  EXPECT_THROW(ShieldPolicy(job, policy, learned, trace, zero), Error);
  Mixtures short_plan(static_cast<std::size_t>(job.steps() - 1), job.materials());
  EXPECT_THROW(ShieldPolicy(job, policy, short_plan, trace), Error);
  PolicyTrace short_trace = trace;
  short_trace.actions.pop_back();
  EXPECT_THROW(ShieldPolicy(job, policy, learned, short_trace), Error);
  NozzleParams outside = nozzle;
  outside.xi = 0.99;  // outside the policy's range
  Job foreign = job;
  foreign.nozzle = outside;
  EXPECT_THROW(ShieldPolicy(foreign, policy, learned, trace), Error);
  EXPECT_THROW(ControllerOptionsFromJson(nlohmann::json::parse(R"({"learned": {"chunk": 0}})")),
               Error);
  EXPECT_THROW(
      ControllerOptionsFromJson(nlohmann::json::parse(R"({"learned": {"shelid": false}})")), Error);
  const ControllerOptions o =
      ControllerOptionsFromJson(nlohmann::json::parse(R"({"learned": {"shield": false}})"));
  EXPECT_FALSE(o.learned.shield);
  EXPECT_FALSE(ControllerOptionsFromJson(ToJson(o)).learned.shield);
}

// The planner through the command line: shielded, learned is no worse than delay on the
// bundled samples' PSNR and mean DeltaE76; --no-shield gives a different, unchecked plan.
TEST(ShieldCli, LearnedIsShieldedUnlessAskedNotTo) {
  testing::TempDir dir;
  const std::filesystem::path images = dir.path() / "images";
  std::filesystem::create_directories(images);
  for (const char* name : {"coffee.png", "chelsea.png"})
    std::filesystem::copy_file(
        std::filesystem::path(FUSEDEP_SOURCE_DIR) / "data" / "samples" / name, images / name);
  const std::string env = "FUSEDEP_CACHE_DIR=" + testing::Quote((dir.path() / "cache").string());
  auto eval = [&](const std::string& out, const std::string& extra) {
    const testing::CliResult r =
        testing::RunFusedep("eval --images " + testing::Quote(images.string()) +
                                " --controllers learned,delay --lut-grid 9 --width 48 -o " +
                                testing::Quote((dir.path() / out).string()) + " " + extra,
                            env);
    EXPECT_EQ(r.status, 0) << r.output;
    std::ifstream in(dir.path() / out / "results.json");
    return nlohmann::json::parse(in);
  };
  const nlohmann::json on = eval("on", ""), off = eval("off", "--no-shield");
  ASSERT_EQ(on["images"].size(), 2u);
  bool differs = false;
  for (std::size_t i = 0; i < 2; ++i) {
    const auto& r = on["images"][i]["results"];
    EXPECT_GE(r["learned"]["psnr"].get<double>(), r["delay"]["psnr"].get<double>()) << i;
    EXPECT_LE(r["learned"]["de76"].get<double>(), r["delay"]["de76"].get<double>()) << i;
    differs = differs || off["images"][i]["results"]["learned"]["de76"].get<double>() !=
                             r["learned"]["de76"].get<double>();
  }
  EXPECT_TRUE(differs);
}

}  // namespace
}  // namespace fusedep::learn
