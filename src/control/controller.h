// Controllers: a print job in, feed-rate commands out; the factory that makes them by name.
//
// Every controller (DESIGN.md, "Controllers") answers the same question: given the targets of a
// print along its path, their inverse mixtures, the materials and the nozzle, which command
// sequence u (T x N, path order, each row on the simplex) should the printer be fed? One
// simulator (print/simulate.h) then scores them all. The built-in controllers are
//
//   naive  u_t = inverse_t, as if mixing were instantaneous (the paper's baseline, section VI.C)
//   delay  the strongest hand-crafted rule found: the inverse issued n steps ahead, corrected
//          towards the command that puts exactly that mixture in the chamber (a deadbeat on the
//          predicted chamber), with a colour-checked fallback where the simplex forbids it
//          (delay.cpp, which also records the measurements)
//
// and controllers in other files or layers ("optimal", "learned") join through the registry: a
// layer above control (e.g. learn) calls RegisterController once at start-up. The stratified
// baseline "sublayer" (control/sublayer.h) is not a Controller: its plan is constant-mix strata
// and per-pixel thicknesses, not a command sequence, and `print` and `eval` run it by name.
//
// Options are one JSON-able struct, ControllerOptions; every field, its JSON key and its default
// are listed below. Unknown JSON keys are errors, so a typo in a config never passes silently.
#pragma once
#include <functional>
#include <memory>
#include <nlohmann/json_fwd.hpp>
#include <string>
#include <vector>

#include "color/kubelka_munk.h"
#include "color/mixture.h"
#include "print/nozzle.h"
#include "print/path.h"

namespace fusedep {

// A print as a controller sees it. All per-step arrays are in path order (step t is pixel
// path->PixelAt(t)); T = path->steps(), N = km->materials(). The path and the Kubelka-Munk model
// are borrowed: they must outlive the job.
struct Job {
  const Path* path = nullptr;
  std::vector<float> target_lab;  // T x 3: the gamut-mapped target colour of each step, CIELAB
  Mixtures inverse;               // T x N: the inverse mixture of each target (GamutMap)
  const KubelkaMunk* km = nullptr;
  NozzleParams nozzle;

  std::int64_t steps() const { return path ? path->steps() : 0; }
  int materials() const { return km ? km->materials() : 0; }
};

// Throws Error unless the job is complete and consistent: path and model set, T x 3 target
// values, T x N inverse mixtures, valid nozzle parameters for N materials.
void Validate(const Job& job);

// Throws Error naming the first offending row unless `u` has job.steps() rows of
// job.materials() values, each finite, >= -tolerance and summing to 1 within tolerance.
void ValidateCommands(const Job& job, const Mixtures& u, double tolerance = 1e-9);

// Reports a controller's progress: the fraction done in [0, 1] and a short note (may be empty).
using ControllerProgressFn = std::function<void(double fraction, const std::string& note)>;

class Controller {
 public:
  virtual ~Controller() = default;

  // The controller's registry name ("naive", "delay", ...).
  virtual std::string name() const = 0;

  // Plans the commands for a job: validates it, runs the controller and checks that the result
  // has T rows on the simplex (ValidateCommands), so every controller keeps the contract.
  Mixtures Plan(const Job& job, const ControllerProgressFn& progress = {});

 protected:
  // The controller proper; `job` has been validated.
  virtual Mixtures DoPlan(const Job& job, const ControllerProgressFn& progress) = 0;
};

// Options of the "delay" rule (delay.cpp states the rule and the measurements behind the
// default).
struct DelayOptions {
  // JSON "feedback": the weight beta in [0, 1] of the correction from the plain shift towards the
  // deadbeat command. 0 is exactly the plain shift by the delay; default 1 (full correction).
  double feedback = 1.0;
};

// All controller options. JSON: {"threads": 0, "policy": "", "delay": {"feedback": 1}}; every
// key is optional and takes the default shown.
struct ControllerOptions {
  // JSON "threads": worker threads for controllers that parallelise; 0 uses all cores. Results
  // never depend on it.
  int threads = 0;
  // JSON "policy": the policy file of the "learned" controller; empty means the bundled one.
  std::string policy;
  // JSON "delay": options of the "delay" controller.
  DelayOptions delay;
};

// From / to JSON. Throws Error for unknown keys, wrong types or values out of range.
ControllerOptions ControllerOptionsFromJson(const nlohmann::json& json);
nlohmann::json ToJson(const ControllerOptions& options);
// Throws Error naming the offending option.
void Validate(const ControllerOptions& options);

// Makes a controller by name: a built-in ("naive", "delay") or a registered one. Throws Error
// for an unknown name, listing the valid ones, or for invalid options.
std::unique_ptr<Controller> MakeController(const std::string& name,
                                           const ControllerOptions& options = {});

// The names MakeController accepts now, sorted.
std::vector<std::string> ControllerNames();

// Makes a controller from the options (validated before the call).
using ControllerFactory = std::function<std::unique_ptr<Controller>(const ControllerOptions&)>;

// Adds a controller to the registry (thread-safe). Throws Error if the name is empty, taken
// (built-in or registered) or the factory is empty.
void RegisterController(const std::string& name, ControllerFactory factory);

// The built-in controllers' factories (naive.cpp, delay.cpp).
std::unique_ptr<Controller> MakeNaiveController(const ControllerOptions& options);
std::unique_ptr<Controller> MakeDelayController(const ControllerOptions& options);

}  // namespace fusedep
