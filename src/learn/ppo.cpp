// PPO for the deposition policy (CleanRL's structure, in LibTorch): batched rollouts with the
// fast actor kernel, GAE, a clipped-surrogate update, validation, curves and checkpoints.
//
// Train: set-up (training.h), the imitation warm start (imitate.h), then per iteration Rollout,
// Advantages, Update (the whole PPO update, top to bottom), the curve row, validation and, every
// checkpoint_every iterations, the checkpoint and the curves.
#include <fmt/format.h>
#include <fmt/ranges.h>
#include <torch/torch.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <limits>
#include <mutex>
#include <nlohmann/json.hpp>
#include <numeric>

#include "learn/checkpoint.h"
#include "learn/curve.h"
#include "learn/env.h"
#include "learn/imitate.h"
#include "learn/kernel.h"
#include "learn/networks.h"
#include "learn/policy.h"
#include "learn/ppo_loss.h"
#include "learn/rng.h"
#include "learn/scoring.h"
#include "learn/train.h"
#include "learn/training.h"
#include "util/error.h"
#include "util/files.h"

namespace fusedep::learn {
namespace {

using nlohmann::json;
using Clock = std::chrono::steady_clock;
using Row = CurveRow;

void SetThreads(int threads) {
  torch::set_num_threads(threads);
  static std::once_flag once;
  std::call_once(once, [] {
    try {
      torch::set_num_interop_threads(1);
    } catch (const std::exception&) {
      // Already fixed by an earlier parallel call in this process: harmless.
    }
  });
}

// curve.csv and curve.svg.
constexpr const char* kCurveHeader =
    "iteration,env_steps,wall_seconds,mean_reward,val_de76,val_psnr,entropy,approx_kl,"
    "policy_loss,value_loss,clip_fraction,explained_variance,learning_rate,entropy_coef,epochs\n";

std::string Cell(double v) { return std::isfinite(v) ? fmt::format("{:.9g}", v) : ""; }

std::string RowCsv(const Row& r) {
  return fmt::format("{},{},{:.3f},{},{},{},{},{},{},{},{},{},{},{},{}\n", r.iteration, r.env_steps,
                     r.wall, Cell(r.mean_reward), Cell(r.val_de76), Cell(r.val_psnr),
                     Cell(r.entropy), Cell(r.approx_kl), Cell(r.policy_loss), Cell(r.value_loss),
                     Cell(r.clip_fraction), Cell(r.explained_variance), Cell(r.learning_rate),
                     Cell(r.entropy_coef), r.epochs);
}

void WriteCurve(const std::filesystem::path& run_dir, const std::vector<Row>& rows,
                const Score& naive, const Score& shift, const Score& delay) {
  CurveSeries val{"policy (validation)", "#c0392b", {}, {}, false};
  CurveSeries reward{"mean reward (training)", "#2471a3", {}, {}, false};
  CurveSeries psnr{"policy (validation)", "#c0392b", {}, {}, false};
  std::string csv = kCurveHeader;
  for (const Row& r : rows) {
    csv += RowCsv(r);
    if (std::isfinite(r.val_de76)) {
      val.x.push_back(static_cast<double>(r.env_steps));
      val.y.push_back(r.val_de76);
      psnr.x.push_back(static_cast<double>(r.env_steps));
      psnr.y.push_back(r.val_psnr);
    }
    if (std::isfinite(r.mean_reward)) {
      reward.x.push_back(static_cast<double>(r.env_steps));
      reward.y.push_back(r.mean_reward);
    }
  }
  const double x1 = rows.empty() ? 1.0 : std::max<double>(1.0, rows.back().env_steps);
  WriteCurveFiles(
      run_dir, "curve", csv,
      {ValidationPanel("Validation mean DeltaE76 (lower is better)", "environment steps",
                       "DeltaE76", val, naive.de76, shift.de76, delay.de76, x1),
       ValidationPanel("Validation PSNR (higher is better)", "environment steps", "PSNR (dB)", psnr,
                       naive.psnr, shift.psnr, delay.psnr, x1),
       CurvePanel{"Training reward per step", "environment steps", "-DeltaE76", {reward}}});
}

// Refuses (or, with overwrite, empties of its run files) a folder that holds a run, unless
// resuming.
void PrepareRunFolder(const std::filesystem::path& run_dir, bool resume, bool overwrite) {
  if (resume) return;
  std::vector<std::string> found;
  std::error_code ec;
  for (const std::string& name : RunFiles())
    if (std::filesystem::exists(run_dir / name, ec)) found.push_back(name);
  if (found.empty()) return;
  if (!overwrite)
    throw Error(
        fmt::format("{}: holds a training run already ({}); pass --resume to continue it "
                    "or --overwrite to delete its files and start over",
                    run_dir.string(), fmt::join(found, ", ")));
  for (const std::string& name : found) {
    std::filesystem::remove_all(run_dir / name, ec);
    if (ec)
      throw Error(fmt::format("{}: cannot delete: {}", (run_dir / name).string(), ec.message()));
  }
}

// How a run folder is to be continued.
struct RunFolder {
  bool resume = false;            // from the PPO checkpoint, read into `checkpoint`
  bool imitation_resume = false;  // from the imitation phase's checkpoint
  std::string checkpoint;
};

// Prepares the run folder (PrepareRunFolder, then creates it) and decides what a resume
// continues: with imitation rounds, a run without a PPO checkpoint resumes its imitation phase.
RunFolder OpenRunFolder(const std::filesystem::path& run_dir, const TrainConfig& config,
                        bool resume, bool overwrite) {
  std::error_code ec;
  PrepareRunFolder(run_dir, resume, overwrite);
  std::filesystem::create_directories(run_dir, ec);
  if (ec)
    throw Error(fmt::format("cannot create run folder {}: {}", run_dir.string(), ec.message()));
  const auto checkpoint_path = run_dir / "checkpoint.bin";
  RunFolder f;
  f.imitation_resume = resume && config.imitation_rounds > 0 &&
                       !std::filesystem::exists(checkpoint_path) &&
                       std::filesystem::exists(run_dir / "imitation-checkpoint.bin");
  f.resume = resume && !f.imitation_resume;
  if (f.resume) {
    if (!std::filesystem::exists(checkpoint_path))
      throw Error(fmt::format("cannot resume: {} does not exist", checkpoint_path.string()));
    f.checkpoint = ReadFile(checkpoint_path, kMaxCheckpointBytes);
  }
  return f;
}

// The PPO phase: networks, optimiser, environment slots and their crops, the random stream, the
// counters and the curve so far.
struct PpoRun {
  PpoRun(const TrainingSetup& s, const std::filesystem::path& dir, ActorCritic& m,
         torch::optim::Adam& o, Clock::time_point start)
      : setup(s),
        spec(s.config.observation),
        run_dir(dir),
        model(m),
        optimizer(o),
        env(s.config.observation, s.km, s.nozzle, s.config.envs),
        crops(static_cast<std::size_t>(s.config.envs)),
        slots(static_cast<std::size_t>(s.config.envs)),
        rng(s.config.seed ^ 0x5eed5eed5eedull),
        t_start(start) {}

  // A fresh crop for slot e, started from the nozzle's reset state.
  void NewCrop(int e) {
    slots[e] = SampleCrop(setup, rng, crops[e]);
    const auto steps = static_cast<std::int64_t>(crops[e].lab.size() / 3);
    env.SetNozzle(e, crops[e].nozzle);
    env.Start(e, {crops[e].lab.data(), crops[e].inverse.data(), steps}, 0, steps);
  }
  double Elapsed() const {
    return elapsed_before + std::chrono::duration<double>(Clock::now() - t_start).count();
  }

  const TrainingSetup& setup;
  const ObservationSpec& spec;
  std::filesystem::path run_dir;
  ActorCritic& model;
  torch::optim::Adam& optimizer;
  BatchEnv env;
  std::vector<Crop> crops;
  std::vector<CropPlace> slots;
  Rng rng;
  Clock::time_point t_start;
  std::int64_t iteration = 0, env_steps = 0;
  double elapsed_before = 0;
  std::vector<Row> rows;
  Score last_val;
  double best_de76 = std::numeric_limits<double>::infinity();
};

// The run's counters, the validation score `last` and the baselines' (a policy file's summary;
// summary.json adds the wall time).
json Summary(const PpoRun& run, const Score& last) {
  const TrainingSetup& s = run.setup;
  return {{"iterations", run.iteration}, {"env_steps", run.env_steps}, {"val_de76", last.de76},
          {"val_psnr", last.psnr},       {"naive_de76", s.naive.de76}, {"naive_psnr", s.naive.psnr},
          {"shift_de76", s.shift.de76},  {"shift_psnr", s.shift.psnr}, {"delay_de76", s.delay.de76},
          {"delay_psnr", s.delay.psnr}};
}

Policy MakePolicy(const PpoRun& run, const Score& last) {
  return Policy(TrainedPolicyInfo(run.setup, Summary(run, last).dump(2)), run.model->ExportActor());
}

// The deterministic policy on the validation crops; remembered as the last validation.
Score ValidatePolicy(PpoRun& run) {
  const TrainConfig& c = run.setup.config;
  const ActorKernel kernel(run.spec, c.network, run.model->ExportActor());
  run.last_val = ScorePolicy(kernel, MakePolicy(run, Score{}).Sigma(), run.spec, run.setup.km,
                             run.setup.validation, c.threads);
  return run.last_val;
}

// Whether the run draws a nozzle per crop (xi_range, delay_range): then each slot's checkpointed
// state ends with its nozzle's xi and delay.
bool PerCropNozzle(const PpoRun& run) { return !run.setup.config.Range().Single(); }

// One slot's environment state in the checkpoint: image, corner, step, nozzle state, and with
// per-crop nozzles xi (double) and delay (int64).
std::size_t SlotStateBytes(const PpoRun& run) {
  return 8 + 4 + 4 + 8 + sizeof(double) * static_cast<std::size_t>(run.env.state_size()) +
         (PerCropNozzle(run) ? 16 : 0);
}

void SaveCheckpoint(const PpoRun& run) {
  const std::string torch_bytes = SaveTrainingState(*run.model, "model.", run.optimizer);
  std::string es;
  for (int e = 0; e < run.setup.config.envs; ++e) {
    const std::int64_t t = run.env.step(e);
    es.append(reinterpret_cast<const char*>(&run.slots[e].image), 8);
    es.append(reinterpret_cast<const char*>(&run.slots[e].x0), 4);
    es.append(reinterpret_cast<const char*>(&run.slots[e].y0), 4);
    es.append(reinterpret_cast<const char*>(&t), 8);
    const auto s = run.env.state(e);
    es.append(reinterpret_cast<const char*>(s.data()), sizeof(double) * s.size());
    if (PerCropNozzle(run)) {
      const std::int64_t delay = run.env.nozzle(e).delay;
      es.append(reinterpret_cast<const char*>(&run.env.nozzle(e).xi), 8);
      es.append(reinterpret_cast<const char*>(&delay), 8);
    }
  }
  PpoMeta meta;
  meta.config = run.setup.config_json;
  meta.iteration = run.iteration;
  meta.env_steps = run.env_steps;
  meta.elapsed = run.Elapsed();
  meta.rng = run.rng.state();
  meta.rows = run.rows;
  WriteFileAtomically(run.run_dir / "checkpoint.bin", PackPpoCheckpoint(meta, torch_bytes, es));
}

// Continues from checkpoint.bin: counters, random state, curve, networks, optimiser and every
// slot where it was.
void RestoreCheckpoint(PpoRun& run, const std::string& checkpoint) {
  const std::string origin =
      fmt::format("checkpoint {}", (run.run_dir / "checkpoint.bin").string());
  auto bad = [&](const std::string& why) { return Error(fmt::format("{}: {}", origin, why)); };
  PpoMeta meta;
  const std::vector<std::string> parts = UnpackPpoCheckpoint(checkpoint, origin, meta);
  if (meta.config != run.setup.config_json)
    throw Error(fmt::format(
        "cannot resume {}: the configuration differs from the one the checkpoint was written "
        "with (see {})",
        run.run_dir.string(), (run.run_dir / "config.json").string()));
  run.iteration = meta.iteration;
  run.env_steps = meta.env_steps;
  run.elapsed_before = meta.elapsed;
  run.rng.set_state(meta.rng);
  run.rows = std::move(meta.rows);
  LoadTrainingState(parts[1], *run.model, "model.", run.optimizer, origin);
  const std::string& es = parts[2];
  const int envs = run.setup.config.envs, crop = run.setup.config.crop;
  const std::size_t per = SlotStateBytes(run);
  if (es.size() != per * envs) throw bad("environment state has the wrong size");
  std::vector<double> state(run.env.state_size());
  for (int e = 0; e < envs; ++e) {
    const char* p = es.data() + per * e;
    CropPlace& slot = run.slots[e];
    std::int64_t t;
    std::memcpy(&slot.image, p, 8);
    std::memcpy(&slot.x0, p + 8, 4);
    std::memcpy(&slot.y0, p + 12, 4);
    std::memcpy(&t, p + 16, 8);
    std::memcpy(state.data(), p + 24, sizeof(double) * state.size());
    if (slot.image < 0 || slot.image >= static_cast<std::int64_t>(run.setup.data.size()))
      throw bad("environment state names an unknown image");
    run.setup.data.CutCrop(static_cast<std::size_t>(slot.image), slot.x0, slot.y0, crop, crop,
                           run.crops[e]);
    const auto steps = static_cast<std::int64_t>(run.crops[e].lab.size() / 3);
    if (t < 0 || t >= steps) throw bad("environment state is out of range");
    if (PerCropNozzle(run)) {
      const std::size_t at = 24 + sizeof(double) * state.size();
      std::int64_t delay;
      std::memcpy(&run.crops[e].nozzle.xi, p + at, 8);
      std::memcpy(&delay, p + at + 8, 8);
      const NozzleRange range = run.setup.config.Range();
      run.crops[e].nozzle.delay = static_cast<int>(std::clamp<std::int64_t>(delay, -1, 1 << 20));
      if (!range.Contains(run.crops[e].nozzle))
        throw bad("environment state holds a nozzle outside the configured range");
      run.env.SetNozzle(e, run.crops[e].nozzle);
    } else {
      run.crops[e].nozzle = run.setup.nozzle;
    }
    run.env.Start(e, {run.crops[e].lab.data(), run.crops[e].inverse.data(), steps}, t, steps,
                  state.data());
  }
  for (auto it = run.rows.rbegin(); it != run.rows.rend(); ++it)
    if (std::isfinite(it->val_de76)) {
      run.last_val = {it->val_de76, it->val_psnr};
      break;
    }
  for (const Row& r : run.rows)
    if (std::isfinite(r.val_de76)) run.best_de76 = std::min(run.best_de76, r.val_de76);
}

// Rollout storage: envs x rollout_steps transitions, step-major.
struct Rollouts {
  explicit Rollouts(const PpoRun& run)
      : envs(run.setup.config.envs),
        batch(static_cast<std::int64_t>(run.setup.config.rollout_steps) * envs),
        wsize(run.env.window_size()),
        xsize(std::max(1, run.env.extra_size())),
        n(run.env.materials()),
        obs_w(static_cast<std::size_t>(batch) * wsize),
        obs_x(static_cast<std::size_t>(batch) * xsize, 0.0f),
        actions(static_cast<std::size_t>(batch) * n),
        rewards(static_cast<std::size_t>(batch)),
        dones(static_cast<std::size_t>(batch)),
        step_reward(static_cast<std::size_t>(envs)),
        mean(static_cast<std::size_t>(envs) * n),
        advantages(static_cast<std::size_t>(batch)),
        returns(static_cast<std::size_t>(batch)),
        perm(static_cast<std::size_t>(batch)) {}

  int envs;
  std::int64_t batch;
  int wsize, xsize, n;
  std::vector<float> obs_w, obs_x, actions, rewards, dones, step_reward, mean, advantages, returns;
  std::vector<std::int64_t> perm;
};

// Steps every slot rollout_steps times with the current stochastic policy (the fast kernel's
// mean plus sigma times noise), starting a fresh crop where one ends. Returns the sum of the
// unscaled rewards.
double Rollout(PpoRun& run, Rollouts& ro) {
  const TrainConfig& c = run.setup.config;
  BatchEnv& env = run.env;
  const int envs = ro.envs, n = ro.n;
  const ActorKernel kernel(run.spec, c.network, run.model->ExportActor());
  std::vector<float> sigma(n);
  {
    torch::NoGradGuard guard;
    torch::Tensor ls = run.model->log_std.detach().exp().contiguous();
    std::copy_n(ls.data_ptr<float>(), n, sigma.begin());
  }
  double reward_sum = 0;
  for (int s = 0; s < c.rollout_steps; ++s) {
    const std::size_t base = static_cast<std::size_t>(s) * envs;
    std::copy_n(env.window(), static_cast<std::size_t>(envs) * ro.wsize,
                ro.obs_w.begin() + base * ro.wsize);
    if (env.extra_size() > 0)
      std::copy_n(env.extra(), static_cast<std::size_t>(envs) * ro.xsize,
                  ro.obs_x.begin() + base * ro.xsize);
    kernel.Forward(env.window(), env.extra(), envs, ro.mean.data(), c.threads);
    float* a = ro.actions.data() + base * n;
    for (int k = 0; k < envs * n; ++k)
      a[k] = ro.mean[k] + sigma[k % n] * static_cast<float>(run.rng.Normal());
    env.Step(a, nullptr, nullptr, ro.step_reward.data());
    for (int e = 0; e < envs; ++e) {
      reward_sum += ro.step_reward[e];
      ro.rewards[base + e] = static_cast<float>(ro.step_reward[e] * c.reward_scale);
      ro.dones[base + e] = env.done(e) ? 1.0f : 0.0f;
      if (env.done(e)) run.NewCrop(e);
    }
  }
  run.env_steps += ro.batch;
  return reward_sum;
}

// A rollout as tensors over its storage, with the values and log-probabilities of the policy
// that collected it and the advantages and returns.
struct Batch {
  torch::Tensor w, x, actions, values, old_logp, advantages, returns;
};

torch::Tensor WindowTensor(const PpoRun& run, float* ptr, std::int64_t rows) {
  return torch::from_blob(ptr, {rows, run.spec.WindowChannels(), run.spec.window}, torch::kFloat32);
}

torch::Tensor CriticValue(const PpoRun& run, const torch::Tensor& w, const torch::Tensor& x) {
  return run.model->critic->forward(w, x).squeeze(-1);
}

// Values and old log-probabilities in one batched pass, the value of the states after the
// rollout, then GAE(gamma, lambda) into ro.advantages and ro.returns.
Batch Advantages(const PpoRun& run, Rollouts& ro) {
  const TrainConfig& c = run.setup.config;
  const int envs = ro.envs;
  Batch b;
  b.w = WindowTensor(run, ro.obs_w.data(), ro.batch);
  b.x = torch::from_blob(ro.obs_x.data(), {ro.batch, ro.xsize}, torch::kFloat32);
  b.actions = torch::from_blob(ro.actions.data(), {ro.batch, ro.n}, torch::kFloat32);
  torch::Tensor next_value;
  {
    torch::NoGradGuard guard;
    b.values = CriticValue(run, b.w, b.x).contiguous();
    b.old_logp = GaussianLogProb(run.model->actor->forward(b.w, b.x), run.model->log_std, b.actions)
                     .contiguous();
    std::vector<float> nx(static_cast<std::size_t>(envs) * ro.xsize, 0.0f);
    if (run.env.extra_size() > 0) std::copy_n(run.env.extra(), nx.size(), nx.begin());
    std::vector<float> nw(run.env.window(),
                          run.env.window() + static_cast<std::size_t>(envs) * ro.wsize);
    next_value = CriticValue(run, WindowTensor(run, nw.data(), envs),
                             torch::from_blob(nx.data(), {envs, ro.xsize}, torch::kFloat32))
                     .contiguous()
                     .clone();
  }
  const std::size_t size = static_cast<std::size_t>(ro.batch);
  GeneralizedAdvantages({ro.rewards.data(), size}, {b.values.data_ptr<float>(), size},
                        {ro.dones.data(), size},
                        {next_value.data_ptr<float>(), static_cast<std::size_t>(envs)}, envs,
                        c.gamma, c.gae_lambda, ro.advantages, ro.returns);
  b.advantages = torch::from_blob(ro.advantages.data(), {ro.batch}, torch::kFloat32);
  b.returns = torch::from_blob(ro.returns.data(), {ro.batch}, torch::kFloat32);
  return b;
}

// What an update did, averaged over its minibatch steps.
struct UpdateStats {
  double approx_kl = 0, policy_loss = 0, value_loss = 0, clip_fraction = 0, entropy = 0;
  int epochs = 0;  // completed before any KL stop
};

// The PPO update: `epochs` passes over `minibatches` shuffled minibatches, each the clipped
// surrogate (advantages normalised per minibatch), the (optionally clipped) value loss and the
// entropy bonus (critic only during the warm-up), gradient-norm clipping and an Adam step; the
// iteration stops early once a minibatch's approximate KL exceeds target_kl.
UpdateStats Update(PpoRun& run, const Batch& b, Rollouts& ro, bool critic_only, double ent_coef) {
  const TrainConfig& c = run.setup.config;
  ActorCritic& model = run.model;
  const std::int64_t mb = ro.batch / c.minibatches;
  std::vector<std::int64_t>& perm = ro.perm;
  std::iota(perm.begin(), perm.end(), std::int64_t{0});
  double kl_sum = 0, pg_sum = 0, v_sum = 0, clip_sum = 0;
  int updates = 0;
  UpdateStats out;
  bool kl_stop = false;
  for (int epoch = 0; epoch < c.epochs && !kl_stop; ++epoch) {
    for (std::int64_t i = ro.batch - 1; i > 0; --i)
      std::swap(perm[i], perm[run.rng.Next() % static_cast<std::uint64_t>(i + 1)]);
    for (int m = 0; m < c.minibatches; ++m) {
      torch::Tensor idx = torch::from_blob(perm.data() + m * mb, {mb}, torch::kInt64);
      torch::Tensor w = b.w.index_select(0, idx), x = b.x.index_select(0, idx);
      torch::Tensor logp = GaussianLogProb(model->actor->forward(w, x), model->log_std,
                                           b.actions.index_select(0, idx));
      torch::Tensor log_ratio = logp - b.old_logp.index_select(0, idx);
      torch::Tensor ratio = log_ratio.exp();
      torch::Tensor pg_loss = ClippedSurrogateLoss(b.advantages.index_select(0, idx), ratio, c.clip,
                                                   c.normalize_advantages);
      torch::Tensor v_loss = ValueLoss(CriticValue(run, w, x), b.values.index_select(0, idx),
                                       b.returns.index_select(0, idx), c.clip, c.clip_value);
      torch::Tensor entropy = GaussianEntropy(model->log_std);
      torch::Tensor loss = critic_only ? c.value_coef * v_loss
                                       : pg_loss - ent_coef * entropy + c.value_coef * v_loss;
      run.optimizer.zero_grad();
      loss.backward();
      if (c.max_grad_norm > 0)
        torch::nn::utils::clip_grad_norm_(model->parameters(), c.max_grad_norm);
      run.optimizer.step();
      double kl;
      {
        torch::NoGradGuard guard;
        kl = ((ratio - 1) - log_ratio).mean().item<double>();
        clip_sum += ((ratio - 1).abs() > c.clip).to(torch::kFloat32).mean().item<double>();
      }
      kl_sum += kl;
      pg_sum += pg_loss.item<double>();
      v_sum += v_loss.item<double>();
      out.entropy = entropy.item<double>();
      ++updates;
      if (c.target_kl > 0 && kl > c.target_kl && !critic_only) {
        kl_stop = true;
        break;
      }
    }
    if (!kl_stop) ++out.epochs;
  }
  out.approx_kl = kl_sum / std::max(1, updates);
  out.policy_loss = pg_sum / std::max(1, updates);
  out.value_loss = v_sum / std::max(1, updates);
  out.clip_fraction = clip_sum / std::max(1, updates);
  return out;
}

// 1 - Var(returns - values) / Var(returns), NaN when the returns do not vary.
double ExplainedVariance(const std::vector<float>& returns, const float* v, std::int64_t batch) {
  double mr = 0;
  for (std::int64_t i = 0; i < batch; ++i) mr += returns[i];
  mr /= static_cast<double>(batch);
  double var_r = 0, var_e = 0, me = 0;
  for (std::int64_t i = 0; i < batch; ++i) me += returns[i] - v[i];
  me /= static_cast<double>(batch);
  for (std::int64_t i = 0; i < batch; ++i) {
    var_r += (returns[i] - mr) * (returns[i] - mr);
    var_e += (returns[i] - v[i] - me) * (returns[i] - v[i] - me);
  }
  return var_r > 0 ? 1.0 - var_e / var_r : NAN;
}

// One iteration: the annealed learning rate and entropy coefficient, rollout, advantages,
// update, and the curve row (validated every validate_every iterations and at the last).
Row Iterate(PpoRun& run, Rollouts& ro) {
  const TrainConfig& c = run.setup.config;
  const std::int64_t iterations = c.Iterations();
  ++run.iteration;
  const double frac =
      1.0 - static_cast<double>(run.iteration - 1) / static_cast<double>(iterations);
  const double lr = c.anneal_lr ? frac * c.learning_rate : c.learning_rate;
  const double ent_coef = c.anneal_entropy ? frac * c.entropy_coef : c.entropy_coef;
  for (auto& group : run.optimizer.param_groups())
    static_cast<torch::optim::AdamOptions&>(group.options()).lr(lr);

  const double reward_sum = Rollout(run, ro);
  const Batch b = Advantages(run, ro);
  const bool critic_only = run.iteration <= c.critic_warmup_iterations;
  const UpdateStats u = Update(run, b, ro, critic_only, ent_coef);

  Row r;
  r.iteration = run.iteration;
  r.env_steps = run.env_steps;
  r.mean_reward = reward_sum / static_cast<double>(ro.batch);
  r.entropy = u.entropy;
  r.approx_kl = u.approx_kl;
  r.policy_loss = u.policy_loss;
  r.value_loss = u.value_loss;
  r.clip_fraction = u.clip_fraction;
  r.explained_variance = ExplainedVariance(ro.returns, b.values.data_ptr<float>(), ro.batch);
  r.learning_rate = lr;
  r.entropy_coef = ent_coef;
  r.epochs = u.epochs;
  if (run.iteration % c.validate_every == 0 || run.iteration == iterations) {
    const Score s = ValidatePolicy(run);
    r.val_de76 = s.de76;
    r.val_psnr = s.psnr;
    if (s.de76 < run.best_de76) {  // early stopping on the validation set
      run.best_de76 = s.de76;
      MakePolicy(run, s).Save(run.run_dir / "best-policy.pt");
    }
  }
  r.wall = run.Elapsed();
  return r;
}

// The result of a run that stops within (or right after) the imitation phase.
TrainResult EarlyResult(const TrainingSetup& setup, const ImitationResult& ir) {
  TrainResult early;
  early.imitation_rounds = ir.rounds;
  early.seconds = ir.seconds;
  early.naive_de76 = setup.naive.de76;
  early.naive_psnr = setup.naive.psnr;
  early.shift_de76 = setup.shift.de76;
  early.shift_psnr = setup.shift.psnr;
  early.delay_de76 = setup.delay.de76;
  early.delay_psnr = setup.delay.psnr;
  early.val_de76 = ir.best.de76;
  early.val_psnr = ir.best.psnr;
  return early;
}

TrainResult FinalResult(const PpoRun& run, int imitation_rounds) {
  const Score& naive = run.setup.naive;
  const Score& shift = run.setup.shift;
  TrainResult result;
  result.naive_de76 = naive.de76;
  result.naive_psnr = naive.psnr;
  result.shift_de76 = shift.de76;
  result.shift_psnr = shift.psnr;
  result.delay_de76 = run.setup.delay.de76;
  result.delay_psnr = run.setup.delay.psnr;
  result.iterations = run.iteration;
  result.imitation_rounds = imitation_rounds;
  result.env_steps = run.env_steps;
  result.seconds = run.Elapsed();
  result.finished = run.iteration >= run.setup.config.Iterations();
  result.val_de76 = run.last_val.de76;
  result.val_psnr = run.last_val.psnr;
  return result;
}

// Finishes a completed run: policy.pt (if no checkpoint wrote it), summary.json, progress.
void Finish(const PpoRun& run, TrainResult& result, const TrainProgressFn& progress) {
  const Score& last = run.last_val;
  result.policy = run.run_dir / "policy.pt";
  if (!std::filesystem::exists(result.policy)) MakePolicy(run, last).Save(result.policy);
  json summary = Summary(run, last);
  summary["wall_seconds"] = result.seconds;
  WriteFileAtomically(run.run_dir / "summary.json", summary.dump(2) + "\n");
  if (!progress) return;
  TrainProgress p;
  p.stage = "done";
  p.iteration = run.iteration;
  p.iterations = run.setup.config.Iterations();
  p.env_steps = run.env_steps;
  p.seconds = result.seconds;
  p.val_de76 = last.de76;
  progress(p);
}

}  // namespace

const std::vector<std::string>& RunFiles() {
  static const std::vector<std::string> files = {"config.json",
                                                 "checkpoint.bin",
                                                 "policy.pt",
                                                 "best-policy.pt",
                                                 "curve.csv",
                                                 "curve.svg",
                                                 "summary.json",
                                                 "imitation-checkpoint.bin",
                                                 "imitation-best-policy.pt",
                                                 "imitation.csv",
                                                 "imitation.svg",
                                                 "imitation-data"};
  return files;
}

TrainResult Train(const TrainConfig& config_in, const std::filesystem::path& run_dir,
                  bool resume_in, const TrainProgressFn& progress, const TrainOptions& options) {
  const auto t_start = Clock::now();
  auto setup_stage = [&](const std::string& note) {
    TrainProgress p;
    p.stage = "setup";
    p.note = note;
    if (progress) progress(p);
  };

  // Set-up: printer, run folder, data, model and optimiser.
  TrainingSetup setup(config_in);
  const TrainConfig& config = setup.config;
  SetThreads(config.threads);
  const RunFolder folder = OpenRunFolder(run_dir, config, resume_in, options.overwrite);
  const bool resume = folder.resume;
  setup.LoadData(setup_stage);
  torch::manual_seed(config.seed);
  ActorCritic model(config.observation, config.network, config.init_log_std, config.actor_head_gain,
                    config.critic_head_gain);
  torch::optim::Adam optimizer(
      model->parameters(), torch::optim::AdamOptions(config.learning_rate).eps(config.adam_eps));

  // Imitation warm start (imitate.h), unless PPO itself is being resumed.
  double imitation_seconds = 0;
  int imitation_rounds = 0;
  if (config.imitation_rounds > 0 && !resume) {
    WriteFileAtomically(run_dir / "config.json", setup.config_json + "\n");
    const int stop_rounds =
        options.stop_after > 0
            ? static_cast<int>(std::min<std::int64_t>(options.stop_after, config.imitation_rounds))
            : 0;
    const ImitationResult ir =
        Imitate(setup, run_dir, model, folder.imitation_resume, stop_rounds, progress);
    // The PPO phase counts on from the imitation phase's wall time (which includes any resumed
    // time), not from this process's start.
    imitation_seconds = ir.seconds - std::chrono::duration<double>(Clock::now() - t_start).count();
    imitation_rounds = ir.rounds;
    const bool stopped_before_ppo = options.stop_after > 0 &&
                                    options.stop_after <= config.imitation_rounds &&
                                    config.Iterations() > 0;
    if (!ir.finished || stopped_before_ppo) return EarlyResult(setup, ir);
  } else if (config.imitation_rounds > 0) {
    imitation_rounds = config.imitation_rounds;
  }
  // The imitation phase leaves gradients on the actor's parameters. PPO's optimiser must not see
  // them (Adam would count steps for parameters the critic warm-up does not train), or a run
  // resumed between the phases, whose actor has none, would train differently.
  for (torch::Tensor& p : model->parameters()) p.mutable_grad() = torch::Tensor();

  // The PPO phase, from its checkpoint or from fresh crops and the initial policy's validation.
  PpoRun run(setup, run_dir, model, optimizer, t_start);
  run.elapsed_before = imitation_seconds;
  if (resume) {
    RestoreCheckpoint(run, folder.checkpoint);
  } else {
    for (int e = 0; e < config.envs; ++e) run.NewCrop(e);
  }
  WriteFileAtomically(run_dir / "config.json", setup.config_json + "\n");
  if (!resume) {
    Row r;
    const Score s = ValidatePolicy(run);
    run.best_de76 = s.de76;
    MakePolicy(run, s).Save(run_dir / "best-policy.pt");
    r.val_de76 = s.de76;
    r.val_psnr = s.psnr;
    r.wall = run.Elapsed();
    run.rows.push_back(r);
  }

  Rollouts ro(run);
  const std::int64_t iterations = config.Iterations();
  const std::int64_t stop = options.stop_after > 0
                                ? std::min(options.stop_after - config.imitation_rounds, iterations)
                                : iterations;
  const std::int64_t first_iteration = run.iteration;
  const auto loop_start = Clock::now();
  while (run.iteration < stop) {
    const auto it_start = Clock::now();
    const Row r = Iterate(run, ro);
    run.rows.push_back(r);
    if (run.iteration % config.checkpoint_every == 0 || run.iteration == stop) {
      SaveCheckpoint(run);
      WriteCurve(run_dir, run.rows, setup.naive, setup.shift, setup.delay);
      MakePolicy(run, run.last_val).Save(run_dir / "policy.pt");
    }
    if (!progress) continue;
    TrainProgress p;
    p.stage = "train";
    p.iteration = run.iteration;
    p.iterations = iterations;
    p.env_steps = run.env_steps;
    p.seconds = r.wall;
    const double it_seconds = std::chrono::duration<double>(Clock::now() - it_start).count();
    p.steps_per_second = it_seconds > 0 ? static_cast<double>(ro.batch) / it_seconds : 0;
    p.mean_reward = r.mean_reward;
    p.val_de76 = std::isfinite(r.val_de76) ? r.val_de76 : -1;
    const double per = std::chrono::duration<double>(Clock::now() - loop_start).count() /
                       static_cast<double>(run.iteration - first_iteration);
    p.eta_seconds = per * static_cast<double>(iterations - run.iteration);
    progress(p);
  }
  if (!run.rows.empty() && run.iteration == first_iteration)
    WriteCurve(run_dir, run.rows, setup.naive, setup.shift, setup.delay);

  TrainResult result = FinalResult(run, imitation_rounds);
  if (result.finished) Finish(run, result, progress);
  return result;
}

}  // namespace fusedep::learn
