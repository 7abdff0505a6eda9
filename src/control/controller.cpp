// The planner contract (job and command checks), the options tree <-> JSON, and the registry.
#include "control/controller.h"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <mutex>
#include <nlohmann/json.hpp>
#include <stdexcept>

#include "control/optimal.h"
#include "control/sublayer_planner.h"
#include "util/error.h"
#include "util/json.h"

namespace fusedep {
namespace {

struct BuiltIn {
  const char* name;
  std::unique_ptr<Planner> (*make)(const ControllerOptions&);
};

template <std::unique_ptr<Controller> (*Make)(const ControllerOptions&)>
std::unique_ptr<Planner> AsPlanner(const ControllerOptions& options) {
  return Make(options);
}

// The planners compiled into this layer. Others register at run time.
constexpr BuiltIn kBuiltIns[] = {
    {"delay", &AsPlanner<&MakeDelayController>},
    {"naive", &AsPlanner<&MakeNaiveController>},
    {"optimal", &AsPlanner<&MakeOptimalController>},
    {"sublayer", &MakeSublayerPlanner},
    {"sublayer-superposed", &MakeSuperposedSublayerPlanner},
};

// Names DESIGN.md promises that live in layers a build may leave out (learn needs LibTorch): an
// unregistered one gets a message saying so rather than "unknown".
constexpr const char* kPlanned[] = {"learned"};

std::mutex& RegistryMutex() {
  static std::mutex mutex;
  return mutex;
}

std::map<std::string, PlannerFactory>& Registry() {
  static std::map<std::string, PlannerFactory> registry;
  return registry;
}

const BuiltIn* FindBuiltIn(const std::string& name) {
  for (const BuiltIn& b : kBuiltIns)
    if (name == b.name) return &b;
  return nullptr;
}

void RejectUnknownKeys(const nlohmann::json& json, const std::vector<std::string>& known,
                       const std::string& where) {
  for (const auto& item : json.items())
    if (std::find(known.begin(), known.end(), item.key()) == known.end())
      throw Error(fmt::format("controller options: unknown key '{}{}' (valid: {})", where,
                              item.key(), fmt::join(known, ", ")));
}

}  // namespace

void Validate(const Job& job) {
  if (!job.km) throw Error("planner job: no Kubelka-Munk model");
  if (job.target_lab.size() % 3 != 0)
    throw Error(fmt::format("planner job: {} target Lab values is not a multiple of 3",
                            job.target_lab.size()));
  const std::int64_t steps = job.steps();
  const int n = job.km->materials();
  Validate(job.nozzle, n);
  if (static_cast<std::int64_t>(job.weight.size()) != steps)
    throw Error(fmt::format("planner job: {} weights for {} steps", job.weight.size(), steps));
  for (std::size_t t = 0; t < job.weight.size(); ++t)
    if (!std::isfinite(job.weight[t]) || job.weight[t] < 0.0f)
      throw Error(fmt::format("planner job: step {} has weight {}, not a finite value >= 0", t,
                              job.weight[t]));
  if (job.inverse.materials != n)
    throw Error(fmt::format("planner job: inverse mixtures have {} materials, the model {}",
                            job.inverse.materials, n));
  if (static_cast<std::int64_t>(job.inverse.rows()) != steps ||
      job.inverse.w.size() != job.inverse.rows() * static_cast<std::size_t>(n))
    throw Error(fmt::format("planner job: {} inverse mixture values for {} steps of {}",
                            job.inverse.w.size(), steps, n));
}

bool FillUncountedSteps(const Job& job, Job& out) {
  const std::int64_t steps = job.steps();
  if (std::find(job.weight.begin(), job.weight.end(), 0.0f) == job.weight.end()) return false;
  out = job;
  const int n = job.materials();
  std::int64_t source = -1;  // the next step that counts, scanning backwards
  for (std::int64_t t = steps - 1; t >= 0; --t)
    if (job.weight[t] > 0.0f) {
      source = t;
      break;
    }
  if (source < 0) return true;  // nothing counts: any plan is as good, keep the targets
  for (std::int64_t t = steps - 1; t >= 0; --t) {
    if (job.weight[t] > 0.0f) {
      source = t;
      continue;
    }
    std::copy_n(&job.target_lab[source * 3], 3, &out.target_lab[t * 3]);
    std::copy_n(&job.inverse.w[source * n], n, &out.inverse.w[t * n]);
  }
  return true;
}

void ValidateCommands(const Job& job, const Mixtures& u, double tolerance) {
  const std::int64_t steps = job.steps();
  const int n = job.materials();
  if (u.materials != n || static_cast<std::int64_t>(u.rows()) != steps ||
      u.w.size() != static_cast<std::size_t>(steps) * static_cast<std::size_t>(n))
    throw Error(fmt::format("commands: {} values of {} materials, expected {} steps x {}",
                            u.w.size(), u.materials, steps, n));
  for (std::int64_t t = 0; t < steps; ++t) {
    const double* w = &u.w[static_cast<std::size_t>(t) * n];
    double sum = 0;
    for (int i = 0; i < n; ++i) {
      if (!std::isfinite(w[i]) || w[i] < -tolerance)
        throw Error(fmt::format("commands: step {} material {} is {}, not a feed-rate fraction", t,
                                i, w[i]));
      sum += w[i];
    }
    if (std::abs(sum - 1.0) > tolerance)
      throw Error(fmt::format("commands: step {} sums to {}, not 1", t, sum));
  }
}

void RoundPlanOntoSimplex(Mixtures& u, double tolerance) {
  const auto n = static_cast<std::size_t>(u.materials);
  if (n == 0) return;
  for (std::size_t t = 0; t < u.rows(); ++t) {
    double* w = &u.w[t * n];
    double sum = 0, least = 0;
    bool finite = true;
    for (std::size_t i = 0; i < n; ++i) {
      finite = finite && std::isfinite(w[i]);
      sum += w[i];
      least = std::min(least, w[i]);
    }
    const bool off = std::abs(sum - 1.0) > tolerance || least < -tolerance;
    if (!finite || !off || std::abs(sum - 1.0) > kPlanRounding || least < -kPlanRounding) continue;
    sum = 0;
    for (std::size_t i = 0; i < n; ++i) sum += (w[i] = std::max(w[i], 0.0));
    for (std::size_t i = 0; i < n; ++i) w[i] /= sum;
  }
}

Mixtures Controller::Plan(const Job& job, const ControllerProgressFn& progress) {
  Validate(job);
  Mixtures u = DoPlan(job, progress);
  RoundPlanOntoSimplex(u);
  try {
    ValidateCommands(job, u);
  } catch (const Error& e) {  // the planner broke its contract: a bug, not the user's input
    throw std::logic_error(
        fmt::format("planner '{}' returned commands off the simplex: {}", name(), e.what()));
  }
  return u;
}

PrintPlan Controller::PlanPrint(const PlanInput& input) {
  if (!input.job) throw Error(fmt::format("planner '{}': no job", name()));
  PrintPlan plan;
  plan.commands = Plan(*input.job, input.progress);
  plan.warnings = Warnings(*input.job);
  return plan;
}

void Validate(const ControllerOptions& options) {
  if (options.threads < 0)
    throw Error(fmt::format("controller option threads must be >= 0, got {}", options.threads));
  if (options.learned.chunk < 1)
    throw Error(
        fmt::format("controller option learned.chunk must be >= 1, got {}", options.learned.chunk));
  if (options.learned.lookahead < -1)
    throw Error(
        fmt::format("controller option learned.lookahead must be >= 0 (or -1, automatic), got {}",
                    options.learned.lookahead));
  const double beta = options.delay.feedback;
  if (!(beta >= 0.0 && beta <= 1.0))
    throw Error(fmt::format("controller option delay.feedback must be in [0, 1], got {}", beta));
  Validate(options.optimal);
}

ControllerOptions ControllerOptionsFromJson(const nlohmann::json& json) {
  if (!json.is_object())
    throw Error(
        fmt::format("controller options: expected a JSON object, got {}", json.type_name()));
  RejectUnknownKeys(json, {"threads", "policy", "learned", "delay", "optimal"}, "");
  const JsonField f(json, "controller options");
  ControllerOptions o;
  ReadIfPresent(f["threads"], o.threads);
  ReadIfPresent(f["policy"], o.policy);
  if (const auto it = json.find("learned"); it != json.end()) {
    if (!it->is_object())
      throw Error(
          fmt::format("controller options: learned must be an object, got {}", it->type_name()));
    RejectUnknownKeys(*it, {"shield", "chunk", "lookahead"}, "learned.");
    ReadIfPresent(f["learned"]["shield"], o.learned.shield);
    ReadIfPresent(f["learned"]["chunk"], o.learned.chunk);
    ReadIfPresent(f["learned"]["lookahead"], o.learned.lookahead);
  }
  if (const auto it = json.find("delay"); it != json.end()) {
    if (!it->is_object())
      throw Error(
          fmt::format("controller options: delay must be an object, got {}", it->type_name()));
    RejectUnknownKeys(*it, {"feedback"}, "delay.");
    ReadIfPresent(f["delay"]["feedback"], o.delay.feedback);
  }
  if (const auto it = json.find("optimal"); it != json.end())
    o.optimal = OptimalOptionsFromJson(*it);
  Validate(o);
  return o;
}

nlohmann::json ToJson(const ControllerOptions& o) {
  return {{"threads", o.threads},
          {"policy", o.policy},
          {"learned",
           {{"shield", o.learned.shield},
            {"chunk", o.learned.chunk},
            {"lookahead", o.learned.lookahead}}},
          {"delay", {{"feedback", o.delay.feedback}}},
          {"optimal", ToJson(o.optimal)}};
}

std::unique_ptr<Planner> MakePlanner(const std::string& name, const ControllerOptions& options) {
  Validate(options);
  if (const BuiltIn* b = FindBuiltIn(name)) return b->make(options);
  PlannerFactory factory;
  {
    std::lock_guard<std::mutex> lock(RegistryMutex());
    const auto it = Registry().find(name);
    if (it != Registry().end()) factory = it->second;
  }
  if (factory) {
    std::unique_ptr<Planner> p = factory(options);
    if (!p) throw Error(fmt::format("planner '{}': its factory returned nothing", name));
    return p;
  }
  const std::vector<std::string> names = PlannerNames();
  if (IsKnownPlanner(name))
    throw Error(fmt::format("controller '{}' is not available in this build (valid: {})", name,
                            fmt::join(names, ", ")));
  throw Error(fmt::format("unknown controller '{}' (valid: {})", name, fmt::join(names, ", ")));
}

std::unique_ptr<Controller> MakeController(const std::string& name,
                                           const ControllerOptions& options) {
  std::unique_ptr<Planner> p = MakePlanner(name, options);
  if (!dynamic_cast<Controller*>(p.get()))
    throw Error(fmt::format("planner '{}' does not plan a command sequence", name));
  return std::unique_ptr<Controller>(static_cast<Controller*>(p.release()));
}

std::vector<std::string> PlannerNames() {
  std::vector<std::string> names;
  for (const BuiltIn& b : kBuiltIns) names.emplace_back(b.name);
  {
    std::lock_guard<std::mutex> lock(RegistryMutex());
    for (const auto& [name, factory] : Registry()) names.push_back(name);
  }
  std::sort(names.begin(), names.end());
  return names;
}

std::vector<std::string> ControllerNames() { return PlannerNames(); }

bool IsKnownPlanner(const std::string& name) {
  for (const char* planned : kPlanned)
    if (name == planned) return true;
  const std::vector<std::string> names = PlannerNames();
  return std::find(names.begin(), names.end(), name) != names.end();
}

void RegisterPlanner(const std::string& name, PlannerFactory factory) {
  if (name.empty()) throw Error("register planner: empty name");
  if (!factory) throw Error(fmt::format("register planner '{}': empty factory", name));
  if (FindBuiltIn(name))
    throw Error(fmt::format("register planner '{}': the name is a built-in planner", name));
  std::lock_guard<std::mutex> lock(RegistryMutex());
  if (!Registry().emplace(name, std::move(factory)).second)
    throw Error(fmt::format("register planner '{}': already registered", name));
}

void RegisterController(const std::string& name, ControllerFactory factory) {
  if (!factory) throw Error(fmt::format("register controller '{}': empty factory", name));
  RegisterPlanner(name, [factory = std::move(factory)](const ControllerOptions& options) {
    return std::unique_ptr<Planner>(factory(options));
  });
}

}  // namespace fusedep
