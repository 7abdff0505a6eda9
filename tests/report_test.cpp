// Tests of the evaluation report: scoring, mean and sample standard deviation against
// hand-computed values, results.json, the Table I Markdown and the HTML page.
#include "eval/report.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "eval/metrics.h"
#include "util/error.h"

namespace fusedep {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();

ControllerRun Run(const std::string& c, double psnr, double ssim, double de76, double de2000,
                  double seconds) {
  ControllerRun r;
  r.controller = c;
  r.scores = {psnr, ssim, de76, de2000};
  r.seconds = seconds;
  r.plan_seconds = seconds / 2;
  return r;
}

// Three images, two controllers; delay failed on the third image and has one undefined SSIM.
// Hand-computed statistics (sample standard deviation, divisor n - 1):
//   naive PSNR 18, 20, 25: mean 21, squared deviations 9 + 1 + 16 = 26, std sqrt(26 / 2)
//   naive SSIM 0.4, 0.5, 0.3: mean 0.4, std sqrt(0.02 / 2) = 0.1
//   naive DeltaE76 10, 12, 14: mean 12, std sqrt(8 / 2) = 2; DeltaE2000 5, 5, 5: std 0
//   naive seconds 1, 2, 6: mean 3, std sqrt(14 / 2)
//   delay PSNR 24, 26: mean 25, std sqrt(2); SSIM 0.7 and NaN: mean 0.7 (n 1), std undefined
EvalReport Fixture() {
  EvalReport r;
  r.controllers = {"naive", "delay"};
  r.width = 64;
  const char* names[] = {"alpha", "beta", "gamma"};
  const double psnr[] = {18, 20, 25}, ssim[] = {0.4, 0.5, 0.3}, de76[] = {10, 12, 14},
               seconds[] = {1, 2, 6};
  for (int i = 0; i < 3; ++i) {
    ImageEval im;
    im.name = names[i];
    im.file = std::string("/data/") + names[i] + ".png";
    im.width = 64;
    im.height = 48;
    im.runs.push_back(Run("naive", psnr[i], ssim[i], de76[i], 5, seconds[i]));
    im.strip_figure = "figures/" + im.name + "-strip.png";
    im.error_figure = "figures/" + im.name + "-error.png";
    im.error_scale = 20;
    r.images.push_back(im);
  }
  r.images[0].runs.push_back(Run("delay", 24, 0.7, 6, 4, 0.5));
  r.images[1].runs.push_back(Run("delay", 26, kNaN, 8, 6, 1.5));
  r.images[2].failures.push_back({"delay", "it broke"});
  r.skipped_files.push_back({"notes.txt", "not a readable PNG or JPEG"});
  r.unavailable_controllers.push_back({"learned", "not available in this build"});
  return r;
}

TEST(ReportTest, MeanStdIsTheSampleStandardDeviation) {
  const std::vector<double> v = {18, 20, 25};
  const Stat s = MeanStd(v);
  EXPECT_EQ(s.n, 3);
  EXPECT_DOUBLE_EQ(s.mean, 21.0);
  EXPECT_DOUBLE_EQ(s.std, std::sqrt(13.0));
  EXPECT_GT(std::abs(s.std - std::sqrt(26.0 / 3)), 0.5);  // not the population form
}

TEST(ReportTest, MeanStdLeavesOutNonFiniteValues) {
  const std::vector<double> v = {kInf, 1, kNaN, 3};
  const Stat s = MeanStd(v);
  EXPECT_EQ(s.n, 2);
  EXPECT_DOUBLE_EQ(s.mean, 2.0);
  EXPECT_DOUBLE_EQ(s.std, std::sqrt(2.0));
}

TEST(ReportTest, MeanStdOfTinySamples) {
  const Stat none = MeanStd(std::vector<double>{});
  EXPECT_EQ(none.n, 0);
  EXPECT_TRUE(std::isnan(none.mean));
  EXPECT_TRUE(std::isnan(none.std));
  const Stat one = MeanStd(std::vector<double>{7.5});
  EXPECT_EQ(one.n, 1);
  EXPECT_DOUBLE_EQ(one.mean, 7.5);
  EXPECT_TRUE(std::isnan(one.std));
}

TEST(ReportTest, MeanStdHasNoCancellationFarFromZero) {
  // A one-pass sum of squares loses every digit here (1e18 + small terms in double).
  const std::vector<double> v = {1e9 + 1, 1e9 + 2, 1e9 + 3};
  const Stat s = MeanStd(v);
  EXPECT_DOUBLE_EQ(s.mean, 1e9 + 2);
  EXPECT_NEAR(s.std, 1.0, 1e-9);
}

TEST(ReportTest, SummaryMatchesTheHandComputedFixture) {
  const std::vector<ControllerSummary> s = Summarize(Fixture());
  ASSERT_EQ(s.size(), 2u);
  EXPECT_EQ(s[0].controller, "naive");
  EXPECT_EQ(s[0].images, 3);
  EXPECT_DOUBLE_EQ(s[0].psnr.mean, 21.0);
  EXPECT_DOUBLE_EQ(s[0].psnr.std, std::sqrt(13.0));
  EXPECT_NEAR(s[0].ssim.mean, 0.4, 1e-15);
  EXPECT_NEAR(s[0].ssim.std, 0.1, 1e-15);
  EXPECT_DOUBLE_EQ(s[0].de76.mean, 12.0);
  EXPECT_DOUBLE_EQ(s[0].de76.std, 2.0);
  EXPECT_DOUBLE_EQ(s[0].de2000.mean, 5.0);
  EXPECT_DOUBLE_EQ(s[0].de2000.std, 0.0);
  EXPECT_DOUBLE_EQ(s[0].seconds.mean, 3.0);
  EXPECT_DOUBLE_EQ(s[0].seconds.std, std::sqrt(7.0));
  EXPECT_EQ(s[1].controller, "delay");
  EXPECT_EQ(s[1].images, 2);  // the failure is not counted
  EXPECT_DOUBLE_EQ(s[1].psnr.mean, 25.0);
  EXPECT_DOUBLE_EQ(s[1].psnr.std, std::sqrt(2.0));
  EXPECT_EQ(s[1].ssim.n, 1);
  EXPECT_DOUBLE_EQ(s[1].ssim.mean, 0.7);
  EXPECT_TRUE(std::isnan(s[1].ssim.std));
  EXPECT_DOUBLE_EQ(s[1].de76.mean, 7.0);
  EXPECT_DOUBLE_EQ(s[1].de2000.std, std::sqrt(2.0));
}

TEST(ReportTest, ResultsJsonHoldsScoresStatisticsAndSkips) {
  const nlohmann::json j = ResultsJson(Fixture());
  EXPECT_EQ(j["width"], 64);
  EXPECT_EQ(j["controllers"], nlohmann::json({"naive", "delay"}));
  ASSERT_EQ(j["images"].size(), 3u);
  const auto& beta = j["images"][1];
  EXPECT_EQ(beta["name"], "beta");
  EXPECT_DOUBLE_EQ(beta["results"]["naive"]["psnr"].get<double>(), 20.0);
  EXPECT_DOUBLE_EQ(beta["results"]["naive"]["seconds"].get<double>(), 2.0);
  EXPECT_DOUBLE_EQ(beta["results"]["naive"]["plan_seconds"].get<double>(), 1.0);
  EXPECT_TRUE(beta["results"]["delay"]["ssim"].is_null());  // NaN has no JSON form
  EXPECT_FALSE(j["images"][2]["results"].contains("delay"));
  EXPECT_EQ(j["images"][2]["failures"]["delay"], "it broke");
  EXPECT_EQ(j["images"][0]["figures"]["strip"], "figures/alpha-strip.png");
  const auto& naive = j["summary"]["naive"];
  EXPECT_EQ(naive["images"], 3);
  EXPECT_DOUBLE_EQ(naive["psnr"]["mean"].get<double>(), 21.0);
  EXPECT_DOUBLE_EQ(naive["psnr"]["std"].get<double>(), std::sqrt(13.0));
  EXPECT_EQ(naive["psnr"]["n"], 3);
  EXPECT_TRUE(j["summary"]["delay"]["ssim"]["std"].is_null());
  EXPECT_EQ(j["skipped_files"][0]["name"], "notes.txt");
  EXPECT_EQ(j["unavailable_controllers"][0]["name"], "learned");
  // A round trip through text keeps the numbers exactly (results.json is read by tools).
  const nlohmann::json back = nlohmann::json::parse(j.dump());
  EXPECT_EQ(back["summary"]["naive"]["psnr"]["std"].get<double>(), std::sqrt(13.0));
}

// Whether `text` holds `part` (with the text in the failure message).
::testing::AssertionResult Holds(const std::string& text, const std::string& part) {
  if (text.find(part) != std::string::npos) return ::testing::AssertionSuccess();
  return ::testing::AssertionFailure() << "no '" << part << "' in:\n" << text;
}

TEST(ReportTest, TableHasThePaperLayoutAndTheFixtureNumbers) {
  const std::string md = TableMarkdown(Fixture());
  EXPECT_NE(md.find("| Method | PSNR \u2191 | SSIM \u2191 | PSNR std \u2193 | SSIM std \u2193 |"),
            std::string::npos)
      << md;
  // The CMY-target columns (none in the fixture: dashes), time factor 1 and no purges were added
  // between the DeltaE2000 and time columns.
  EXPECT_NE(md.find("| naive | 21.00 | 0.4000 | 3.61 | 0.1000 | 12.00 | 5.00 | \u2013 | \u2013 | "
                    "\u2013 | 1 | 0 | 3.000 | 3 |"),
            std::string::npos)
      << md;
  EXPECT_NE(md.find("| delay | 25.00 | 0.7000 | 1.41 | \u2013 | 7.00 | 5.00 | \u2013 | \u2013 | "
                    "\u2013 | 1 | 0 | 1.000 | 2 |"),
            std::string::npos)
      << md;
  EXPECT_NE(md.find("| gamma | 25.00 / 0.3000 | failed |"), std::string::npos) << md;
  EXPECT_NE(md.find("3 images at 64 px wide"), std::string::npos) << md;
}

// Win counts against delay, by hand: learned on alpha 24 / 0.69 / 5 against delay's 24 / 0.7 / 6
// (PSNR tied: counts; SSIM lower; DeltaE76 lower: counts; not all three), on beta 27 / 0.9 / 8
// against 26 / NaN / 8 (PSNR higher; no SSIM to compare; DeltaE76 tied: all three), none on
// gamma (delay failed there).
TEST(ReportTest, CountsPerImageWinsAgainstDelay) {
  EvalReport r = Fixture();
  r.controllers.push_back("learned");
  r.images[0].runs.push_back(fusedep::Run("learned", 24, 0.69, 5, 4, 1));
  r.images[1].runs.push_back(fusedep::Run("learned", 27, 0.9, 8, 4, 1));
  r.images[2].runs.push_back(fusedep::Run("learned", 30, 0.9, 1, 1, 1));
  const WinCount w = CountWins(r, "learned", "delay");
  EXPECT_EQ(w.images, 2);
  EXPECT_EQ(w.psnr, 2);
  EXPECT_EQ(w.ssim, 0);
  EXPECT_EQ(w.ssim_images, 1);
  EXPECT_EQ(w.de76, 2);
  EXPECT_EQ(w.all, 1);
  const WinCount naive = CountWins(r, "naive", "delay");
  EXPECT_EQ(naive.images, 2);
  EXPECT_EQ(naive.psnr + naive.ssim + naive.de76 + naive.all, 0);
  const std::string md = TableMarkdown(r);
  EXPECT_TRUE(Holds(md, "| learned | 2 | 0 of 1 | 2 | 1 | 2 |"));
  EXPECT_TRUE(Holds(md, "| naive | 0 | 0 of 1 | 0 | 0 | 2 |"));
}

TEST(ReportTest, CmyTargetColumnsTimeFactorAndPurges) {
  EvalReport r = Fixture();
  r.controllers.push_back("sublayer");
  // Against the CMY target: naive 10, 14 and (on gamma) none; sublayer 30 and 34 dB, three
  // passes and two purges: means 12 and 32 dB, sample std of 30, 34 = sqrt(8).
  r.images[0].runs[0].cmy_scores = Scores{10, 0.2, 20, 10};
  r.images[1].runs[0].cmy_scores = Scores{14, 0.4, 16, 8};
  for (int i = 0; i < 2; ++i) {
    ControllerRun s = fusedep::Run("sublayer", 12, 0.5, 30, 20, 2);
    s.cmy_scores = Scores{30.0 + 4 * i, 0.9, 2, 1};
    s.time_factor = 3;
    s.purges = 2;
    r.images[i].runs.push_back(s);
  }
  const std::vector<ControllerSummary> sum = Summarize(r);
  ASSERT_EQ(sum.size(), 3u);
  EXPECT_DOUBLE_EQ(sum[0].cmy_psnr.mean, 12);
  EXPECT_EQ(sum[0].cmy_psnr.n, 2);
  EXPECT_DOUBLE_EQ(sum[0].cmy_de76.mean, 18);
  EXPECT_DOUBLE_EQ(sum[2].cmy_psnr.std, std::sqrt(8.0));
  EXPECT_DOUBLE_EQ(sum[2].time_factor.mean, 3);
  EXPECT_DOUBLE_EQ(sum[0].purges.mean, 0);
  const std::string md = TableMarkdown(r);
  EXPECT_TRUE(
      Holds(md,
            "| sublayer | 12.00 | 0.5000 | 0.00 | 0.0000 | 30.00 | 20.00 | 32.00 | 0.9000 | "
            "2.00 | 3 | 2 | 2.000 | 2 |"));
  EXPECT_TRUE(Holds(md,
                    "| naive | 21.00 | 0.4000 | 3.61 | 0.1000 | 12.00 | 5.00 | 12.00 | 0.3000 | "
                    "18.00 | 1 | 0 | 3.000 | 3 |"));
  EXPECT_TRUE(Holds(md, "18.00 / 0.4000 (CMY 10.00 / 0.2000)"));
  const nlohmann::json j = ResultsJson(r);
  EXPECT_EQ(j["images"][0]["results"]["sublayer"]["vs_cmy_target"]["psnr"], 30.0);
  EXPECT_EQ(j["images"][0]["results"]["sublayer"]["purges"], 2);
  EXPECT_TRUE(j["images"][2]["results"]["naive"]["vs_cmy_target"].is_null());
  EXPECT_EQ(j["summary"]["sublayer"]["vs_cmy_target"]["psnr"]["mean"], 32.0);
  EXPECT_EQ(j["summary"]["sublayer"]["time_factor"]["mean"], 3.0);
  EXPECT_NE(ReportHtml(r).find("CMY target"), std::string::npos);
}

TEST(ReportTest, HtmlIsSelfContainedAndEscapesNames) {
  EvalReport r = Fixture();
  r.images[0].name = "a<b>&\"c";
  r.images[0].strip_figure = "figures/with space.png";
  r.curve_figure = "training-curve.svg";
  r.run_dir = "runs/x";
  const std::string h = ReportHtml(r);
  EXPECT_EQ(h.rfind("<!DOCTYPE html>", 0), 0u);
  EXPECT_NE(h.find("</html>"), std::string::npos);
  EXPECT_EQ(h.find("http://"), std::string::npos);
  EXPECT_EQ(h.find("https://"), std::string::npos);
  EXPECT_EQ(h.find("<script"), std::string::npos);
  EXPECT_EQ(h.find("<link"), std::string::npos);
  EXPECT_EQ(h.find("a<b>"), std::string::npos);
  EXPECT_NE(h.find("a&lt;b&gt;&amp;&quot;c"), std::string::npos);
  EXPECT_NE(h.find("src=\"figures/with%20space.png\""), std::string::npos);
  EXPECT_NE(h.find("src=\"figures/beta-error.png\""), std::string::npos);
  EXPECT_NE(h.find("src=\"training-curve.svg\""), std::string::npos);
  EXPECT_NE(h.find("21.00"), std::string::npos);
  EXPECT_NE(h.find("it broke"), std::string::npos);
  EXPECT_NE(h.find("notes.txt"), std::string::npos);
  // The best PSNR mean is delay's 25.00, shown in bold.
  EXPECT_NE(h.find("<td class=\"best\">25.00</td>"), std::string::npos);
  EXPECT_EQ(ReportHtml(Fixture()).find("training-curve"), std::string::npos);
}

Image Pattern(int w, int h, int seed) {
  Image img;
  img.width = w;
  img.height = h;
  img.rgb.resize(img.Pixels() * 3);
  unsigned s = static_cast<unsigned>(seed);
  for (auto& v : img.rgb) {
    s = s * 1664525u + 1013904223u;
    v = static_cast<std::uint8_t>(s >> 24);
  }
  return img;
}

std::vector<float> Unit(const Image& img) {
  std::vector<float> out;
  for (auto v : img.rgb) out.push_back(v / 255.0f);
  return out;
}

TEST(ReportTest, ScoreImagesIsTheMetricsOnEightBitValues) {
  const Image a = Pattern(16, 12, 1), b = Pattern(16, 12, 2);
  const Scores s = ScoreImages(a, b);
  EXPECT_EQ(s.psnr, Psnr(Unit(a), Unit(b)));
  EXPECT_EQ(s.ssim, Ssim(Unit(a), Unit(b), 16, 12));
  EXPECT_EQ(s.de76, MeanDeltaE76(Unit(a), Unit(b)));
  EXPECT_EQ(s.de2000, MeanDeltaE2000(Unit(a), Unit(b)));
  EXPECT_LT(s.psnr, 15);  // two unrelated noise images
  const Scores tiny = ScoreImages(Pattern(10, 20, 1), Pattern(10, 20, 2));
  EXPECT_TRUE(std::isnan(tiny.ssim));
  EXPECT_TRUE(std::isfinite(tiny.psnr));
  EXPECT_THROW(ScoreImages(Pattern(16, 12, 1), Pattern(12, 16, 1)), Error);
}

}  // namespace
}  // namespace fusedep
