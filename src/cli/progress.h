// A terminal progress bar with rate and ETA, for long commands (LUT builds, prints, training).
#pragma once
#include <chrono>
#include <cstdio>
#include <memory>
#include <string>

namespace fusedep::cli {

class ProgressBar {
 public:
  // `total` units of work called `unit` (e.g. "nodes", "px"). Draws on `out` (stderr): redrawn
  // in place at most 10 times a second on a terminal, one line per 10 % otherwise (logs, CI).
  ProgressBar(std::string label, double total, std::string unit, std::FILE* out = stderr);
  ~ProgressBar();

  // Sets the amount done (absolute units) and an optional note shown after the ETA.
  void Update(double done, const std::string& note = "");
  // Draws the final state and ends the line. Called by the destructor if not called before.
  void Finish();

 private:
  void Draw(bool final_draw);

  std::string label_, unit_, note_;
  double total_, done_ = 0;
  std::FILE* out_;
  bool tty_, finished_ = false;
  int last_decile_ = -1;
  std::chrono::steady_clock::time_point start_, last_draw_;
};

// The bars of paint's and score's long stages (reading, resampling, planning, writing), one at a
// time: called with (stage, fraction). Reading gets a bar only when it reports before the end
// (files of more than 64 k lines), so that an error in a later check stays the only line of a
// short run.
class StageBars {
 public:
  void operator()(const std::string& stage, double fraction);
  void Finish() { bar_.reset(); }

 private:
  std::unique_ptr<ProgressBar> bar_;
  std::string stage_;
};

}  // namespace fusedep::cli
