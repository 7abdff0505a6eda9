// The "learned" planner: a trained policy (learn/policy.h) run causally along the path. It
// registers itself with the planner registry when the learning layer is linked in (the fusedep
// program links the whole layer, so this file's registration is never dropped).
//
// The policy sees the targets ahead and the nozzle state, not the job's weights (a policy trained
// with weights would need them in its state): as naive and delay do, it plans a step of weight 0
// as the next step that counts (FillUncountedSteps), so a hidden step prepares the next visible
// one. Its plan then goes through the shield (learn/shield.h, on unless options.learned.shield is
// off): chunk by chunk, through the model, it is kept where it is no worse than the delay rule's
// and replaced by delay's where it would be worse; the shield weighs each step's error by the
// job's weight, and its delay is the delay controller's own plan of the job.
#include <fmt/format.h>

#include <cmath>
#include <filesystem>

#include "control/controller.h"
#include "learn/policy.h"
#include "learn/shield.h"

namespace fusedep::learn {
namespace {

// The policy (ControllerOptions::policy, else the bundled default) produces every command of the
// path; the policy checks that it suits the materials and nozzle.
class LearnedController : public Controller {
 public:
  explicit LearnedController(const ControllerOptions& options)
      : policy_(LoadPolicy(options.policy.empty() ? DefaultPolicyPath()
                                                  : std::filesystem::path(options.policy))),
        threads_(options.threads),
        learned_(options.learned) {}
  std::string name() const override { return "learned"; }

 protected:
  Mixtures DoPlan(const Job& given, const ControllerProgressFn& progress) override {
    Job filled;
    const Job& job = FillUncountedSteps(given, filled) ? filled : given;
    policy_.CheckCompatible(job.materials(), job.nozzle);
    PolicyRunOptions run;
    run.threads = threads_;
    if (progress) progress(0.0, "");
    PolicyTrace trace;
    Mixtures u = policy_.Commands(job.target_lab, job.inverse, *job.km, job.nozzle, run, nullptr,
                                  learned_.shield ? &trace : nullptr);
    if (!learned_.shield) {
      if (progress) progress(1.0, "");
      return u;
    }
    if (progress) progress(0.5, "shield");
    ShieldOptions shield;
    shield.chunk = learned_.chunk;
    shield.lookahead = learned_.lookahead;
    shield.threads = threads_;
    Mixtures shielded = ShieldPolicy(job, policy_, u, trace, shield);
    if (progress) progress(1.0, "");
    return shielded;
  }

  std::vector<std::string> Warnings(const Job& job) const override {
    // A policy with nozzle inputs drives any nozzle of its range (CheckCompatible refuses others).
    if (policy_.info().observation.nozzle_inputs) return {};
    if (std::abs(policy_.info().xi - job.nozzle.xi) <= 1e-9) return {};
    return {fmt::format(
        "the policy was trained for xi {} and the nozzle has xi {}: it will run, but it is tuned "
        "for the other nozzle (the delay and optimal planners adapt to any)",
        policy_.info().xi, job.nozzle.xi)};
  }

 private:
  Policy policy_;
  int threads_;
  LearnedOptions learned_;
};

[[maybe_unused]] const bool kRegistered = [] {
  RegisterController("learned", [](const ControllerOptions& options) {
    return std::unique_ptr<Controller>(new LearnedController(options));
  });
  return true;
}();

}  // namespace
}  // namespace fusedep::learn
