// Policy files (write, validate, read) and the exact segmented rollout along a print path.
#include "learn/policy.h"

#include <fmt/format.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>
#include <exception>
#include <nlohmann/json.hpp>
#include <thread>

#include "color/materials.h"
#include "learn/env.h"
#include "learn/kernel.h"
#include "util/error.h"
#include "util/files.h"
#include "util/json.h"

namespace fusedep::learn {
namespace {

using nlohmann::json;

constexpr char kMagic[16] = {'F', 'U', 'S', 'E', 'D', 'E', 'P',  '-',
                             'P', 'O', 'L', 'I', 'C', 'Y', '\n', '\0'};
constexpr std::uint32_t kVersion = 1;
constexpr std::uint64_t kMaxMetadata = 64ull << 20;
static_assert(std::endian::native == std::endian::little, "policy files are little-endian");

template <class T>
void Put(std::string& out, T v) {
  char b[sizeof(T)];
  std::memcpy(b, &v, sizeof(T));
  out.append(b, sizeof(T));
}

template <class T>
T Get(const std::string& in, std::size_t pos) {
  T v;
  std::memcpy(&v, in.data() + pos, sizeof(T));
  return v;
}

json InfoToJson(const PolicyInfo& info, const std::vector<TensorData>& tensors) {
  const ObservationSpec& o = info.observation;
  json j;
  j["format"] = "fusedep-policy";
  j["materials"] = o.materials;
  j["material_names"] = info.material_names;
  j["xi"] = info.xi;
  j["delay"] = o.delay;
  j["window"] = o.window;
  j["window_offset"] = o.window_offset;
  j["nozzle_state"] = o.nozzle_state;
  j["observe_inverse"] = o.observe_inverse;
  if (o.nozzle_inputs) {  // written only where it matters, so older policies' files are unchanged
    j["nozzle_inputs"] = true;
    j["nozzle_range"] = {{"xi", {info.range.xi_min, info.range.xi_max}},
                         {"delay", {info.range.delay_min, info.range.delay_max}}};
  }
  j["action"] = ToString(o.action);
  j["channels"] = info.network.channels;
  j["hidden"] = info.network.hidden;
  j["activation"] = ToString(info.network.activation);
  j["mean_command"] = info.mean_command;
  json list = json::array();
  for (const auto& t : tensors) list.push_back({{"name", t.name}, {"shape", t.shape}});
  j["tensors"] = list;
  j["config"] = info.config_json.empty() ? json::object() : json::parse(info.config_json);
  j["summary"] = info.summary_json.empty() ? json::object() : json::parse(info.summary_json);
  return j;
}

// An integer field within [lo, hi].
int IntIn(const JsonField& f, int lo, int hi) { return static_cast<int>(f.IntegerIn(lo, hi)); }

PolicyInfo InfoFromJson(const JsonField& j) {
  if (j["format"].String() != "fusedep-policy")
    throw Error("metadata \"format\" is not fusedep-policy");
  PolicyInfo info;
  ObservationSpec& o = info.observation;
  o.materials = IntIn(j["materials"], 1, kMaxMaterials);
  o.delay = IntIn(j["delay"], 0, 64);
  o.window = IntIn(j["window"], 1, 256);
  o.window_offset = IntIn(j["window_offset"], 0, 256);
  o.nozzle_state = j["nozzle_state"].Bool();
  o.observe_inverse = j["observe_inverse"].Bool();
  o.nozzle_inputs = j["nozzle_inputs"].present() && j["nozzle_inputs"].Bool();
  o.action = ParseActionMode(j["action"].String());
  info.network.activation = ParseActivation(j["activation"].String());
  info.mean_command = j["mean_command"].Bool();
  info.network.hidden = IntIn(j["hidden"], 1, 8192);
  const JsonField channels = j["channels"];
  if (channels.size() != 3)
    throw Error("metadata field \"channels\" must list three filter counts");
  info.network.channels.clear();
  for (std::size_t k = 0; k < 3; ++k) info.network.channels.push_back(IntIn(channels[k], 1, 1024));
  info.xi = j["xi"].Number();
  if (!(info.xi > 0 && info.xi <= 1)) throw Error("metadata field \"xi\" is outside (0, 1]");
  info.range = {info.xi, info.xi, o.delay, o.delay};
  if (o.nozzle_inputs) {
    const JsonField range = j["nozzle_range"];
    const JsonField xi = range["xi"], delay = range["delay"];
    if (xi.size() != 2 || delay.size() != 2)
      throw Error("metadata field \"nozzle_range\" must give xi and delay as [lo, hi]");
    info.range.xi_min = xi[0].Number(), info.range.xi_max = xi[1].Number();
    info.range.delay_min = IntIn(delay[0], 0, o.delay),
    info.range.delay_max = IntIn(delay[1], 0, o.delay);
    if (!(info.range.xi_min > 0 && info.range.xi_min <= info.range.xi_max &&
          info.range.xi_max <= 1) ||
        info.range.delay_min > info.range.delay_max)
      throw Error("metadata field \"nozzle_range\" is not a range inside xi (0, 1]");
  }
  if (o.action == ActionMode::kDelayResidual && !o.nozzle_inputs)
    throw Error("metadata: action delay_residual needs nozzle_inputs");
  // Optional: names that are not strings are skipped, as policies written before them had none.
  const JsonField names = j["material_names"];
  if (names.present() && names.value().is_array())
    for (std::size_t k = 0; k < names.size(); ++k)
      if (names[k].value().is_string()) info.material_names.push_back(names[k].String());
  if (!info.material_names.empty() && static_cast<int>(info.material_names.size()) != o.materials)
    throw Error("metadata lists a different number of material names than materials");
  if (j["config"].present()) info.config_json = j["config"].value().dump(2);
  if (j["summary"].present()) info.summary_json = j["summary"].value().dump(2);
  return info;
}

// Action means for every slot of `env` that is not done. With the delay_residual action a slot
// whose gate is closed issues delay's command whatever the network says, so only the open slots
// are gathered into a batch and evaluated (the kernel gives each sample the same bits in any
// batch); the closed ones get a zero mean.
class GatedActor {
 public:
  GatedActor(const ActorKernel& kernel, const BatchEnv& env)
      : kernel_(kernel),
        gated_(env.spec().action == ActionMode::kDelayResidual),
        w_(env.window_size()),
        x_(env.extra_size()),
        n_(env.materials()) {}

  void Act(const BatchEnv& env, float* mean) {
    const int slots = env.slots();
    if (!gated_) {
      kernel_.Forward(env.window(), env.extra(), slots, mean, 1);
      return;
    }
    open_.clear();
    for (int e = 0; e < slots; ++e)
      if (!env.done(e) && env.gate(e) > 0.0) open_.push_back(e);
    std::fill(mean, mean + static_cast<std::size_t>(slots) * n_, 0.0f);
    if (open_.empty()) return;
    const auto count = static_cast<std::size_t>(open_.size());
    window_.resize(count * w_);
    extra_.resize(count * std::max(x_, 1));
    packed_.resize(count * n_);
    for (std::size_t k = 0; k < count; ++k) {
      const std::size_t e = static_cast<std::size_t>(open_[k]);
      std::copy_n(env.window() + e * w_, w_, window_.begin() + k * w_);
      std::copy_n(env.extra() + e * x_, x_, extra_.begin() + k * x_);
    }
    kernel_.Forward(window_.data(), extra_.data(), static_cast<int>(count), packed_.data(), 1);
    for (std::size_t k = 0; k < count; ++k)
      std::copy_n(packed_.begin() + k * n_, n_, mean + static_cast<std::size_t>(open_[k]) * n_);
  }

 private:
  const ActorKernel& kernel_;
  bool gated_;
  int w_, x_, n_;
  std::vector<int> open_;
  std::vector<float> window_, extra_, packed_;
};

// The segments of a rollout along a path: segment k covers steps [begin(k), begin(k + 1)); the
// first pass leaves each segment's guessed start state and its end state (state_size each).
struct Segments {
  Sequence seq;
  std::int64_t length = 0;  // steps per segment
  int state_size = 0;
  std::vector<double> guess, end_state;
  std::int64_t begin(int k) const {
    return std::min(seq.length, static_cast<std::int64_t>(k) * length);
  }
};

// The first pass over segments [k0, k0 + count), stepped as one batch in one environment: the
// policy run over the warm-up before each segment from the reset state (the guess of its start
// state), then every segment from its guess (segment 0 from the true reset state), its commands
// written into `out`.
void FirstPass(const ActorKernel& kernel, const ObservationSpec& spec, const KubelkaMunk& km,
               const NozzleParams& nozzle, const std::vector<float>& sigma, int warmup, int k0,
               int count, Segments& s, Mixtures& out, PolicyTrace* trace) {
  const int n = km.materials();
  BatchEnv env(spec, km, nozzle, count);
  env.SetMeanCommand(sigma);
  GatedActor actor(kernel, env);
  std::vector<float> mean(static_cast<std::size_t>(count) * n);
  std::vector<double> commands(static_cast<std::size_t>(count) * n);
  std::vector<std::int64_t> at(static_cast<std::size_t>(count));
  auto all_done = [&] {
    for (int k = 0; k < count; ++k)
      if (!env.done(k)) return false;
    return true;
  };
  auto keep_states = [&](std::vector<double>& into) {
    for (int k = 0; k < count; ++k) {
      auto st = env.state(k);
      std::copy(st.begin(), st.end(),
                into.begin() + static_cast<std::ptrdiff_t>(k0 + k) * s.state_size);
    }
  };
  for (int k = 0; k < count; ++k)
    env.Start(k, s.seq, std::max<std::int64_t>(0, s.begin(k0 + k) - warmup), s.begin(k0 + k));
  while (!all_done()) {
    actor.Act(env, mean.data());
    env.Step(mean.data(), nullptr, nullptr, nullptr);
  }
  keep_states(s.guess);
  for (int k = 0; k < count; ++k)
    env.Start(
        k, s.seq, s.begin(k0 + k), s.begin(k0 + k + 1),
        k0 + k == 0 ? nullptr : s.guess.data() + static_cast<std::size_t>(k0 + k) * s.state_size);
  while (!all_done()) {
    for (int k = 0; k < count; ++k) {
      at[k] = env.step(k);
      if (trace && at[k] < s.begin(k0 + k + 1)) trace->delay[at[k]] = env.CommandIsDelays(k);
    }
    actor.Act(env, mean.data());
    env.Step(mean.data(), commands.data(), nullptr, nullptr);
    for (int k = 0; k < count; ++k)
      if (at[k] < s.begin(k0 + k + 1)) {
        std::copy_n(commands.begin() + k * n, n, out.row(at[k]).begin());
        if (trace) std::copy_n(mean.begin() + k * n, n, trace->actions.begin() + at[k] * n);
      }
  }
  keep_states(s.end_state);
}

}  // namespace

struct Policy::Impl {
  PolicyInfo info;
  std::vector<TensorData> tensors;
  ActorKernel kernel;
  Impl(PolicyInfo i, std::vector<TensorData> t)
      : info(std::move(i)),
        tensors(std::move(t)),
        kernel(info.observation, info.network, tensors) {}
};

Policy::Policy(PolicyInfo info, std::vector<TensorData> actor)
    : impl_(std::make_unique<Impl>(std::move(info), std::move(actor))) {}
Policy::Policy(Policy&&) noexcept = default;
Policy& Policy::operator=(Policy&&) noexcept = default;
Policy::~Policy() = default;

const PolicyInfo& Policy::info() const { return impl_->info; }
const std::vector<TensorData>& Policy::tensors() const { return impl_->tensors; }

void Policy::Act(const float* window, const float* extra, int batch, float* mean,
                 int threads) const {
  impl_->kernel.Forward(window, extra, batch, mean, threads);
}

std::vector<float> Policy::Sigma() const {
  if (!impl_->info.mean_command) return {};
  for (const auto& t : impl_->tensors)
    if (t.name == "log_std") {
      std::vector<float> s(t.values.size());
      for (std::size_t i = 0; i < s.size(); ++i) s[i] = std::exp(t.values[i]);
      return s;
    }
  return {};
}

void Policy::CheckCompatible(int materials, const NozzleParams& nozzle) const {
  const ObservationSpec& o = impl_->info.observation;
  if (materials != o.materials)
    throw Error(fmt::format(
        "the policy was trained for {} materials, the printer has {}: train a policy for these "
        "materials (fusedep train), or plan with delay or optimal, which work with any",
        o.materials, materials));
  if (o.nozzle_inputs) {
    if (!impl_->info.range.Contains(nozzle))
      throw Error(fmt::format(
          "the policy was trained for nozzles with {}, the printer's nozzle has xi {:g} and delay "
          "{} steps: train a policy for this nozzle (fusedep train with xi_range and "
          "delay_range), or plan with delay or optimal, which work with any",
          impl_->info.range.ToString(), nozzle.xi, nozzle.delay));
    return;
  }
  if (o.nozzle_state && nozzle.delay != o.delay)
    throw Error(fmt::format(
        "the policy observes a nozzle with delay {}, the printer's delay is {}: train a policy "
        "for this nozzle (fusedep train), or plan with delay or optimal, which work with any",
        o.delay, nozzle.delay));
}

std::string Policy::Serialize() const {
  const std::string meta = InfoToJson(impl_->info, impl_->tensors).dump(1);
  std::string out(kMagic, sizeof(kMagic));
  Put<std::uint32_t>(out, kVersion);
  Put<std::uint64_t>(out, meta.size());
  out += meta;
  for (const auto& t : impl_->tensors)
    out.append(reinterpret_cast<const char*>(t.values.data()), t.values.size() * sizeof(float));
  Put<std::uint64_t>(out, Fnv1a64(out));
  return out;
}

void Policy::Save(const std::filesystem::path& file) const {
  WriteFileAtomically(file, Serialize());
}

Policy ParsePolicy(const std::string& bytes, const std::string& origin) {
  auto fail = [&](const std::string& why) {
    return Error(fmt::format("policy file {}: {}", origin, why));
  };
  const std::size_t head = sizeof(kMagic) + 4 + 8;
  if (bytes.size() < head + 8) throw fail("too short to be a policy file (truncated?)");
  if (std::memcmp(bytes.data(), kMagic, sizeof(kMagic)) != 0)
    throw fail("not a fusedep policy file (bad magic)");
  const auto version = Get<std::uint32_t>(bytes, sizeof(kMagic));
  if (version != kVersion)
    throw fail(fmt::format("format version {} is not supported (expected {})", version, kVersion));
  const auto checksum = Get<std::uint64_t>(bytes, bytes.size() - 8);
  if (Fnv1a64(std::string_view(bytes.data(), bytes.size() - 8)) != checksum)
    throw fail("checksum mismatch: the file is corrupt or truncated");
  const auto meta_len = Get<std::uint64_t>(bytes, sizeof(kMagic) + 4);
  if (meta_len > kMaxMetadata || meta_len > bytes.size() - head - 8)
    throw fail("metadata length is out of range");
  json meta;
  try {
    meta = ParseJson(std::string_view(bytes).substr(head, meta_len), "metadata");
  } catch (const Error& e) {
    throw fail(e.what());
  }
  PolicyInfo info;
  std::vector<TensorShape> expected;
  try {
    info = InfoFromJson(JsonField(meta, "metadata"));
    expected = NetShapes(info.observation, info.network, info.observation.materials, true);
  } catch (const Error& e) {
    throw fail(e.what());
  } catch (const json::exception& e) {
    throw fail(fmt::format("metadata: {}", e.what()));
  }
  if (!meta.contains("tensors") || !meta["tensors"].is_array() ||
      meta["tensors"].size() != expected.size())
    throw fail(fmt::format("the tensor list does not match a {}-activation network",
                           ToString(info.network.activation)));
  std::vector<TensorData> tensors;
  std::size_t pos = head + meta_len;
  const std::size_t data_end = bytes.size() - 8;
  for (std::size_t k = 0; k < expected.size(); ++k) {
    const JsonField t = JsonField(meta, "metadata")["tensors"][k];
    TensorData d;
    try {
      d.name = t["name"].String();
      const JsonField shape = t["shape"];
      for (std::size_t i = 0; i < shape.size(); ++i) d.shape.push_back(shape[i].Integer());
    } catch (const Error& e) {
      throw fail(e.what());
    }
    if (d.name != expected[k].name || d.shape != expected[k].shape)
      throw fail(fmt::format(
          "tensor {} ({}) does not match the declared network (window {}, activation {}, {} "
          "materials): expected {}",
          k, d.name, info.observation.window, ToString(info.network.activation),
          info.observation.materials, expected[k].name));
    std::size_t count = 1;
    for (auto s : d.shape) count *= static_cast<std::size_t>(s);
    if (count > (data_end - pos) / sizeof(float)) throw fail("tensor data is truncated");
    d.values.resize(count);
    std::memcpy(d.values.data(), bytes.data() + pos, count * sizeof(float));
    pos += count * sizeof(float);
    for (float v : d.values)
      if (!std::isfinite(v)) throw fail(fmt::format("tensor {} holds non-finite values", d.name));
    tensors.push_back(std::move(d));
  }
  if (pos != data_end) throw fail("unexpected bytes after the tensor data");
  try {
    return Policy(std::move(info), std::move(tensors));
  } catch (const Error& e) {
    throw fail(e.what());
  }
}

Policy LoadPolicy(const std::filesystem::path& file) {
  return ParsePolicy(ReadFile(file, kMaxPolicyBytes), file.string());
}

std::filesystem::path DefaultPolicyPath() {
  // data/materials/<file> -> the source tree (or install prefix) root.
  const std::filesystem::path root =
      DefaultMaterialsPath().parent_path().parent_path().parent_path();
  return root / "models" / "default-policy.pt";
}

Mixtures Policy::Commands(std::span<const float> target_lab, const Mixtures& inverse,
                          const KubelkaMunk& km, const NozzleParams& nozzle,
                          const PolicyRunOptions& options, PolicyRunStats* stats,
                          PolicyTrace* trace) const {
  const int n = km.materials();
  CheckCompatible(n, nozzle);
  if (inverse.materials != n)
    throw Error(fmt::format("inverse mixtures have {} materials, the printer has {}",
                            inverse.materials, n));
  const auto steps = static_cast<std::int64_t>(inverse.rows());
  if (target_lab.size() != static_cast<std::size_t>(steps) * 3)
    throw Error(
        fmt::format("{} target colours for {} inverse mixtures", target_lab.size() / 3, steps));
  if (options.segment_steps < 0 || options.warmup < 0)
    throw Error("policy rollout: segment_steps and warmup must be >= 0");
  int threads = options.threads > 0
                    ? options.threads
                    : static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  Mixtures out(static_cast<std::size_t>(steps), n);
  if (trace) {
    trace->actions.assign(static_cast<std::size_t>(steps) * n, 0.0f);
    trace->delay.assign(static_cast<std::size_t>(steps), 0);
  }
  PolicyRunStats local;
  if (steps == 0) {
    if (stats) *stats = local;
    return out;
  }
  const Sequence seq{target_lab.data(), inverse.w.data(), steps};
  const std::int64_t seg =
      options.segment_steps == 0 ? steps : std::min(options.segment_steps, steps);
  const auto k_count = static_cast<int>((steps + seg - 1) / seg);
  local.segments = k_count;
  auto begin_of = [&](int k) { return std::min(steps, static_cast<std::int64_t>(k) * seg); };

  const std::vector<float> sigma = Sigma();
  const int state_size = BatchEnv(impl_->info.observation, km, nozzle, 1).state_size();
  // The first pass (FirstPass): the segments split into one group per thread, each group
  // stepped as one batch in its own environment: one parallel region for the whole rollout, not
  // one per step.
  Segments segments;
  segments.seq = seq;
  segments.length = seg;
  segments.state_size = state_size;
  segments.guess.resize(static_cast<std::size_t>(k_count) * state_size);
  segments.end_state.resize(static_cast<std::size_t>(k_count) * state_size);
  const std::vector<double>& guess = segments.guess;
  const std::vector<double>& end_state = segments.end_state;
  const int groups = std::min(threads, k_count);
  auto group_begin = [&](int g) {
    return static_cast<int>(static_cast<std::int64_t>(k_count) * g / groups);
  };
  std::exception_ptr failure;
#pragma omp parallel for num_threads(groups) schedule(static, 1)
  for (int g = 0; g < groups; ++g) {
    try {
      const int k0 = group_begin(g);
      FirstPass(impl_->kernel, impl_->info.observation, km, nozzle, sigma, options.warmup, k0,
                group_begin(g + 1) - k0, segments, out, trace);
    } catch (...) {
#pragma omp critical(fusedep_policy_rollout_failure)
      failure = std::current_exception();
    }
  }
  if (failure) std::rethrow_exception(failure);
  // Repair, in path order: a segment whose guess was not the true start state is re-run from
  // the true state, beside a shadow nozzle that replays the first run's commands from the
  // guess; once both states agree bit for bit the rest of the first run is exact.
  BatchEnv one(impl_->info.observation, km, nozzle, 1);
  BatchEnv shadow(impl_->info.observation, km, nozzle, 1);
  one.SetMeanCommand(sigma);
  GatedActor one_actor(impl_->kernel, one);
  std::vector<double> truth(end_state.begin(), end_state.begin() + state_size);
  std::vector<float> action(n);
  std::vector<double> u(n);
  for (int k = 1; k < k_count; ++k) {
    const double* g = guess.data() + static_cast<std::size_t>(k) * state_size;
    const double* e = end_state.data() + static_cast<std::size_t>(k) * state_size;
    if (std::memcmp(truth.data(), g, sizeof(double) * state_size) == 0) {
      std::copy(e, e + state_size, truth.begin());
      continue;
    }
    ++local.rerun_segments;
    one.Start(0, seq, begin_of(k), begin_of(k + 1), truth.data());
    shadow.Start(0, seq, begin_of(k), begin_of(k + 1), g);
    bool met = false;
    while (!one.done(0)) {
      if (std::memcmp(one.state(0).data(), shadow.state(0).data(), sizeof(double) * state_size) ==
          0) {
        met = true;
        break;
      }
      const std::int64_t t = one.step(0);
      if (trace) trace->delay[t] = one.CommandIsDelays(0);
      // The shadow replays the first run's command (exactly: an action of zero correction
      // would not reproduce it, so it is stepped with the stored command itself).
      shadow.Advance(0, out.row(t).data());
      one_actor.Act(one, action.data());
      one.Step(action.data(), u.data(), nullptr, nullptr);
      std::copy(u.begin(), u.end(), out.row(t).begin());
      if (trace) std::copy(action.begin(), action.end(), trace->actions.begin() + t * n);
      ++local.rerun_steps;
    }
    if (met) {
      std::copy(e, e + state_size, truth.begin());
    } else {
      ++local.unconverged;
      auto s = one.state(0);
      std::copy(s.begin(), s.end(), truth.begin());
    }
  }
  if (stats) *stats = local;
  return out;
}

}  // namespace fusedep::learn
