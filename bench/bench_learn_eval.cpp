// Scores a policy against the other controllers on images, and times the learned controller:
//   bench_learn_eval --policy FILE [--width PX] [--speed-width PX] IMAGE...
// Prints a markdown table (PSNR, SSIM, mean DeltaE76 against the gamut-mapped target, seconds)
// and the learned controller's throughput in pixels/s on one image resized to --speed-width.
#include <fmt/format.h>

#include <chrono>
#include <cstdio>
#include <exception>
#include <string>
#include <vector>

#include "color/gamut.h"
#include "color/materials.h"
#include "control/controller.h"
#include "control/image_job.h"
#include "control/optimal.h"
#include "eval/metrics.h"
#include "image/image.h"
#include "learn/policy.h"
#include "print/path.h"
#include "print/simulate.h"

namespace {

using namespace fusedep;
using Clock = std::chrono::steady_clock;

struct Prepared {
  GamutMapped mapped;
  Path path = Path::Serpentine(1, 1);
  Job job;
};

Prepared Prepare(const GamutMap& gamut, const Image& image) {
  Prepared p;
  p.mapped = gamut.Map(image);
  p.path = Path::Serpentine(image.width, image.height);
  return p;
}

void FillJob(Prepared& p, const KubelkaMunk& km) { p.job = ImageJob(p.path, p.mapped, km, {}); }

}  // namespace

int main(int argc, char** argv) {
  std::string policy_file;
  int width = 0, speed_width = 1000;
  bool speed_only = false;
  std::vector<std::string> images;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--policy" && i + 1 < argc) {
      policy_file = argv[++i];
    } else if (a == "--width" && i + 1 < argc) {
      width = std::stoi(argv[++i]);
    } else if (a == "--speed-only") {
      speed_only = true;
    } else if (a == "--speed-width" && i + 1 < argc) {
      speed_width = std::stoi(argv[++i]);
    } else {
      images.push_back(a);
    }
  }
  try {
    const Materials materials = LoadMaterials(DefaultMaterialsPath());
    const KubelkaMunk km(materials);
    const GamutMap gamut = GamutMap::LoadOrBuild(materials, GamutOptions{}, DefaultCacheDir());
    const learn::Policy policy = learn::LoadPolicy(
        policy_file.empty() ? learn::DefaultPolicyPath() : std::filesystem::path(policy_file));
    NozzleParams nozzle;  // the paper's nozzle: xi 0.6, delay 5
    struct Entry {
      std::string name;
      double psnr = 0, ssim = 0, de76 = 0, seconds = 0;
    };
    std::vector<std::string> names = {
        "naive", "shift", "delay", "optimal-h15", "optimal", "learned", "learned (mean action)"};
    learn::PolicyInfo plain_info = policy.info();
    plain_info.mean_command = false;
    const learn::Policy plain(plain_info, policy.tensors());
    std::vector<Entry> mean(names.size());
    fmt::print("| image | controller | PSNR (dB) | SSIM | mean DeltaE76 | seconds |\n");
    fmt::print("| --- | --- | --- | --- | --- | --- |\n");
    for (const auto& file : images) {
      if (speed_only) break;
      Image img = LoadImage(file);
      if (width > 0) img = ResizeToWidth(img, width);
      Prepared p = Prepare(gamut, img);
      FillJob(p, km);
      p.job.nozzle = nozzle;
      for (std::size_t c = 0; c < names.size(); ++c) {
        const auto t0 = Clock::now();
        Mixtures u;
        if (names[c] == "learned") {
          u = policy.Commands(p.job.target_lab, p.job.inverse, km, nozzle);
        } else if (names[c] == "learned (mean action)") {
          u = plain.Commands(p.job.target_lab, p.job.inverse, km, nozzle);
        } else if (names[c] == "shift") {
          u = PlainShift(p.job.inverse, nozzle);
        } else if (names[c] == "optimal-h15") {
          ControllerOptions o;
          o.optimal.horizon = 15;
          u = MakeOptimalController(o)->Plan(p.job);
        } else {
          u = MakeController(names[c])->Plan(p.job);
        }
        const double seconds = std::chrono::duration<double>(Clock::now() - t0).count();
        const Canvas canvas = Simulate(p.path, u, km, nozzle);
        Entry e{names[c], Psnr(canvas.srgb, p.mapped.srgb),
                Ssim(canvas.srgb, p.mapped.srgb, img.width, img.height),
                MeanDeltaE76(canvas.srgb, p.mapped.srgb), seconds};
        fmt::print("| {} | {} | {:.2f} | {:.4f} | {:.2f} | {:.2f} |\n",
                   std::filesystem::path(file).stem().string(), e.name, e.psnr, e.ssim, e.de76,
                   e.seconds);
        mean[c].psnr += e.psnr / images.size();
        mean[c].ssim += e.ssim / images.size();
        mean[c].de76 += e.de76 / images.size();
        mean[c].seconds += e.seconds / images.size();
      }
      std::fflush(stdout);
    }
    for (std::size_t c = 0; c < names.size(); ++c)
      fmt::print("| **mean** | {} | {:.2f} | {:.4f} | {:.2f} | {:.2f} |\n", names[c], mean[c].psnr,
                 mean[c].ssim, mean[c].de76, mean[c].seconds);
    if (speed_width > 0 && !images.empty()) {
      Image img = ResizeToWidth(LoadImage(images[0]), speed_width);
      Prepared p = Prepare(gamut, img);
      FillJob(p, km);
      for (std::int64_t segment : {std::int64_t{2048}, std::int64_t{0}})
        for (int threads : {1, 2}) {
          if (segment == 0 && threads == 2) continue;
          learn::PolicyRunOptions o;
          o.threads = threads;
          o.segment_steps = segment;
          learn::PolicyRunStats stats;
          const auto t0 = Clock::now();
          const Mixtures u =
              policy.Commands(p.job.target_lab, p.job.inverse, km, nozzle, o, &stats);
          const double s = std::chrono::duration<double>(Clock::now() - t0).count();
          fmt::print(
              "learned controller, {}x{} px, segments of {}, {} thread(s): {:.2f} s, {:.0f} "
              "pixels/s ({} segments, "
              "{} re-run from the true state, {} steps re-run, {} unconverged)\n",
              img.width, img.height, segment, threads, s, static_cast<double>(img.Pixels()) / s,
              stats.segments, stats.rerun_segments, stats.rerun_steps, stats.unconverged);
        }
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "error: %s\n", e.what());
    return 1;
  }
  return 0;
}
