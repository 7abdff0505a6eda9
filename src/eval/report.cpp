// Evaluation reports: scoring, mean and sample std per controller, JSON, Markdown and HTML.
#include "eval/report.h"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <limits>

#include "eval/metrics.h"
#include "fusedep/version.h"
#include "util/error.h"
#include "util/json.h"
#include "util/text.h"

namespace fusedep {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// SSIM needs one whole 11x11 window (Wang et al. 2004; eval/metrics.h).
constexpr int kSsimWindow = 11;

std::vector<float> ToUnitFloat(const Image& img) {
  std::vector<float> out(img.rgb.size());
  for (std::size_t i = 0; i < out.size(); ++i) out[i] = img.rgb[i] / 255.0f;
  return out;
}

nlohmann::json StatJson(const Stat& s) {
  return {{"mean", FiniteOrNull(s.mean)}, {"std", FiniteOrNull(s.std)}, {"n", s.n}};
}

// A number for a table cell, or an en dash when there is none.
std::string Cell(double v, int decimals) {
  return std::isfinite(v) ? fmt::format("{:.{}f}", v, decimals) : std::string("\u2013");
}

const ControllerRun* FindRun(const ImageEval& image, const std::string& controller) {
  for (const ControllerRun& r : image.runs)
    if (r.controller == controller) return &r;
  return nullptr;
}

// A relative path for an href or src attribute: every byte outside the unreserved set and '/'
// percent-encoded, so names with spaces or quotes still resolve.
std::string Url(const std::string& path) {
  std::string out;
  for (unsigned char c : path) {
    if (std::isalnum(c) || c == '-' || c == '_' || c == '.' || c == '~' || c == '/')
      out += static_cast<char>(c);
    else
      out += fmt::format("%{:02X}", c);
  }
  return out;
}

std::string Describe(const EvalReport& r) {
  return fmt::format("{} image{} at {}", r.images.size(), r.images.size() == 1 ? "" : "s",
                     r.width > 0 ? fmt::format("{} px wide", r.width) : "their own size");
}

constexpr const char* kStyle = R"(
body { font: 15px/1.45 system-ui, -apple-system, "Segoe UI", sans-serif; margin: 2em auto;
       max-width: 1200px; padding: 0 1em; color: #222; background: #fcfcfc; }
h1 { font-size: 1.6em; margin-bottom: 0.2em; } h2 { margin-top: 2em; border-bottom: 1px solid #ddd; }
p.meta { color: #666; margin-top: 0; }
table { border-collapse: collapse; margin: 1em 0; font-variant-numeric: tabular-nums; }
th, td { padding: 0.3em 0.8em; border-bottom: 1px solid #e4e4e4; text-align: right; }
th:first-child, td:first-child { text-align: left; }
thead th { border-bottom: 2px solid #999; }
td.best { font-weight: 600; }
figure { margin: 1.5em 0; } figure img { max-width: 100%;
         border: 1px solid #ddd; background: #fff; }
figcaption { color: #555; font-size: 0.92em; }
.note { color: #a33; } code { background: #f0f0f0; padding: 0 0.2em; }
)";

}  // namespace

nlohmann::json ScoresJson(const Scores& s) {
  return {{"psnr", FiniteOrNull(s.psnr)},
          {"ssim", FiniteOrNull(s.ssim)},
          {"de76", FiniteOrNull(s.de76)},
          {"de2000", FiniteOrNull(s.de2000)}};
}

Scores ScoreImages(const Image& target, const Image& print) {
  if (target.width != print.width || target.height != print.height)
    throw Error(fmt::format("scores: target is {}x{} px, print {}x{} px", target.width,
                            target.height, print.width, print.height));
  const std::vector<float> t = ToUnitFloat(target), p = ToUnitFloat(print);
  Scores s;
  s.psnr = Psnr(t, p);
  s.ssim = target.width >= kSsimWindow && target.height >= kSsimWindow
               ? Ssim(t, p, target.width, target.height)
               : kNaN;
  const MeanDeltaEs de = MeanDeltaE76And2000(t, p);
  s.de76 = de.de76;
  s.de2000 = de.de2000;
  return s;
}

Stat MeanStd(std::span<const double> values) {
  Stat s;
  double sum = 0;
  for (double v : values)
    if (std::isfinite(v)) {
      sum += v;
      ++s.n;
    }
  if (s.n == 0) return s;
  s.mean = sum / s.n;
  if (s.n < 2) return s;
  double squares = 0;  // two passes: no cancellation for values far from zero
  for (double v : values)
    if (std::isfinite(v)) squares += (v - s.mean) * (v - s.mean);
  s.std = std::sqrt(squares / (s.n - 1));
  return s;
}

std::vector<ControllerSummary> Summarize(const EvalReport& report) {
  std::vector<ControllerSummary> out;
  for (const std::string& c : report.controllers) {
    std::vector<double> psnr, ssim, de76, de2000, seconds, cmy_psnr, cmy_ssim, cmy_de76,
        time_factor, purges;
    for (const ImageEval& image : report.images) {
      const ControllerRun* r = FindRun(image, c);
      if (!r) continue;
      psnr.push_back(r->scores.psnr);
      ssim.push_back(r->scores.ssim);
      de76.push_back(r->scores.de76);
      de2000.push_back(r->scores.de2000);
      seconds.push_back(r->seconds);
      time_factor.push_back(r->time_factor);
      purges.push_back(r->purges);
      if (!r->cmy_scores) continue;
      cmy_psnr.push_back(r->cmy_scores->psnr);
      cmy_ssim.push_back(r->cmy_scores->ssim);
      cmy_de76.push_back(r->cmy_scores->de76);
    }
    ControllerSummary s;
    s.controller = c;
    s.images = static_cast<int>(psnr.size());
    s.psnr = MeanStd(psnr);
    s.ssim = MeanStd(ssim);
    s.de76 = MeanStd(de76);
    s.de2000 = MeanStd(de2000);
    s.seconds = MeanStd(seconds);
    s.cmy_psnr = MeanStd(cmy_psnr);
    s.cmy_ssim = MeanStd(cmy_ssim);
    s.cmy_de76 = MeanStd(cmy_de76);
    s.time_factor = MeanStd(time_factor);
    s.purges = MeanStd(purges);
    out.push_back(s);
  }
  return out;
}

nlohmann::json ResultsJson(const EvalReport& report) {
  nlohmann::json j;
  j["fusedep_version"] = kVersion;
  j["width"] = report.width;
  j["controllers"] = report.controllers;
  j["settings"] = report.settings;
  j["metrics_on"] = "target.png vs print.png (8-bit sRGB / 255), as fusedep print";
  j["vs_cmy_target"] =
      "the same print against the image mapped into the gamut of the materials' cyan, magenta "
      "and yellow alone (the sublayer method's own target), null without those materials";
  j["std"] = "sample standard deviation over images (divides by n - 1); non-finite values left out";
  j["seconds"] = "per controller and image: plan, simulate and score (plan_seconds: planning)";
  nlohmann::json images = nlohmann::json::array();
  for (const ImageEval& image : report.images) {
    nlohmann::json im;
    im["name"] = image.name;
    im["file"] = image.file;
    im["width"] = image.width;
    im["height"] = image.height;
    nlohmann::json results = nlohmann::json::object();
    for (const ControllerRun& r : image.runs) {
      nlohmann::json& result = results[r.controller] = ScoresJson(r.scores);
      result["seconds"] = r.seconds;
      result["plan_seconds"] = r.plan_seconds;
      result["time_factor"] = r.time_factor;
      result["purges"] = r.purges;
      result["vs_cmy_target"] = r.cmy_scores ? ScoresJson(*r.cmy_scores) : nlohmann::json();
      if (!r.details.is_null()) results[r.controller]["details"] = r.details;
    }
    im["results"] = results;
    nlohmann::json failures = nlohmann::json::object();
    for (const Skipped& f : image.failures) failures[f.name] = f.reason;
    im["failures"] = failures;
    nlohmann::json figures = nlohmann::json::object();
    if (!image.strip_figure.empty()) figures["strip"] = image.strip_figure;
    if (!image.error_figure.empty()) {
      figures["error"] = image.error_figure;
      figures["error_scale_de76"] = image.error_scale;
    }
    im["figures"] = figures;
    images.push_back(im);
  }
  j["images"] = images;
  nlohmann::json summary = nlohmann::json::object();
  for (const ControllerSummary& s : Summarize(report))
    summary[s.controller] = {{"images", s.images},
                             {"psnr", StatJson(s.psnr)},
                             {"ssim", StatJson(s.ssim)},
                             {"de76", StatJson(s.de76)},
                             {"de2000", StatJson(s.de2000)},
                             {"seconds", StatJson(s.seconds)},
                             {"vs_cmy_target",
                              {{"psnr", StatJson(s.cmy_psnr)},
                               {"ssim", StatJson(s.cmy_ssim)},
                               {"de76", StatJson(s.cmy_de76)}}},
                             {"time_factor", StatJson(s.time_factor)},
                             {"purges", StatJson(s.purges)}};
  j["summary"] = summary;
  auto skipped = [](const std::vector<Skipped>& v) {
    nlohmann::json a = nlohmann::json::array();
    for (const Skipped& s : v) a.push_back({{"name", s.name}, {"reason", s.reason}});
    return a;
  };
  j["skipped_files"] = skipped(report.skipped_files);
  j["unavailable_controllers"] = skipped(report.unavailable_controllers);
  if (!report.curve_figure.empty())
    j["training_run"] = {{"dir", report.run_dir}, {"curve", report.curve_figure}};
  return j;
}

WinCount CountWins(const EvalReport& report, const std::string& controller,
                   const std::string& baseline) {
  WinCount w{controller, baseline};
  for (const ImageEval& image : report.images) {
    const ControllerRun* r = FindRun(image, controller);
    const ControllerRun* b = FindRun(image, baseline);
    if (!r || !b) continue;
    ++w.images;
    const bool psnr = r->scores.psnr >= b->scores.psnr;
    const bool has_ssim = std::isfinite(r->scores.ssim) && std::isfinite(b->scores.ssim);
    const bool ssim = !has_ssim || r->scores.ssim >= b->scores.ssim;
    const bool de76 = r->scores.de76 <= b->scores.de76;
    w.psnr += psnr;
    w.ssim_images += has_ssim;
    w.ssim += has_ssim && ssim;
    w.de76 += de76;
    w.all += psnr && ssim && de76;
  }
  return w;
}

std::string TableMarkdown(const EvalReport& report) {
  const std::vector<ControllerSummary> summary = Summarize(report);
  std::string md = fmt::format(
      "Quantitative evaluation (the layout of the paper's Table I, with colour difference and "
      "time added): {}; mean over images, std the sample standard deviation.\n\n",
      Describe(report));
  md +=
      "| Method | PSNR \u2191 | SSIM \u2191 | PSNR std \u2193 | SSIM std \u2193 | \u0394E76 \u2193 "
      "| \u0394E2000 \u2193 | CMY target: PSNR \u2191 | SSIM \u2191 | \u0394E76 \u2193 "
      "| Time factor | Purges | Time (s) | Images |\n";
  md +=
      "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: "
      "| ---: |\n";
  for (const ControllerSummary& s : summary)
    md += fmt::format("| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |\n",
                      s.controller, Cell(s.psnr.mean, 2), Cell(s.ssim.mean, 4), Cell(s.psnr.std, 2),
                      Cell(s.ssim.std, 4), Cell(s.de76.mean, 2), Cell(s.de2000.mean, 2),
                      Cell(s.cmy_psnr.mean, 2), Cell(s.cmy_ssim.mean, 4), Cell(s.cmy_de76.mean, 2),
                      Cell(s.time_factor.mean, 0), Cell(s.purges.mean, 0), Cell(s.seconds.mean, 3),
                      s.images);
  md +=
      "\nThe first six columns score each print against the target gamut-mapped into the "
      "materials (all of them); the three CMY columns score the same print against the image "
      "mapped into the gamut of cyan, magenta and yellow alone (the sublayer method's target); "
      "time factor: print time relative to one pass over the layer; purges: nozzle purges "
      "between passes.\n";
  if (report.images.empty() || report.controllers.empty()) return md;
  const bool has_delay = std::find(report.controllers.begin(), report.controllers.end(), "delay") !=
                         report.controllers.end();
  if (has_delay && report.controllers.size() > 1) {
    md +=
        "\nPer-image comparison with delay: images where each method is at least as good as "
        "delay (PSNR and SSIM not lower, mean \u0394E76 not higher), of the images both "
        "printed:\n\n| Method | PSNR | SSIM | \u0394E76 | All three | Images |\n"
        "| --- | ---: | ---: | ---: | ---: | ---: |\n";
    for (const std::string& c : report.controllers) {
      if (c == "delay") continue;
      const WinCount w = CountWins(report, c, "delay");
      md += fmt::format("| {} | {} | {} of {} | {} | {} | {} |\n", c, w.psnr, w.ssim, w.ssim_images,
                        w.de76, w.all, w.images);
    }
  }
  md += "\nPSNR (dB) / SSIM per image (in brackets: against the CMY target):\n\n| Image |";
  for (const std::string& c : report.controllers) md += " " + c + " |";
  md += "\n| --- |";
  for (std::size_t i = 0; i < report.controllers.size(); ++i) md += " ---: |";
  md += "\n";
  for (const ImageEval& image : report.images) {
    md += "| " + image.name + " |";
    for (const std::string& c : report.controllers) {
      const ControllerRun* r = FindRun(image, c);
      if (!r) {
        md += " failed |";
        continue;
      }
      md += fmt::format(" {} / {}", Cell(r->scores.psnr, 2), Cell(r->scores.ssim, 4));
      if (r->cmy_scores)
        md += fmt::format(" (CMY {} / {})", Cell(r->cmy_scores->psnr, 2),
                          Cell(r->cmy_scores->ssim, 4));
      md += " |";
    }
    md += "\n";
  }
  return md;
}

std::string ReportHtml(const EvalReport& report) {
  const std::vector<ControllerSummary> summary = Summarize(report);
  std::string h =
      "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
      "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n"
      "<title>fusedep evaluation</title>\n<style>";
  h += kStyle;
  h += "</style>\n</head>\n<body>\n<h1>fusedep evaluation</h1>\n";
  h += fmt::format("<p class=\"meta\">{}; controllers: {}. fusedep {}.</p>\n",
                   XmlEscape(Describe(report)),
                   XmlEscape(report.controllers.empty()
                                 ? std::string("none")
                                 : fmt::format("{}", fmt::join(report.controllers, ", "))),
                   kVersion);

  // Table I. The best mean of each column in bold (highest PSNR / SSIM, lowest of the rest).
  h += "<h2>Table I</h2>\n<table>\n<thead><tr><th>Method</th><th>PSNR &uarr;</th>"
       "<th>SSIM &uarr;</th><th>PSNR std &darr;</th><th>SSIM std &darr;</th>"
       "<th>&Delta;E76 &darr;</th><th>&Delta;E2000 &darr;</th><th>CMY target: PSNR &uarr;</th>"
       "<th>SSIM &uarr;</th><th>&Delta;E76 &darr;</th><th>Time factor</th><th>Purges</th>"
       "<th>Time (s)</th><th>Images</th></tr></thead>\n<tbody>\n";
  auto best = [&](auto get, bool higher) {
    double b =
        higher ? -std::numeric_limits<double>::infinity() : std::numeric_limits<double>::infinity();
    for (const ControllerSummary& s : summary) {
      const double v = get(s);
      if (std::isfinite(v) && (higher ? v > b : v < b)) b = v;
    }
    return b;
  };
  auto td = [&](double v, int decimals, double b) {
    return fmt::format("<td{}>{}</td>", std::isfinite(v) && v == b ? " class=\"best\"" : "",
                       XmlEscape(Cell(v, decimals)));
  };
  const double best_psnr = best([](const auto& s) { return s.psnr.mean; }, true);
  const double best_ssim = best([](const auto& s) { return s.ssim.mean; }, true);
  const double best_psnr_std = best([](const auto& s) { return s.psnr.std; }, false);
  const double best_ssim_std = best([](const auto& s) { return s.ssim.std; }, false);
  const double best_de76 = best([](const auto& s) { return s.de76.mean; }, false);
  const double best_de2000 = best([](const auto& s) { return s.de2000.mean; }, false);
  for (const ControllerSummary& s : summary)
    h += "<tr><td>" + XmlEscape(s.controller) + "</td>" + td(s.psnr.mean, 2, best_psnr) +
         td(s.ssim.mean, 4, best_ssim) + td(s.psnr.std, 2, best_psnr_std) +
         td(s.ssim.std, 4, best_ssim_std) + td(s.de76.mean, 2, best_de76) +
         td(s.de2000.mean, 2, best_de2000) + td(s.cmy_psnr.mean, 2, kNaN) +
         td(s.cmy_ssim.mean, 4, kNaN) + td(s.cmy_de76.mean, 2, kNaN) +
         td(s.time_factor.mean, 0, kNaN) + td(s.purges.mean, 0, kNaN) +
         td(s.seconds.mean, 3, kNaN) + fmt::format("<td>{}</td></tr>\n", s.images);
  h += "</tbody>\n</table>\n<p class=\"meta\">Mean over images; std is the sample standard "
       "deviation over images (n &minus; 1). Scores compare the gamut-mapped target with the "
       "simulated print, both 8-bit sRGB; the CMY columns compare the same print with the image "
       "mapped into the gamut of cyan, magenta and yellow alone (the sublayer method's target). "
       "Time factor: print time relative to one pass; purges between passes. Time: planning, "
       "simulation and scoring per image.</p>\n";

  if (!report.unavailable_controllers.empty() || !report.skipped_files.empty()) {
    h += "<h2>Left out</h2>\n<ul>\n";
    for (const Skipped& s : report.unavailable_controllers)
      h += "<li class=\"note\">controller <code>" + XmlEscape(s.name) +
           "</code>: " + XmlEscape(s.reason) + "</li>\n";
    for (const Skipped& s : report.skipped_files)
      h += "<li class=\"note\">file <code>" + XmlEscape(s.name) +
           "</code>: " + XmlEscape(s.reason) + "</li>\n";
    h += "</ul>\n";
  }

  if (!report.curve_figure.empty()) {
    h += "<h2>Training</h2>\n<figure><img src=\"" + Url(report.curve_figure) +
         "\" alt=\"training curves\"><figcaption>Training curves of the run <code>" +
         XmlEscape(report.run_dir) + "</code>.</figcaption></figure>\n";
  }

  h += "<h2>Images</h2>\n";
  if (!report.images.empty() && !report.controllers.empty()) {
    h += "<table>\n<thead><tr><th>Image</th>";
    for (const std::string& c : report.controllers)
      h += "<th>" + XmlEscape(c) + " PSNR / SSIM</th>";
    h += "</tr></thead>\n<tbody>\n";
    for (const ImageEval& image : report.images) {
      h += "<tr><td><a href=\"#img-" + XmlEscape(image.name) + "\">" + XmlEscape(image.name) +
           "</a></td>";
      for (const std::string& c : report.controllers) {
        const ControllerRun* r = FindRun(image, c);
        h += r ? "<td>" + XmlEscape(Cell(r->scores.psnr, 2)) + " / " +
                     XmlEscape(Cell(r->scores.ssim, 4)) + "</td>"
               : std::string("<td class=\"note\">failed</td>");
      }
      h += "</tr>\n";
    }
    h += "</tbody>\n</table>\n";
  }
  for (const ImageEval& image : report.images) {
    h += fmt::format("<h3 id=\"img-{}\">{} <small>({}x{} px, <code>{}</code>)</small></h3>\n",
                     XmlEscape(image.name), XmlEscape(image.name), image.width, image.height,
                     XmlEscape(image.file));
    std::string columns = "target";
    for (const ControllerRun& r : image.runs) columns += " | " + r.controller;
    if (!image.strip_figure.empty())
      h += "<figure><img src=\"" + Url(image.strip_figure) + "\" alt=\"" +
           XmlEscape(image.name + ": " + columns) + "\"><figcaption>" + XmlEscape(columns) +
           ". Below each: the outlined region (the target's window of highest gradient energy) "
           "enlarged, nearest-neighbour.</figcaption></figure>\n";
    if (!image.error_figure.empty())
      h += "<figure><img src=\"" + Url(image.error_figure) + "\" alt=\"" +
           XmlEscape(image.name + ": colour error maps") +
           "\"><figcaption>Per-pixel CIEDE76 of each " +
           "print against the target, one colour scale from 0 to " +
           XmlEscape(fmt::format("{:g}", image.error_scale)) +
           " (brighter is worse; values above the scale saturate).</figcaption></figure>\n";
    for (const Skipped& f : image.failures)
      h += "<p class=\"note\">" + XmlEscape(f.name) + " failed: " + XmlEscape(f.reason) + "</p>\n";
  }
  h += "</body>\n</html>\n";
  return h;
}

}  // namespace fusedep
