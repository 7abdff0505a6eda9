// Planners: a print job in, a plan out; the one registry that makes every planner by name.
//
// Every way of planning a print (DESIGN.md, "Controllers") answers the same question: given the
// targets of a print along its path, their inverse mixtures, how much each step's colour counts,
// the materials and the nozzle, what should the printer do? Most planners are Controllers: their
// plan is a command sequence u (T x N, path order, each row on the simplex) that one simulator
// (print/simulate.h) scores. The built-in planners are
//
//   naive     u_t = inverse_t, as if mixing were instantaneous (the paper's baseline, VI.C)
//   delay     the strongest hand-crafted rule found: the inverse issued n steps ahead, corrected
//             towards the command that puts exactly that mixture in the chamber (a deadbeat on
//             the predicted chamber), with a colour-checked fallback where the simplex forbids
//             it (delay.cpp, which also records the measurements)
//   optimal   the weighted objective minimised through the exact model (optimal.h)
//   sublayer, sublayer-superposed
//             the stratified baseline of Song et al. 2019 (sublayer_planner.h): its plan is
//             constant-mix strata and per-pixel thicknesses, not a command sequence, so it needs
//             the image the job came from (PlanInput::image)
//
// and planners of layers above control ("learned", in learn/) register themselves with
// RegisterPlanner. Naive and delay use only the colour of steps that count (weight > 0): a step
// of weight 0 is planned as the next step that counts.
//
// Options are one JSON-able tree, ControllerOptions, shared by every planner; every field, its
// JSON key and its default are listed below. Unknown JSON keys are errors, so a typo in a config
// never passes silently.
#pragma once
#include <functional>
#include <memory>
#include <nlohmann/json_fwd.hpp>
#include <string>
#include <vector>

#include "color/kubelka_munk.h"
#include "color/mixture.h"
#include "control/optimal_options.h"
#include "print/nozzle.h"

namespace fusedep {

class GamutMap;
class Path;
struct Image;
struct Materials;

// A print as a planner sees it: T path-ordered steps, whatever made them (an image's serpentine,
// a sliced toolpath). T = steps(), N = km->materials(). The Kubelka-Munk model is borrowed: it
// must outlive the job.
struct Job {
  std::vector<float> target_lab;  // T x 3: the gamut-mapped target colour of each step, CIELAB
  Mixtures inverse;               // T x N: the inverse mixture of each target (GamutMap)
  // T values >= 0, finite: how much step t's colour error counts (1 for every pixel of an image)
  std::vector<float> weight;
  const KubelkaMunk* km = nullptr;
  NozzleParams nozzle;

  std::int64_t steps() const { return static_cast<std::int64_t>(target_lab.size() / 3); }
  int materials() const { return km ? km->materials() : 0; }
};

// Throws Error unless the job is complete and consistent: model set, whole CIELAB triples, T
// weights each finite and >= 0, T x N inverse mixtures, valid nozzle parameters for N materials.
void Validate(const Job& job);

// Throws Error naming the first offending row unless `u` has job.steps() rows of
// job.materials() values, each finite, >= -tolerance and summing to 1 within tolerance.
void ValidateCommands(const Job& job, const Mixtures& u, double tolerance = 1e-9);

// How far a planner's row may be off the simplex by its arithmetic alone (a deadbeat divided by a
// small xi leaves a row's sum a few 1e-9 from 1 after 10^5 steps): Controller::Plan puts such a
// row back on it (negative fractions to 0, then divided by the sum). A row off by more than
// `tolerance` but within kPlanRounding is rounded; rows within `tolerance` are left as they are.
inline constexpr double kPlanRounding = 1e-6;
void RoundPlanOntoSimplex(Mixtures& u, double tolerance = 1e-9);

// The job naive and delay plan: where a step has weight 0, its target and inverse are those of
// the next step that counts (of the last one that counts, past the end), so a hidden step
// prepares the next visible one. Returns false and leaves `out` alone when no weight is 0.
bool FillUncountedSteps(const Job& job, Job& out);

// Reports a planner's progress: the fraction done in [0, 1] and a short note (may be empty).
using ControllerProgressFn = std::function<void(double fraction, const std::string& note)>;

// Options of the "delay" rule (delay.cpp states the rule and the measurements behind the
// default).
struct DelayOptions {
  // JSON "feedback": the weight beta in [0, 1] of the correction from the plain shift towards the
  // deadbeat command. 0 is exactly the plain shift by the delay; default 1 (full correction).
  double feedback = 1.0;
};

// Options of the "learned" planner's shield (learn/shield.h): the policy's plan checked through
// the model, chunk by chunk, against delay's, and a chunk replaced where delay's would be better.
struct LearnedOptions {
  // JSON "shield": on by default; off gives the network's plan as it is (for research).
  bool shield = true;
  // JSON "chunk": steps per decision (>= 1); docs/learning.md compares 16, 32 and 64.
  std::int64_t chunk = 32;
  // JSON "lookahead": steps of delay after a chunk by which both candidates are judged (>= 0);
  // -1: 2 n + 16 for a nozzle of n steps' delay.
  std::int64_t lookahead = -1;
};

// Every planner's options, one tree. JSON: {"threads": 0, "policy": "", "learned": {"shield":
// true, "chunk": 32, "lookahead": -1}, "delay": {"feedback": 1}, "optimal": {...}}; every key is
// optional and takes the default shown ("optimal": the keys of OptimalOptions,
// control/optimal_options.h).
struct ControllerOptions {
  // JSON "threads": worker threads for planners that parallelise; 0 uses all cores. Results
  // never depend on it.
  int threads = 0;
  // JSON "policy": the policy file of the "learned" planner; empty means the bundled one.
  std::string policy;
  // JSON "learned": options of the "learned" planner.
  LearnedOptions learned;
  // JSON "delay": options of the "delay" controller (and of optimal's warm start).
  DelayOptions delay;
  // JSON "optimal": options of the "optimal" controller.
  OptimalOptions optimal;
};

// From / to JSON. Throws Error for unknown keys, wrong types or values out of range.
ControllerOptions ControllerOptionsFromJson(const nlohmann::json& json);
nlohmann::json ToJson(const ControllerOptions& options);
// Throws Error naming the offending option.
void Validate(const ControllerOptions& options);

// The raster a job was made from, for planners that plan per pixel of an image (sublayer).
struct ImageSource {
  const Image* image = nullptr;  // the image at its print size, 8-bit sRGB, before gamut mapping
  const Path* path = nullptr;    // step t of the job is pixel path->PixelAt(t)
};

// What a planner may need from the pipeline before it plans (Planner::Prepare).
struct PlanContext {
  const Materials* materials = nullptr;  // the job's materials (Job::km is made from them)
  double layer_height_mm = 0;            // the printer's layer height
  // The gamut table of other materials (e.g. a subset of `materials`), through the pipeline's
  // cache. Never empty.
  std::function<std::shared_ptr<const GamutMap>(const Materials&)> load_gamut;
  // Records the wall seconds of a named preparation stage (may be empty).
  std::function<void(const std::string& stage, double seconds)> stage;
};

struct StratifiedPlan;  // control/sublayer_planner.h

// What a planner returns: a command sequence, or strata.
struct PrintPlan {
  Mixtures commands;                             // T x N, path order; empty for strata
  std::shared_ptr<const StratifiedPlan> strata;  // the stratified plan; null for commands
  std::vector<std::string> warnings;             // for the user; the library never prints
};

// One planning of one job.
struct PlanInput {
  const Job* job = nullptr;
  const ImageSource* image = nullptr;  // null when the job does not come from an image
  ControllerProgressFn progress;       // may be empty
};

class Planner {
 public:
  virtual ~Planner() = default;
  // The registry name ("naive", "sublayer", ...).
  virtual std::string name() const = 0;
  // Once before the first PlanPrint of a pipeline: loads what the planner needs beyond the job.
  // Throws Error when the planner cannot plan for these materials (e.g. sublayer without cyan,
  // magenta and yellow).
  virtual void Prepare(const PlanContext& context) { (void)context; }
  // Plans one job (validated first). Throws Error on inputs the planner cannot plan.
  virtual PrintPlan PlanPrint(const PlanInput& input) = 0;
  // Adds the planner's own options, as it plans with them, to a print's metrics.json (most
  // planners add nothing).
  virtual void Describe(nlohmann::json& metrics) const { (void)metrics; }
};

class Controller : public Planner {
 public:
  // Plans the commands for a job: validates it, runs the controller, rounds rows that its
  // arithmetic left a little off the simplex (RoundPlanOntoSimplex) and checks that the result
  // has T rows on the simplex (ValidateCommands), so every controller keeps the contract. A
  // result that breaks it is a bug of the planner: std::logic_error (an internal error, exit
  // status 2), never Error (the user's input).
  Mixtures Plan(const Job& job, const ControllerProgressFn& progress = {});
  // Plan, with the controller's warnings for this job.
  PrintPlan PlanPrint(const PlanInput& input) override;

 protected:
  // The controller proper; `job` has been validated.
  virtual Mixtures DoPlan(const Job& job, const ControllerProgressFn& progress) = 0;
  // What the user should know about planning this job (e.g. a policy trained for another
  // nozzle); none by default.
  virtual std::vector<std::string> Warnings(const Job& job) const {
    (void)job;
    return {};
  }
};

// Makes a planner from the options (validated before the call).
using PlannerFactory = std::function<std::unique_ptr<Planner>(const ControllerOptions&)>;
using ControllerFactory = std::function<std::unique_ptr<Controller>(const ControllerOptions&)>;

// Makes a planner by name: a built-in or a registered one. Throws Error for an unknown name,
// listing the valid ones, for a name this build lacks, or for invalid options.
std::unique_ptr<Planner> MakePlanner(const std::string& name,
                                     const ControllerOptions& options = {});
// MakePlanner for a planner whose plan is a command sequence; Error for one whose plan is not.
std::unique_ptr<Controller> MakeController(const std::string& name,
                                           const ControllerOptions& options = {});

// The names MakePlanner accepts now, sorted.
std::vector<std::string> PlannerNames();
std::vector<std::string> ControllerNames();  // the same (kept for callers that make controllers)
// Whether `name` is a planner of this project (available now or not in this build).
bool IsKnownPlanner(const std::string& name);

// Adds a planner to the registry (thread-safe), the one mutable global of the planners. Throws
// Error if the name is empty, taken (built-in or registered) or the factory is empty.
void RegisterPlanner(const std::string& name, PlannerFactory factory);
void RegisterController(const std::string& name, ControllerFactory factory);

// The built-in controllers' factories (naive.cpp, delay.cpp, optimal.h, sublayer_planner.h).
std::unique_ptr<Controller> MakeNaiveController(const ControllerOptions& options);
std::unique_ptr<Controller> MakeDelayController(const ControllerOptions& options);

}  // namespace fusedep
