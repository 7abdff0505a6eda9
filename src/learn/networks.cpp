// Actor and critic in LibTorch: layers, activations, initialisation, Gaussian log-density.
#include "learn/networks.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <numbers>
#include <sstream>

#include "util/error.h"

namespace fusedep::learn {
namespace {

void InitOrthogonal(torch::nn::Module& layer, double gain) {
  torch::NoGradGuard guard;
  torch::Tensor w = layer.named_parameters(false)["weight"];
  torch::Tensor b = layer.named_parameters(false)["bias"];
  if (gain == 0) {
    w.zero_();
  } else {
    torch::nn::init::orthogonal_(w, gain);
  }
  b.zero_();
}

// SIREN initialisation (Sitzmann et al. 2020): first layer U(-1/fan_in, 1/fan_in), later
// layers U(-sqrt(6/fan_in)/omega, +sqrt(6/fan_in)/omega); biases U(-1/sqrt(fan_in), ...), the
// LibTorch default. fan_in of a convolution is in_channels x kernel.
void InitSiren(torch::nn::Module& layer, std::int64_t fan_in, bool first) {
  torch::NoGradGuard guard;
  torch::Tensor w = layer.named_parameters(false)["weight"];
  torch::Tensor b = layer.named_parameters(false)["bias"];
  const double bound =
      first ? 1.0 / fan_in : std::sqrt(6.0 / static_cast<double>(fan_in)) / kSirenOmega;
  w.uniform_(-bound, bound);
  const double bb = 1.0 / std::sqrt(static_cast<double>(fan_in));
  b.uniform_(-bb, bb);
}

}  // namespace

NetImpl::NetImpl(const ObservationSpec& obs, const NetworkSpec& net, int outputs, double head_gain)
    : activation_(net.activation), extra_(obs.ExtraSize()) {
  const std::int64_t L = obs.window;
  const std::int64_t c0 = obs.WindowChannels();
  const std::int64_t c1 = net.channels.at(0), c2 = net.channels.at(1), c3 = net.channels.at(2);
  auto conv = [](std::int64_t in, std::int64_t out) {
    return torch::nn::Conv1d(torch::nn::Conv1dOptions(in, out, 3).padding(1));
  };
  conv0_ = register_module("conv0", conv(c0, c1));
  conv1_ = register_module("conv1", conv(c1, c2));
  conv2_ = register_module("conv2", conv(c2, c3));
  if (activation_ == Activation::kPaper) {
    auto ln = [](std::vector<std::int64_t> shape) {
      return torch::nn::LayerNorm(torch::nn::LayerNormOptions(shape).eps(kLayerNormEps));
    };
    ln0_ = register_module("ln0", ln({c1, L}));
    ln1_ = register_module("ln1", ln({c2, L}));
    ln2_ = register_module("ln2", ln({c3, L}));
  }
  fc_ = register_module("fc", torch::nn::Linear(c3 * L + extra_, net.hidden));
  if (activation_ == Activation::kPaper)
    ln_fc_ = register_module(
        "ln_fc",
        torch::nn::LayerNorm(torch::nn::LayerNormOptions({net.hidden}).eps(kLayerNormEps)));
  head_ = register_module("head", torch::nn::Linear(net.hidden, outputs));

  if (activation_ == Activation::kSiren) {
    InitSiren(*conv0_, c0 * 3, true);
    InitSiren(*conv1_, c1 * 3, false);
    InitSiren(*conv2_, c2 * 3, false);
    InitSiren(*fc_, c3 * L + extra_, false);
  } else {
    const double gain = std::sqrt(2.0);
    InitOrthogonal(*conv0_, gain);
    InitOrthogonal(*conv1_, gain);
    InitOrthogonal(*conv2_, gain);
    InitOrthogonal(*fc_, gain);
  }
  InitOrthogonal(*head_, head_gain);
}

torch::Tensor NetImpl::Act(const torch::Tensor& x, torch::nn::LayerNorm& ln) {
  switch (activation_) {
    case Activation::kSiren:
      return torch::sin(kSirenOmega * x);
    case Activation::kPaper:
      return torch::sin(kPaperSineScale * ln->forward(x));
    default:
      return torch::relu(x);
  }
}

torch::Tensor NetImpl::forward(const torch::Tensor& window, const torch::Tensor& extra) {
  torch::Tensor x = Act(conv0_->forward(window), ln0_);
  x = Act(conv1_->forward(x), ln1_);
  x = Act(conv2_->forward(x), ln2_);
  x = x.flatten(1);
  if (extra_ > 0) x = torch::cat({x, extra}, 1);
  x = Act(fc_->forward(x), ln_fc_);
  return head_->forward(x);
}

ActorCriticImpl::ActorCriticImpl(const ObservationSpec& obs, const NetworkSpec& net,
                                 double init_log_std, double actor_head_gain,
                                 double critic_head_gain) {
  actor = register_module("actor", Net(obs, net, obs.materials, actor_head_gain));
  critic = register_module("critic", Net(obs, net, 1, critic_head_gain));
  log_std = register_parameter("log_std", torch::full({obs.materials}, init_log_std));
}

std::vector<TensorData> ActorCriticImpl::ExportActor() {
  torch::NoGradGuard guard;
  std::vector<TensorData> out;
  auto add = [&](const std::string& name, const torch::Tensor& t) {
    TensorData d;
    d.name = name;
    d.shape = t.sizes().vec();
    torch::Tensor c = t.detach().to(torch::kFloat32).contiguous();
    d.values.assign(c.data_ptr<float>(), c.data_ptr<float>() + c.numel());
    out.push_back(std::move(d));
  };
  for (const auto& p : actor->named_parameters(true)) add(p.key(), p.value());
  add("log_std", log_std);
  return out;
}

void ActorCriticImpl::ImportActor(const std::vector<TensorData>& tensors) {
  torch::NoGradGuard guard;
  auto set = [&](const std::string& name, torch::Tensor& target) {
    const auto it = std::find_if(tensors.begin(), tensors.end(),
                                 [&](const TensorData& d) { return d.name == name; });
    if (it == tensors.end()) throw Error(fmt::format("actor tensor \"{}\" is missing", name));
    if (it->shape != target.sizes().vec())
      throw Error(fmt::format("actor tensor \"{}\" has the wrong shape", name));
    std::vector<float> values(it->values);
    target.copy_(torch::from_blob(values.data(), target.sizes(), torch::kFloat32));
  };
  for (auto& p : actor->named_parameters(true)) set(p.key(), p.value());
  set("log_std", log_std);
}

std::string SaveTrainingState(torch::nn::Module& module, const std::string& prefix,
                              torch::optim::Optimizer& optimizer) {
  torch::serialize::OutputArchive archive;
  for (const auto& p : module.named_parameters(true))
    archive.write(prefix + p.key(), p.value().detach());
  torch::serialize::OutputArchive opt;
  optimizer.save(opt);
  archive.write("optimizer", opt);
  std::ostringstream out;
  archive.save_to(out);
  return out.str();
}

void LoadTrainingState(const std::string& bytes, torch::nn::Module& module,
                       const std::string& prefix, torch::optim::Optimizer& optimizer,
                       const std::string& origin) {
  try {
    torch::serialize::InputArchive archive;
    std::istringstream in(bytes);
    archive.load_from(in);
    torch::NoGradGuard guard;
    for (auto& p : module.named_parameters(true)) {
      torch::Tensor t;
      archive.read(prefix + p.key(), t);
      if (!t.sizes().equals(p.value().sizes()))
        throw Error(fmt::format("{}: parameter shapes differ", origin));
      p.value().copy_(t);
    }
    torch::serialize::InputArchive opt;
    archive.read("optimizer", opt);
    optimizer.load(opt);
  } catch (const c10::Error& e) {
    throw Error(fmt::format("{}: unreadable networks: {}", origin, e.what_without_backtrace()));
  }
}

torch::Tensor GaussianLogProb(const torch::Tensor& mean, const torch::Tensor& log_std,
                              const torch::Tensor& action) {
  const double half_log_2pi = 0.5 * std::log(2.0 * std::numbers::pi);
  const torch::Tensor z = (action - mean) * torch::exp(-log_std);
  return (-0.5 * z * z - log_std - half_log_2pi).sum(-1);
}

torch::Tensor GaussianEntropy(const torch::Tensor& log_std) {
  const double c = 0.5 * (1.0 + std::log(2.0 * std::numbers::pi));
  return (log_std + c).sum();
}

}  // namespace fusedep::learn
