// Training configuration: one key list, visited both to parse JSON and to write it back.
#include "learn/config.h"

#include <fmt/format.h>

#include <limits>
#include <nlohmann/json.hpp>
#include <set>

#include "util/error.h"
#include "util/files.h"
#include "util/json.h"

namespace fusedep::learn {
namespace {

using nlohmann::json;

// Reads keys present in `doc` into fields, with the type of the field (util/json.h's checked
// reads: a wrong type is an Error naming the file and the key), and records which keys it knew.
class Reader {
 public:
  Reader(const json& doc, std::string origin)
      : doc_(doc), origin_(std::move(origin)), root_(doc_, origin_) {}

  template <class T>
  void operator()(const char* key, T& field) {
    known_.insert(key);
    const JsonField value = root_[key];
    if (value.present()) Read(value, field);
  }

  void CheckUnknown() const {
    for (auto it = doc_.begin(); it != doc_.end(); ++it)
      if (!known_.count(it.key()))
        throw Error(fmt::format("{}: unknown key \"{}\" (docs/learning.md lists the keys)", origin_,
                                it.key()));
  }

 private:
  static int Int(const JsonField& v) {
    return static_cast<int>(
        v.IntegerIn(std::numeric_limits<int>::min(), std::numeric_limits<int>::max()));
  }
  template <class Parse>
  static auto Named(const JsonField& v, Parse parse) {
    const std::string name = v.String();
    try {
      return parse(name);
    } catch (const Error& e) {
      throw Error(fmt::format("{}: {}", v.name(), e.what()));
    }
  }
  static void Read(const JsonField& v, bool& f) { f = v.Bool(); }
  static void Read(const JsonField& v, int& f) { f = Int(v); }
  static void Read(const JsonField& v, std::int64_t& f) { f = v.Integer(); }
  static void Read(const JsonField& v, std::uint64_t& f) { f = v.Unsigned(); }
  static void Read(const JsonField& v, double& f) { f = v.Number(); }
  static void Read(const JsonField& v, std::string& f) { f = v.String(); }
  static void Read(const JsonField& v, std::vector<std::string>& f) {
    const std::size_t count = v.size();
    f.clear();
    for (std::size_t k = 0; k < count; ++k) f.push_back(v[k].String());
  }
  static void Read(const JsonField& v, std::vector<double>& f) {
    const std::size_t count = v.size();
    f.clear();
    for (std::size_t k = 0; k < count; ++k) f.push_back(v[k].Number());
  }
  static void Read(const JsonField& v, std::vector<int>& f) {
    const std::size_t count = v.size();
    f.clear();
    for (std::size_t k = 0; k < count; ++k) f.push_back(Int(v[k]));
  }
  static void Read(const JsonField& v, ActionMode& f) { f = Named(v, ParseActionMode); }
  static void Read(const JsonField& v, Activation& f) { f = Named(v, ParseActivation); }

  const json& doc_;
  std::string origin_;
  JsonField root_;
  std::set<std::string> known_;
};

class Writer {
 public:
  template <class T>
  void operator()(const char* key, const T& field) {
    if constexpr (std::is_same_v<T, ActionMode> || std::is_same_v<T, Activation>)
      doc[key] = ToString(field);
    else
      doc[key] = field;
  }
  json doc = json::object();
};

// The key list. `materials` and `delay` of the observation come from the printer keys.
template <class C, class V>
void VisitKeys(C& c, V& v) {
  v("materials", c.materials);
  v("xi", c.xi);
  v("delay", c.delay);
  v("xi_range", c.xi_range);
  v("delay_range", c.delay_range);
  v("data_seed", c.data_seed);
  v("procedural_images", c.procedural_images);
  v("procedural_size", c.procedural_size);
  v("image_folders", c.image_folders);
  v("folder_image_width", c.folder_image_width);
  v("crop", c.crop);
  v("validation_seed", c.validation_seed);
  v("validation_crops", c.validation_crops);
  v("validation_crop", c.validation_crop);
  v("validate_every", c.validate_every);
  v("window", c.observation.window);
  v("window_offset", c.observation.window_offset);
  v("nozzle_state", c.observation.nozzle_state);
  v("observe_inverse", c.observation.observe_inverse);
  v("nozzle_inputs", c.observation.nozzle_inputs);
  v("action", c.observation.action);
  v("channels", c.network.channels);
  v("hidden", c.network.hidden);
  v("activation", c.network.activation);
  v("init_log_std", c.init_log_std);
  v("mean_command", c.mean_command);
  v("actor_head_gain", c.actor_head_gain);
  v("critic_head_gain", c.critic_head_gain);
  v("seed", c.seed);
  v("envs", c.envs);
  v("rollout_steps", c.rollout_steps);
  v("total_steps", c.total_steps);
  v("epochs", c.epochs);
  v("minibatches", c.minibatches);
  v("learning_rate", c.learning_rate);
  v("anneal_lr", c.anneal_lr);
  v("entropy_coef", c.entropy_coef);
  v("anneal_entropy", c.anneal_entropy);
  v("gamma", c.gamma);
  v("gae_lambda", c.gae_lambda);
  v("clip", c.clip);
  v("clip_value", c.clip_value);
  v("value_coef", c.value_coef);
  v("max_grad_norm", c.max_grad_norm);
  v("adam_eps", c.adam_eps);
  v("normalize_advantages", c.normalize_advantages);
  v("target_kl", c.target_kl);
  v("reward_scale", c.reward_scale);
  v("critic_warmup_iterations", c.critic_warmup_iterations);
  v("imitation_rounds", c.imitation_rounds);
  v("imitation_crops", c.imitation_crops);
  v("imitation_beta", c.imitation_beta);
  v("imitation_keep", c.imitation_keep);
  v("imitation_epochs", c.imitation_epochs);
  v("imitation_batch", c.imitation_batch);
  v("imitation_learning_rate", c.imitation_learning_rate);
  v("imitation_ridge", c.imitation_ridge);
  v("imitation_max_samples", c.imitation_max_samples);
  v("expert_horizon", c.expert_horizon);
  v("expert_iterations", c.expert_iterations);
  v("threads", c.threads);
  v("checkpoint_every", c.checkpoint_every);
  v("gamut_cache", c.gamut_cache);
}

void Require(bool ok, const char* key, const char* what) {
  if (!ok) throw Error(fmt::format("training config: \"{}\" must be {}", key, what));
}

}  // namespace

const char* ToString(ActionMode mode) {
  switch (mode) {
    case ActionMode::kResidual:
      return "residual";
    case ActionMode::kResidualLog:
      return "residual_log";
    case ActionMode::kDelayResidual:
      return "delay_residual";
    default:
      return "softmax";
  }
}

const char* ToString(Activation activation) {
  switch (activation) {
    case Activation::kSiren:
      return "siren";
    case Activation::kPaper:
      return "paper";
    default:
      return "relu";
  }
}

ActionMode ParseActionMode(const std::string& name) {
  if (name == "softmax") return ActionMode::kSoftmax;
  if (name == "residual") return ActionMode::kResidual;
  if (name == "residual_log") return ActionMode::kResidualLog;
  if (name == "delay_residual") return ActionMode::kDelayResidual;
  throw Error(fmt::format(
      "unknown action mode \"{}\" (softmax, residual, residual_log or delay_residual)", name));
}

Activation ParseActivation(const std::string& name) {
  if (name == "relu") return Activation::kRelu;
  if (name == "siren") return Activation::kSiren;
  if (name == "paper") return Activation::kPaper;
  throw Error(fmt::format("unknown activation \"{}\" (relu, siren or paper)", name));
}

bool NozzleRange::Contains(const NozzleParams& nozzle) const {
  constexpr double kTolerance = 1e-9;  // a range's ends written and read back as decimals
  return nozzle.xi >= xi_min - kTolerance && nozzle.xi <= xi_max + kTolerance &&
         nozzle.delay >= delay_min && nozzle.delay <= delay_max;
}

std::string NozzleRange::ToString() const {
  const std::string xi = xi_min == xi_max ? fmt::format("xi {:g}", xi_min)
                                          : fmt::format("xi {:g}-{:g}", xi_min, xi_max);
  const std::string n = delay_min == delay_max
                            ? fmt::format("delay {} steps", delay_min)
                            : fmt::format("delay {}-{} steps", delay_min, delay_max);
  return xi + ", " + n;
}

NozzleRange TrainConfig::Range() const {
  NozzleRange r;
  r.xi_min = xi_range.empty() ? xi : xi_range[0];
  r.xi_max = xi_range.empty() ? xi : xi_range[1];
  r.delay_min = delay_range.empty() ? delay : delay_range[0];
  r.delay_max = delay_range.empty() ? delay : delay_range[1];
  return r;
}

std::int64_t TrainConfig::Iterations() const {
  const std::int64_t per = StepsPerIteration();
  if (total_steps == 0) return 0;
  return per > 0 ? std::max<std::int64_t>(1, total_steps / per) : 1;
}

void Validate(const TrainConfig& c) {
  Require(c.xi > 0 && c.xi <= 1, "xi", "in (0, 1]");
  Require(c.delay >= 0 && c.delay <= 64, "delay", "in [0, 64]");
  Require(c.xi_range.empty() || (c.xi_range.size() == 2 && c.xi_range[0] > 0 &&
                                 c.xi_range[0] <= c.xi_range[1] && c.xi_range[1] <= 1),
          "xi_range", "[lo, hi] with 0 < lo <= hi <= 1");
  Require(c.delay_range.empty() || (c.delay_range.size() == 2 && c.delay_range[0] >= 0 &&
                                    c.delay_range[0] <= c.delay_range[1] && c.delay_range[1] <= 64),
          "delay_range", "[lo, hi] with 0 <= lo <= hi <= 64");
  Require((c.xi_range.empty() && c.delay_range.empty()) || c.observation.nozzle_inputs,
          "nozzle_inputs", "true with xi_range or delay_range (the policy must see the nozzle)");
  Require(c.observation.action != ActionMode::kDelayResidual || c.observation.nozzle_inputs,
          "nozzle_inputs", "true with action delay_residual (delay's command is an input)");
  Require(c.procedural_images >= 0 && c.procedural_images <= 100000, "procedural_images",
          "in [0, 100000]");
  Require(c.procedural_size >= 8 && c.procedural_size <= 4096, "procedural_size", "in [8, 4096]");
  Require(c.folder_image_width >= 8 && c.folder_image_width <= 4096, "folder_image_width",
          "in [8, 4096]");
  Require(c.crop >= 2 && c.crop <= 4096, "crop", "in [2, 4096]");
  Require(c.validation_crops >= 0 && c.validation_crops <= 4096, "validation_crops",
          "in [0, 4096]");
  Require(c.validation_crop >= 2 && c.validation_crop <= 4096, "validation_crop", "in [2, 4096]");
  Require(c.validate_every >= 1, "validate_every", ">= 1");
  Require(c.observation.window >= 1 && c.observation.window <= 256, "window", "in [1, 256]");
  Require(c.observation.window_offset >= 0 && c.observation.window_offset <= 256, "window_offset",
          "in [0, 256]");
  Require(c.network.channels.size() == 3, "channels", "three filter counts");
  for (int ch : c.network.channels) Require(ch >= 1 && ch <= 1024, "channels", "in [1, 1024]");
  Require(c.network.hidden >= 1 && c.network.hidden <= 8192, "hidden", "in [1, 8192]");
  Require(c.init_log_std > -20 && c.init_log_std < 5, "init_log_std", "in (-20, 5)");
  Require(c.actor_head_gain >= 0, "actor_head_gain", ">= 0");
  Require(c.critic_head_gain >= 0, "critic_head_gain", ">= 0");
  Require(c.envs >= 1 && c.envs <= 4096, "envs", "in [1, 4096]");
  Require(c.rollout_steps >= 1 && c.rollout_steps <= 1 << 20, "rollout_steps", ">= 1");
  Require(c.total_steps >= 1 || (c.total_steps == 0 && c.imitation_rounds > 0), "total_steps",
          ">= 1 (0 only with imitation_rounds > 0)");
  Require(c.imitation_rounds >= 0 && c.imitation_rounds <= 10000, "imitation_rounds",
          "in [0, 10000]");
  Require(c.imitation_crops >= 1 && c.imitation_crops <= 4096, "imitation_crops", "in [1, 4096]");
  Require(c.imitation_beta >= 0 && c.imitation_beta <= 1, "imitation_beta", "in [0, 1]");
  Require(c.imitation_keep > 0 && c.imitation_keep <= 1, "imitation_keep", "in (0, 1]");
  Require(c.imitation_epochs >= 1, "imitation_epochs", ">= 1");
  Require(c.imitation_batch >= 1, "imitation_batch", ">= 1");
  Require(c.imitation_learning_rate > 0, "imitation_learning_rate", "> 0");
  Require(c.imitation_ridge >= 0, "imitation_ridge", ">= 0");
  Require(c.imitation_max_samples >= 1, "imitation_max_samples", ">= 1");
  Require(c.expert_horizon >= 1 && c.expert_horizon <= 4096, "expert_horizon", "in [1, 4096]");
  Require(c.expert_iterations >= 1 && c.expert_iterations <= 1000, "expert_iterations",
          "in [1, 1000]");
  if (c.imitation_rounds > 0) {
    Require(c.observation.action != ActionMode::kResidual, "action",
            "softmax, residual_log or delay_residual with imitation (the projected residual has no "
            "gradient through its clipped entries)");
    Require(!c.mean_command, "mean_command",
            "false with imitation (imitation fits the command of the mean action)");
  }
  Require(c.epochs >= 1, "epochs", ">= 1");
  Require(c.minibatches >= 1 && c.minibatches <= c.StepsPerIteration(), "minibatches",
          "in [1, envs * rollout_steps]");
  Require(c.learning_rate >= 0, "learning_rate", ">= 0");
  Require(c.entropy_coef >= 0, "entropy_coef", ">= 0");
  Require(c.gamma >= 0 && c.gamma <= 1, "gamma", "in [0, 1]");
  Require(c.gae_lambda >= 0 && c.gae_lambda <= 1, "gae_lambda", "in [0, 1]");
  Require(c.clip > 0, "clip", "> 0");
  Require(c.value_coef >= 0, "value_coef", ">= 0");
  Require(c.max_grad_norm >= 0, "max_grad_norm", ">= 0 (0: no clipping)");
  Require(c.adam_eps > 0, "adam_eps", "> 0");
  Require(c.target_kl >= 0, "target_kl", ">= 0 (0: off)");
  Require(c.reward_scale > 0, "reward_scale", "> 0");
  Require(c.critic_warmup_iterations >= 0, "critic_warmup_iterations", ">= 0");
  Require(c.threads >= 1 && c.threads <= 256, "threads", "in [1, 256]");
  Require(c.checkpoint_every >= 1, "checkpoint_every", ">= 1");
  Require(c.procedural_images > 0 || !c.image_folders.empty(), "procedural_images",
          "> 0 unless image_folders are given");
}

TrainConfig ParseTrainConfig(const std::string& text, const std::string& origin) {
  const json doc = ParseJson(text, origin);
  if (!doc.is_object()) throw Error(fmt::format("{}: expected a JSON object", origin));
  TrainConfig config;
  Reader reader(doc, origin);
  VisitKeys(config, reader);
  reader.CheckUnknown();
  Validate(config);
  // The observation's delay sizes the nozzle state: the largest delay the policy meets.
  config.observation.delay = config.Range().delay_max;
  return config;
}

TrainConfig LoadTrainConfig(const std::filesystem::path& file) {
  return ParseTrainConfig(ReadFile(file, kMaxJsonFileBytes), file.string());
}

std::string TrainConfigToJson(const TrainConfig& config) {
  Writer writer;
  VisitKeys(config, writer);
  return writer.doc.dump(2);
}

}  // namespace fusedep::learn
