// DAgger with the optimal controller as the expert (imitate.h).
//
// Imitate: the phase's state (ImitationRun), restored from its checkpoint when resuming, then per
// round Rollout (roll out and label), Fit (the actor on the aggregate), validation, SaveRound
// (round data, checkpoint, curve) and the progress report.
#include "learn/imitate.h"

#include <fmt/format.h>
#include <torch/torch.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <exception>
#include <limits>
#include <nlohmann/json.hpp>
#include <numeric>

#include "learn/checkpoint.h"
#include "learn/container.h"
#include "learn/curve.h"
#include "learn/env.h"
#include "learn/expert.h"
#include "learn/kernel.h"
#include "learn/policy.h"
#include "learn/rng.h"
#include "util/error.h"
#include "util/files.h"

namespace fusedep::learn {
namespace {

using nlohmann::json;
using Row = ImitationRow;
using Clock = std::chrono::steady_clock;

// imitation.csv and imitation.svg.
void WriteCurve(const std::filesystem::path& run_dir, const std::vector<Row>& rows,
                const Score& naive, const Score& shift, const Score& delay) {
  std::string csv = "round,samples,expert_share,rollout_de76,loss,val_de76,val_psnr,wall_seconds\n";
  CurveSeries de{"policy (validation)", "#c0392b", {}, {}, false};
  CurveSeries psnr{"policy (validation)", "#c0392b", {}, {}, false};
  CurveSeries loss{"imitation loss (predicted DeltaE76 added)", "#2471a3", {}, {}, false};
  for (const Row& r : rows) {
    csv += fmt::format("{},{},{:.6g},{:.9g},{:.9g},{:.9g},{:.9g},{:.3f}\n", r.round, r.samples,
                       r.expert_share, r.rollout_de76, r.loss, r.val_de76, r.val_psnr, r.wall);
    de.x.push_back(r.round), de.y.push_back(r.val_de76);
    psnr.x.push_back(r.round), psnr.y.push_back(r.val_psnr);
    loss.x.push_back(r.round), loss.y.push_back(r.loss);
  }
  const double x1 = rows.empty() ? 1.0 : std::max(1.0, static_cast<double>(rows.back().round));
  WriteCurveFiles(
      run_dir, "imitation", csv,
      {ValidationPanel("Imitation: validation mean DeltaE76 (lower is better)", "DAgger round",
                       "DeltaE76", de, naive.de76, shift.de76, delay.de76, x1),
       ValidationPanel("Imitation: validation PSNR (higher is better)", "DAgger round", "PSNR (dB)",
                       psnr, naive.psnr, shift.psnr, delay.psnr, x1),
       CurvePanel{"Imitation loss, last epoch", "DAgger round", "DeltaE76", {loss}}});
}

std::filesystem::path RoundFile(const std::filesystem::path& run_dir, int round) {
  return run_dir / "imitation-data" / fmt::format("round-{}.bin", round);
}

// The phase: the actor's optimiser, the random stream, the aggregated samples, the best round
// and the curve so far.
struct ImitationRun {
  ImitationRun(const TrainingSetup& s, const std::filesystem::path& dir, ActorCritic& m)
      : setup(s),
        c(s.config),
        spec(s.config.observation),
        run_dir(dir),
        model(m),
        params(m->actor->parameters()),
        optimizer(params, torch::optim::AdamOptions(c.imitation_learning_rate).eps(c.adam_eps)),
        rng(c.seed ^ 0xda66e5da66e5ull),
        env(spec, s.km, s.nozzle, c.imitation_crops),
        crops(static_cast<std::size_t>(c.imitation_crops)) {
    const int n = s.km.materials();
    sample_floats = env.window_size() + env.extra_size() + 2 * n + n * n;
  }

  // Appends a round's samples, dropping the oldest beyond imitation_max_samples.
  void AddSamples(const std::vector<float>& fresh) {
    samples.insert(samples.end(), fresh.begin(), fresh.end());
    const std::size_t cap = static_cast<std::size_t>(c.imitation_max_samples) * sample_floats;
    if (samples.size() > cap)
      samples.erase(samples.begin(),
                    samples.begin() + static_cast<std::ptrdiff_t>(samples.size() - cap));
  }
  double Elapsed() const {
    return elapsed_before + std::chrono::duration<double>(Clock::now() - t_start).count();
  }
  std::filesystem::path checkpoint_path() const { return run_dir / "imitation-checkpoint.bin"; }
  std::filesystem::path best_path() const { return run_dir / "imitation-best-policy.pt"; }

  const TrainingSetup& setup;
  const TrainConfig& c;
  const ObservationSpec& spec;
  std::filesystem::path run_dir;
  ActorCritic& model;
  std::vector<torch::Tensor> params;
  torch::optim::Adam optimizer;
  Rng rng;
  BatchEnv env;
  std::vector<Crop> crops;
  int sample_floats = 0;       // window, extra, logit base, u*, Q
  std::vector<float> samples;  // the aggregate, sample_floats per sample, oldest first
  std::vector<Row> rows;
  double elapsed_before = 0;
  Clock::time_point t_start = Clock::now();
  Score best{std::numeric_limits<double>::infinity(), 0};
  std::vector<TensorData> best_tensors;
  int round = 0;
};

// Continues from imitation-checkpoint.bin and the round data it refers to.
void Restore(ImitationRun& run) {
  const std::string origin = fmt::format("imitation checkpoint {}", run.checkpoint_path().string());
  ImitationMeta meta;
  const std::vector<std::string> parts =
      UnpackImitationCheckpoint(ReadFile(run.checkpoint_path(), kMaxCheckpointBytes), origin, meta);
  if (meta.config != run.setup.config_json)
    throw Error(fmt::format(
        "cannot resume {}: the configuration differs from the one the checkpoint was written "
        "with",
        run.run_dir.string()));
  if (meta.round > run.c.imitation_rounds)
    throw Error(fmt::format("{}: round {} is beyond the configuration's {}", origin, meta.round,
                            run.c.imitation_rounds));
  run.round = meta.round;
  run.rng.set_state(meta.rng);
  run.elapsed_before = meta.elapsed;
  run.best = meta.best;
  run.rows = std::move(meta.rows);
  LoadTrainingState(parts[1], *run.model->actor, "actor.", run.optimizer, origin);
  for (int r = 0; r < run.round; ++r) {
    const std::filesystem::path file = RoundFile(run.run_dir, r);
    const std::string bytes =
        UnpackParts(ReadFile(file, kMaxCheckpointBytes), kImitationMagic, kImitationVersion, 1,
                    fmt::format("imitation file {}", file.string()))[0];
    if (bytes.size() % (sizeof(float) * run.sample_floats) != 0)
      throw Error(fmt::format("imitation data {}: wrong size", file.string()));
    std::vector<float> fresh(bytes.size() / sizeof(float));
    std::memcpy(fresh.data(), bytes.data(), bytes.size());
    run.AddSamples(fresh);
  }
  if (std::isfinite(run.best.de76)) run.best_tensors = LoadPolicy(run.best_path()).tensors();
}

Policy MakePolicy(const ImitationRun& run, const Score& s, int rounds_done) {
  const json summary = {
      {"imitation_rounds", rounds_done}, {"val_de76", s.de76}, {"val_psnr", s.psnr}};
  return Policy(TrainedPolicyInfo(run.setup, summary.dump(2)), run.model->ExportActor());
}

// A round's rollout: the labelled samples and the deposits' colour error.
struct RoundRollout {
  std::vector<float> fresh;
  double de_sum = 0;
  std::int64_t deposits = 0, labels = 0;
};

// Asks the expert, in parallel, for every slot whose next command reaches a pixel: its command
// into ustar and its curvature into q; labelled[e] says which slots were asked.
void LabelStates(ImitationRun& run, std::vector<double>& ustar, std::vector<double>& q,
                 std::vector<char>& labelled) {
  const int n = run.setup.km.materials(), E = run.c.imitation_crops;
  ExpertOptions expert;
  expert.horizon = run.c.expert_horizon;
  expert.iterations = run.c.expert_iterations;
  std::exception_ptr failure;
#pragma omp parallel for num_threads(run.c.threads) schedule(dynamic, 1)
  for (int e = 0; e < E; ++e) {
    labelled[e] = 0;
    if (run.env.done(e)) continue;
    const Crop& crop = run.crops[e];
    const std::int64_t len = static_cast<std::int64_t>(crop.lab.size() / 3);
    const std::int64_t p = run.env.step(e) + crop.nozzle.delay;
    if (p >= len) continue;  // this command reaches no pixel
    // Closed gate: the command is delay's whatever the network says, nothing to learn.
    if (run.env.CommandIsDelays(e)) continue;
    try {
      double m[kMaxMaterials];
      run.env.PredictedChamber(e, m);
      const std::int64_t count = std::min<std::int64_t>(run.c.expert_horizon, len - p);
      ExpertCommand(
          run.setup.km, crop.nozzle.xi,
          std::span<const float>(crop.lab.data() + p * 3, static_cast<std::size_t>(count) * 3),
          std::span<const double>(crop.inverse.data() + p * n, static_cast<std::size_t>(count) * n),
          std::span<const double>(m, n), expert, ustar.data() + e * n,
          q.data() + static_cast<std::size_t>(e) * n * n);
      labelled[e] = 1;
    } catch (...) {
#pragma omp critical(fusedep_imitation_failure)
      failure = std::current_exception();
    }
  }
  if (failure) std::rethrow_exception(failure);
}

// Rolls out fresh crops, all stepped together: each step every crop's command is the expert's
// with probability beta, otherwise the policy's deterministic one; labelled states become
// samples (a kept fraction imitation_keep of them).
RoundRollout Rollout(ImitationRun& run, double beta) {
  const TrainConfig& c = run.c;
  const int n = run.setup.km.materials(), E = c.imitation_crops, X = run.env.extra_size();
  const bool log_residual = run.spec.action == ActionMode::kResidualLog;
  const bool delay_residual = run.spec.action == ActionMode::kDelayResidual;
  BatchEnv& env = run.env;
  for (int e = 0; e < E; ++e) {
    SampleCrop(run.setup, run.rng, run.crops[e]);
    const auto steps = static_cast<std::int64_t>(run.crops[e].lab.size() / 3);
    env.SetNozzle(e, run.crops[e].nozzle);
    env.Start(e, {run.crops[e].lab.data(), run.crops[e].inverse.data(), steps}, 0, steps);
  }
  const ActorKernel kernel(run.spec, c.network, run.model->ExportActor());
  std::vector<float> mean(static_cast<std::size_t>(E) * n);
  std::vector<double> ustar(static_cast<std::size_t>(E) * n),
      q(static_cast<std::size_t>(E) * n * n);
  std::vector<char> labelled(E);
  RoundRollout out;
  for (;;) {
    bool any = false;
    for (int e = 0; e < E; ++e) any = any || !env.done(e);
    if (!any) break;
    kernel.Forward(env.window(), env.extra(), E, mean.data(), c.threads);
    LabelStates(run, ustar, q, labelled);
    for (int e = 0; e < E; ++e) {
      if (env.done(e)) continue;
      const Crop& crop = run.crops[e];
      const std::int64_t t = env.step(e);
      const auto len = static_cast<std::int64_t>(crop.lab.size() / 3);
      if (labelled[e]) ++out.labels;
      if (labelled[e] && (c.imitation_keep >= 1.0 || run.rng.Uniform() < c.imitation_keep)) {
        std::vector<float>& f = out.fresh;
        const std::span<const float> w = env.window(e);
        f.insert(f.end(), w.begin(), w.end());
        const float* x = env.extra() + static_cast<std::size_t>(e) * X;
        f.insert(f.end(), x, x + X);
        const double* base =
            delay_residual ? env.delay_command(e)
                           : crop.inverse.data() + std::min(t + crop.nozzle.delay, len - 1) * n;
        for (int i = 0; i < n; ++i)
          f.push_back(log_residual || delay_residual
                          ? static_cast<float>(std::log(base[i] + kResidualLogEps))
                          : 0.0f);
        for (int i = 0; i < n; ++i) f.push_back(static_cast<float>(ustar[e * n + i]));
        for (int i = 0; i < n * n; ++i)
          f.push_back(static_cast<float>(q[static_cast<std::size_t>(e) * n * n + i]));
      }
      double u[kMaxMaterials];
      const bool use_expert = run.rng.Uniform() < beta && labelled[e];
      if (use_expert)
        std::copy_n(ustar.begin() + e * n, n, u);
      else
        env.Command(e, mean.data() + e * n, u);
      env.Advance(e, u);
      out.de_sum += DepositDeltaE76(run.setup.km, env.state(e).data(), crop.lab.data() + t * 3);
      ++out.deposits;
    }
  }
  return out;
}

// Fits the actor to the aggregate for imitation_epochs passes of shuffled batches, by Adam on
// sqrt((u - u*)^T (Q + ridge) (u - u*)); returns the last epoch's summed loss.
double Fit(ImitationRun& run) {
  const TrainConfig& c = run.c;
  const int n = run.setup.km.materials(), S = run.sample_floats;
  const int W = run.env.window_size(), X = run.env.extra_size();
  const int C = run.spec.WindowChannels(), L = run.spec.window;
  const auto total = static_cast<std::int64_t>(run.samples.size() / S);
  std::vector<std::int64_t> perm(static_cast<std::size_t>(total));
  std::vector<float> batch;
  std::iota(perm.begin(), perm.end(), std::int64_t{0});
  double loss_sum = 0;
  for (int epoch = 0; epoch < c.imitation_epochs; ++epoch) {
    for (std::int64_t i = total - 1; i > 0; --i)
      std::swap(perm[i], perm[run.rng.Next() % static_cast<std::uint64_t>(i + 1)]);
    loss_sum = 0;
    for (std::int64_t start = 0; start < total; start += c.imitation_batch) {
      const std::int64_t b = std::min<std::int64_t>(c.imitation_batch, total - start);
      batch.resize(static_cast<std::size_t>(b) * S);
      for (std::int64_t k = 0; k < b; ++k)
        std::copy_n(run.samples.begin() + perm[start + k] * S, S, batch.begin() + k * S);
      const torch::Tensor t = torch::from_blob(batch.data(), {b, S}, torch::kFloat32);
      const torch::Tensor w = t.slice(1, 0, W).reshape({b, C, L}).contiguous();
      const torch::Tensor x =
          X > 0 ? t.slice(1, W, W + X).contiguous() : torch::zeros({b, 1}, torch::kFloat32);
      const torch::Tensor z0 = t.slice(1, W + X, W + X + n);
      const torch::Tensor target = t.slice(1, W + X + n, W + X + 2 * n);
      const torch::Tensor qm = t.slice(1, W + X + 2 * n, S).reshape({b, n, n});
      torch::Tensor a = run.model->actor->forward(w, x);
      // delay_residual: the correction scaled by the gate (BatchEnv's extra, after P and D).
      if (run.spec.action == ActionMode::kDelayResidual) a = a * x.slice(1, 2 * n, 2 * n + 1);
      const torch::Tensor u = torch::softmax(z0 + a, 1);
      const torch::Tensor d = u - target;
      const torch::Tensor quad =
          torch::matmul(torch::matmul(d.unsqueeze(1), qm), d.unsqueeze(2)).reshape({b});
      const torch::Tensor ridge = qm.diagonal(0, 1, 2).mean(1) * c.imitation_ridge;
      // The predicted colour error the command adds, in DeltaE76 (not squared: a few states
      // with a very steep colour response, e.g. traces of black, must not dominate).
      const torch::Tensor loss = torch::sqrt(quad + ridge * (d * d).sum(1) + 1e-8).mean();
      run.optimizer.zero_grad();
      loss.backward();
      if (c.max_grad_norm > 0) torch::nn::utils::clip_grad_norm_(run.params, c.max_grad_norm);
      run.optimizer.step();
      loss_sum += loss.item<double>() * static_cast<double>(b);
    }
  }
  return loss_sum;
}

// The round's data, then the checkpoint that refers to it, then the curve.
void SaveRound(ImitationRun& run, const std::vector<float>& fresh) {
  std::filesystem::create_directories(run.run_dir / "imitation-data");
  WriteFileAtomically(RoundFile(run.run_dir, run.round - 1),
                      PackParts(kImitationMagic, kImitationVersion,
                                {std::string(reinterpret_cast<const char*>(fresh.data()),
                                             fresh.size() * sizeof(float))}));
  const std::string torch_bytes = SaveTrainingState(*run.model->actor, "actor.", run.optimizer);
  ImitationMeta meta;
  meta.config = run.setup.config_json;
  meta.round = run.round;
  meta.rng = run.rng.state();
  meta.elapsed = run.Elapsed();
  meta.best = run.best;
  meta.rows = run.rows;
  WriteFileAtomically(run.checkpoint_path(), PackImitationCheckpoint(meta, torch_bytes));
  WriteCurve(run.run_dir, run.rows, run.setup.naive, run.setup.shift, run.setup.delay);
}

// One round: rollout and labels, the fit, validation (keeping the best), the files. Returns the
// round's row and, in `rollout_seconds` and `labels`, what the progress report needs.
Row RunRound(ImitationRun& run, double& rollout_seconds, std::int64_t& labels) {
  const auto round_start = Clock::now();
  const double beta = std::pow(run.c.imitation_beta, run.round);
  const RoundRollout ro = Rollout(run, beta);
  rollout_seconds = std::chrono::duration<double>(Clock::now() - round_start).count();
  labels = ro.labels;
  run.AddSamples(ro.fresh);
  const auto total = static_cast<std::int64_t>(run.samples.size() / run.sample_floats);
  const double loss_sum = Fit(run);

  const ActorKernel fitted(run.spec, run.c.network, run.model->ExportActor());
  const Score s =
      ScorePolicy(fitted, {}, run.spec, run.setup.km, run.setup.validation, run.c.threads);
  ++run.round;
  if (s.de76 < run.best.de76) {
    run.best = s;
    Policy policy = MakePolicy(run, s, run.round);
    policy.Save(run.best_path());
    run.best_tensors = policy.tensors();
  }
  Row r;
  r.round = run.round;
  r.samples = total;
  r.expert_share = beta;
  r.rollout_de76 = ro.deposits ? ro.de_sum / static_cast<double>(ro.deposits) : 0;
  r.loss = total ? loss_sum / static_cast<double>(total) : 0;
  r.val_de76 = s.de76;
  r.val_psnr = s.psnr;
  r.wall = run.Elapsed();
  run.rows.push_back(r);
  SaveRound(run, ro.fresh);
  return r;
}

}  // namespace

ImitationResult Imitate(const TrainingSetup& setup, const std::filesystem::path& run_dir,
                        ActorCritic& model, bool resume, int stop_after,
                        const TrainProgressFn& progress) {
  ImitationRun run(setup, run_dir, model);
  const TrainConfig& c = setup.config;
  if (resume) Restore(run);
  const int stop = stop_after > 0 ? std::min(stop_after, c.imitation_rounds) : c.imitation_rounds;
  const int first_round = run.round;
  while (run.round < stop) {
    double rollout_seconds = 0;
    std::int64_t labels = 0;
    const Row r = RunRound(run, rollout_seconds, labels);
    if (!progress) continue;
    TrainProgress p;
    p.stage = "imitate";
    p.iteration = run.round;
    p.iterations = c.imitation_rounds;
    p.env_steps = r.samples;
    p.seconds = run.Elapsed();
    p.steps_per_second = rollout_seconds > 0 ? static_cast<double>(labels) / rollout_seconds : 0;
    p.mean_reward = -r.rollout_de76;
    p.val_de76 = r.val_de76;
    const double per = std::chrono::duration<double>(Clock::now() - run.t_start).count() /
                       static_cast<double>(run.round - first_round);
    p.eta_seconds = per * static_cast<double>(c.imitation_rounds - run.round);
    progress(p);
  }
  if (!run.rows.empty())  // also after a resume that had nothing left to do
    WriteCurve(run_dir, run.rows, setup.naive, setup.shift, setup.delay);
  ImitationResult result;
  result.rounds = run.round;
  result.finished = run.round >= c.imitation_rounds;
  result.seconds = run.Elapsed();
  result.best = run.best;
  if (result.finished && !run.best_tensors.empty()) model->ImportActor(run.best_tensors);
  return result;
}

}  // namespace fusedep::learn
