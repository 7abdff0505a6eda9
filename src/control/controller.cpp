// The controller contract (job and command checks), options <-> JSON, and the name registry.
#include "control/controller.h"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <mutex>
#include <nlohmann/json.hpp>

#include "util/error.h"

namespace fusedep {
namespace {

struct BuiltIn {
  const char* name;
  std::unique_ptr<Controller> (*make)(const ControllerOptions&);
};

// The controllers compiled into this layer. Others register at run time.
constexpr BuiltIn kBuiltIns[] = {
    {"delay", &MakeDelayController},
    {"naive", &MakeNaiveController},
};

// Names DESIGN.md promises that live in other files or layers: an unregistered one gets a
// message saying so rather than "unknown".
constexpr const char* kPlanned[] = {"learned", "optimal", "sublayer"};

std::mutex& RegistryMutex() {
  static std::mutex mutex;
  return mutex;
}

std::map<std::string, ControllerFactory>& Registry() {
  static std::map<std::string, ControllerFactory> registry;
  return registry;
}

const BuiltIn* FindBuiltIn(const std::string& name) {
  for (const BuiltIn& b : kBuiltIns)
    if (name == b.name) return &b;
  return nullptr;
}

// Reads json[key] into `out` if present, with the JSON type checked; throws Error naming it.
template <class T>
void ReadField(const nlohmann::json& json, const char* key, const std::string& where, T& out) {
  const auto it = json.find(key);
  if (it == json.end()) return;
  try {
    out = it->get<T>();
  } catch (const nlohmann::json::exception&) {
    throw Error(fmt::format("controller options: {}{} has the wrong type ({})", where, key,
                            it->type_name()));
  }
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
  if (!job.path) throw Error("controller job: no path");
  if (!job.km) throw Error("controller job: no Kubelka-Munk model");
  const std::int64_t steps = job.path->steps();
  const int n = job.km->materials();
  Validate(job.nozzle, n);
  if (static_cast<std::int64_t>(job.target_lab.size()) != steps * 3)
    throw Error(fmt::format("controller job: {} target Lab values for a path of {} steps (need {})",
                            job.target_lab.size(), steps, steps * 3));
  if (job.inverse.materials != n)
    throw Error(fmt::format("controller job: inverse mixtures have {} materials, the model {}",
                            job.inverse.materials, n));
  if (static_cast<std::int64_t>(job.inverse.rows()) != steps ||
      job.inverse.w.size() != job.inverse.rows() * static_cast<std::size_t>(n))
    throw Error(fmt::format("controller job: {} inverse mixture values for {} steps of {}",
                            job.inverse.w.size(), steps, n));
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

Mixtures Controller::Plan(const Job& job, const ControllerProgressFn& progress) {
  Validate(job);
  Mixtures u = DoPlan(job, progress);
  ValidateCommands(job, u);
  return u;
}

void Validate(const ControllerOptions& options) {
  if (options.threads < 0)
    throw Error(fmt::format("controller option threads must be >= 0, got {}", options.threads));
  const double beta = options.delay.feedback;
  if (!(beta >= 0.0 && beta <= 1.0))
    throw Error(fmt::format("controller option delay.feedback must be in [0, 1], got {}", beta));
}

ControllerOptions ControllerOptionsFromJson(const nlohmann::json& json) {
  if (!json.is_object())
    throw Error(
        fmt::format("controller options: expected a JSON object, got {}", json.type_name()));
  RejectUnknownKeys(json, {"threads", "policy", "delay"}, "");
  ControllerOptions o;
  ReadField(json, "threads", "", o.threads);
  ReadField(json, "policy", "", o.policy);
  if (const auto it = json.find("delay"); it != json.end()) {
    if (!it->is_object())
      throw Error(
          fmt::format("controller options: delay must be an object, got {}", it->type_name()));
    RejectUnknownKeys(*it, {"feedback"}, "delay.");
    ReadField(*it, "feedback", "delay.", o.delay.feedback);
  }
  Validate(o);
  return o;
}

nlohmann::json ToJson(const ControllerOptions& o) {
  return {
      {"threads", o.threads}, {"policy", o.policy}, {"delay", {{"feedback", o.delay.feedback}}}};
}

std::unique_ptr<Controller> MakeController(const std::string& name,
                                           const ControllerOptions& options) {
  Validate(options);
  if (const BuiltIn* b = FindBuiltIn(name)) return b->make(options);
  ControllerFactory factory;
  {
    std::lock_guard<std::mutex> lock(RegistryMutex());
    const auto it = Registry().find(name);
    if (it != Registry().end()) factory = it->second;
  }
  if (factory) {
    std::unique_ptr<Controller> c = factory(options);
    if (!c) throw Error(fmt::format("controller '{}': its factory returned nothing", name));
    return c;
  }
  const std::vector<std::string> names = ControllerNames();
  for (const char* planned : kPlanned)
    if (name == planned)
      throw Error(fmt::format("controller '{}' is not available in this build (valid: {})", name,
                              fmt::join(names, ", ")));
  throw Error(fmt::format("unknown controller '{}' (valid: {})", name, fmt::join(names, ", ")));
}

std::vector<std::string> ControllerNames() {
  std::vector<std::string> names;
  for (const BuiltIn& b : kBuiltIns) names.emplace_back(b.name);
  {
    std::lock_guard<std::mutex> lock(RegistryMutex());
    for (const auto& [name, factory] : Registry()) names.push_back(name);
  }
  std::sort(names.begin(), names.end());
  return names;
}

void RegisterController(const std::string& name, ControllerFactory factory) {
  if (name.empty()) throw Error("register controller: empty name");
  if (!factory) throw Error(fmt::format("register controller '{}': empty factory", name));
  if (FindBuiltIn(name))
    throw Error(fmt::format("register controller '{}': the name is a built-in controller", name));
  std::lock_guard<std::mutex> lock(RegistryMutex());
  if (!Registry().emplace(name, std::move(factory)).second)
    throw Error(fmt::format("register controller '{}': already registered", name));
}

}  // namespace fusedep
