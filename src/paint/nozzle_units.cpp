// The nozzle in physical units: the file, and its exact sampling at equal-volume steps.
#include "paint/nozzle_units.h"

#include <fmt/format.h>

#include <cmath>
#include <nlohmann/json.hpp>

#include "util/error.h"
#include "util/files.h"
#include "util/json.h"
#include "util/text.h"

namespace fusedep {

namespace {

// A volume field (mm^3) in [0, kMaxNozzleVolume], or (0, kMaxNozzleVolume] without zero_ok.
double Volume(const JsonField& f, bool zero_ok) {
  if (!f.present()) throw Error(fmt::format("{} is missing (mm^3)", f.name()));
  const double x = f.Number();
  if (!std::isfinite(x) || x < 0 || (!zero_ok && x == 0) || x > kMaxNozzleVolume)
    throw Error(fmt::format("{} is {}; it must be {} 0 and at most {} mm^3", f.name(), x,
                            zero_ok ? ">=" : ">", kMaxNozzleVolume));
  return x;
}

}  // namespace

VolumeNozzle VolumeNozzleFromJson(const nlohmann::json& j, const std::string& source) {
  if (!j.is_object()) throw Error(fmt::format("{}: a nozzle file is a JSON object", source));
  for (const auto& [key, value] : j.items()) {
    if (key != "mixing_volume" && key != "dead_volume" && key != "default_mixture" &&
        key != "name" && key != "notes" && key != "provenance")
      throw Error(fmt::format(
          "{}: unknown key '{}' (valid: mixing_volume, dead_volume, default_mixture, name, notes, "
          "provenance)",
          source, Printable(key)));
    (void)value;
  }
  const JsonField f(j, source);
  VolumeNozzle n;
  n.mixing_volume = Volume(f["mixing_volume"], false);
  n.dead_volume = Volume(f["dead_volume"], true);
  if (f["name"].present()) n.name = f["name"].String();
  if (const JsonField m = f["default_mixture"]; m.present())
    for (std::size_t i = 0; i < m.size(); ++i) n.default_mixture.push_back(m[i].Number());
  return n;
}

VolumeNozzle LoadVolumeNozzle(const std::string& path) {
  return VolumeNozzleFromJson(ParseJson(ReadFile(path, kMaxJsonFileBytes), path, true), path);
}

std::string DefaultNozzlePath() { return DataFile("nozzles/default.json").string(); }

NozzleParams StepNozzle(const VolumeNozzle& nozzle, double step_volume) {
  if (!(step_volume > 0) || !std::isfinite(step_volume))
    throw Error(fmt::format("nozzle: step volume {} mm^3 must be > 0", step_volume));
  NozzleParams p;
  p.xi = -std::expm1(-step_volume / nozzle.mixing_volume);  // 1 - exp(-dv / V_mix)
  const double n = std::round(nozzle.dead_volume / step_volume);
  if (n > kMaxNozzleDelay)
    throw Error(fmt::format(
        "nozzle: a dead volume of {} mm^3 is {} steps of {} mm^3, more than {}; use larger steps",
        nozzle.dead_volume, n, step_volume, kMaxNozzleDelay));
  p.delay = static_cast<int>(n);
  p.default_mixture = nozzle.default_mixture;
  return p;
}

double StepVolume(const VolumeNozzle& nozzle, double wanted) {
  if (!(wanted > 0) || !std::isfinite(wanted))
    throw Error(fmt::format("nozzle: step volume {} mm^3 must be > 0", wanted));
  if (nozzle.dead_volume == 0) return wanted;
  const double n = std::max(1.0, std::round(nozzle.dead_volume / wanted));
  return nozzle.dead_volume / n;
}

std::int64_t CheckedStepCount(double total_volume, double step_volume, const std::string& what,
                              const std::string& fix) {
  const double count = std::ceil(total_volume / step_volume);
  if (!std::isfinite(count) || !(step_volume > 0) || count > static_cast<double>(kMaxVolumeSteps))
    throw Error(fmt::format(
        "{}: {:.6g} mm^3 in steps of {:.3g} mm^3 would be {:.3g} steps, more than the {} that "
        "fusedep simulates; {}",
        what, total_volume, step_volume, count, kMaxVolumeSteps, fix));
  return std::max<std::int64_t>(1, static_cast<std::int64_t>(count));
}

double PixelStepVolume(double pitch, double line_width, double layer_height) {
  return pitch * line_width * layer_height;
}

NozzleParams PixelNozzle(const VolumeNozzle& nozzle, double pitch, double line_width,
                         double layer_height) {
  return StepNozzle(nozzle, PixelStepVolume(pitch, line_width, layer_height));
}

VolumeNozzle FromStepNozzle(const NozzleParams& params, double step_volume) {
  VolumeNozzle n;
  n.mixing_volume = params.xi >= 1 ? 0 : -step_volume / std::log1p(-params.xi);
  n.dead_volume = params.delay * step_volume;
  n.default_mixture = params.default_mixture;
  return n;
}

}  // namespace fusedep
