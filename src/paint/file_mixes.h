// The mix a G-code file feeds the hotend along its extruded volume: every move of a toolpath with
// the mix in force when the firmware runs it (print/mix_reader.h), and from those the commands
// u_t of resample.h's equal-volume steps, which the nozzle model simulates as it does a plan.
//
// The chamber sees u(v), the mix in force when each unit of volume v was fed. Over a step of
// volume dv, u_t is the volume-weighted mean of u(v) over the step. Where the mix changes only at
// step boundaries (a file fusedep painted at the same step volume) that is u itself, and eq. 2 at
// the steps' ends is the exact solution of the volume model (nozzle_units.h); a change inside a
// step is spread over that step, which moves the chamber by less than (dv / V_mix)^2 / 8 of the
// jump (smaller steps: --step-volume). Volume fed before the file's first mix is the nozzle's
// default mixture, the model's chamber before the print.
#pragma once
#include <cstdint>
#include <optional>
#include <span>
#include <vector>

#include "color/mixture.h"
#include "paint/toolpath.h"
#include "print/mix_reader.h"

namespace fusedep {

struct FileMixOptions {
  int channels = 0;
  std::optional<GcodeFlavor> flavor;  // empty: the file's (DetectMixFlavor), else fallback
  GcodeFlavor fallback = GcodeFlavor::kMarlin;  // for files whose only mix commands are T-codes
  int rrf_tool = 0;                             // MixReaderOptions::rrf_tool
};

struct FileMixes {
  GcodeFlavor flavor = GcodeFlavor::kMarlin;  // as the file was read
  Mixtures mixes;                             // the mixes in force, one row per change
  std::vector<double> flow;                   // per row: material per unit of E (RRF: sum r)
  std::vector<std::int32_t> move;             // per toolpath move: its row; -1: no mix yet
  unsigned seen = 0;                          // MixCommandKind bits
  std::int64_t mix_lines = 0;                 // lines holding a mix command
  bool AnyFlowChange() const;                 // a flow other than 1 (RRF ratios not summing to 1)
};

// Reads the mix in force at every move. Throws Error naming the line for what MixInterpreter
// refuses, and an Error for a file that sets no mix: none of M163, M164, M165, G1 factors,
// M563, M567, and T-codes selecting fewer than two tools (a slicer's lone T0 says nothing).
FileMixes ReadFileMixes(const Toolpath& path, const FileMixOptions& options);

// The moves of `path` with every deposit scaled by its mix's flow (text and lines dropped).
Toolpath ScaleDeposits(const Toolpath& path, const FileMixes& mixes);

// The per-step commands (steps x channels): the volume-weighted mean of the mix in force over each
// step, `default_mix` where none is. `cumulative` is CumulativeVolume(path, area).
// `steps_without_mix` (may be null) gets the steps holding volume fed before the first mix.
Mixtures StepMixes(const Toolpath& path, const std::vector<double>& cumulative, double step_volume,
                   std::int64_t steps, const FileMixes& mixes, std::span<const double> default_mix,
                   std::int64_t* steps_without_mix = nullptr);

}  // namespace fusedep
