#include "cli/progress.h"

#include <fmt/format.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>

namespace fusedep::cli {

namespace {
std::string Clock(double seconds) {
  if (!std::isfinite(seconds) || seconds < 0) return "--:--";
  const long s = std::lround(seconds);
  return s >= 3600 ? fmt::format("{}:{:02}:{:02}", s / 3600, s / 60 % 60, s % 60)
                   : fmt::format("{:02}:{:02}", s / 60, s % 60);
}
}  // namespace

ProgressBar::ProgressBar(std::string label, double total, std::string unit, std::FILE* out)
    : label_(std::move(label)),
      unit_(std::move(unit)),
      total_(std::max(total, 1e-300)),
      out_(out),
      tty_(isatty(fileno(out)) != 0),
      start_(std::chrono::steady_clock::now()),
      last_draw_(start_) {
  Draw(false);
}

ProgressBar::~ProgressBar() { Finish(); }

void ProgressBar::Update(double done, const std::string& note) {
  done_ = std::clamp(done, 0.0, total_);
  note_ = note;
  const auto now = std::chrono::steady_clock::now();
  if (tty_) {
    if (now - last_draw_ < std::chrono::milliseconds(100)) return;
  } else {
    const int decile = static_cast<int>(10.0 * done_ / total_);
    if (decile == last_decile_) return;
  }
  Draw(false);
}

void ProgressBar::Finish() {
  if (finished_) return;
  finished_ = true;
  if (!tty_ && last_decile_ >= 10) return;  // the 100 % line is already in the log
  Draw(true);
}

void ProgressBar::Draw(bool final_draw) {
  const auto now = std::chrono::steady_clock::now();
  last_draw_ = now;
  last_decile_ = static_cast<int>(10.0 * done_ / total_);
  const double elapsed = std::chrono::duration<double>(now - start_).count();
  const double frac = done_ / total_;
  const double rate = elapsed > 0.2 ? done_ / elapsed : 0.0;  // too early to say before that
  const double eta = rate > 0 ? (total_ - done_) / rate : NAN;
  constexpr int kWidth = 28;
  const int filled = static_cast<int>(frac * kWidth);
  std::string bar(static_cast<std::size_t>(filled), '#');
  bar.resize(kWidth, '.');
  const bool whole = total_ >= 20;  // counts of things; small totals keep decimals
  std::string line =
      fmt::format("{} [{}] {:3.0f}% {}/{} {} {:.{}f} {}/s {} {}", label_, bar, 100.0 * frac,
                  fmt::format("{:.{}f}", done_, whole ? 0 : 2),
                  fmt::format("{:.{}f}", total_, whole ? 0 : 2), unit_, rate, rate >= 100 ? 0 : 2,
                  unit_, final_draw ? "in" : "ETA", Clock(final_draw ? elapsed : eta));
  if (!note_.empty()) line += "  " + note_;
  if (tty_) {
    fmt::print(out_, "\r{}\033[K{}", line, final_draw ? "\n" : "");
  } else {
    fmt::print(out_, "{}\n", line);
  }
  std::fflush(out_);
}

void StageBars::operator()(const std::string& stage, double fraction) {
  if (stage != stage_) {
    bar_.reset();
    stage_ = stage;
    if ((stage == "read" && fraction < 1) || stage == "resample" || stage == "write" ||
        stage.find("planner") != std::string::npos)
      bar_ = std::make_unique<ProgressBar>(stage, 1.0, "");
  }
  if (bar_) bar_->Update(fraction);
}

}  // namespace fusedep::cli
