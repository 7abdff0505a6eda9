// Tests of the feed-rate CSV: exact round trip, and each kind of bad file rejected by name.
#include "print/feedrates.h"

#include <gtest/gtest.h>

#include <cstring>
#include <random>

#include "util/error.h"

namespace fusedep {
namespace {

const std::vector<std::string> kNames = {"c", "m", "y"};

Mixtures RandomCommands(std::size_t rows, std::mt19937& rng) {
  Mixtures m(rows, 3);
  std::uniform_real_distribution<double> u(0, 1);
  for (std::size_t r = 0; r < rows; ++r) {
    double a = u(rng), b = u(rng) * (1 - a);
    m.row(r)[0] = a;
    m.row(r)[1] = b;
    m.row(r)[2] = 1 - a - b;
  }
  return m;
}

std::string Valid(int w, int h) {
  std::mt19937 rng(1);
  return FeedRatesCsv(Path::Serpentine(w, h), RandomCommands(std::size_t(w) * h, rng), kNames);
}

void ExpectRejected(const std::string& csv, const std::string& message, int w = 0, int h = 0) {
  try {
    ParseFeedRates(csv, "rates.csv", w, h);
    ADD_FAILURE() << "accepted: " << message;
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(message), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("rates.csv"), std::string::npos) << e.what();
  }
}

TEST(FeedRates, RoundTripIsBitExact) {
  std::mt19937 rng(3);
  const Path path = Path::Serpentine(7, 4);
  const Mixtures u = RandomCommands(28, rng);
  const FeedRates back = ParseFeedRates(FeedRatesCsv(path, u, kNames), "x");
  EXPECT_EQ(back.width, 7);
  EXPECT_EQ(back.height, 4);
  EXPECT_EQ(back.materials, kNames);
  ASSERT_EQ(back.commands.w.size(), u.w.size());
  EXPECT_EQ(0, std::memcmp(back.commands.w.data(), u.w.data(), u.w.size() * sizeof(double)));
}

TEST(FeedRates, PiecesJoinToTheWholeText) {
  std::mt19937 rng(5);
  const Path path = Path::Serpentine(190, 120);  // over 1 MiB of text: several pieces
  const Mixtures u = RandomCommands(path.steps(), rng);
  std::string joined;
  int pieces = 0;
  WriteFeedRatesCsv(path, u, kNames, [&](std::string_view piece) {
    EXPECT_FALSE(piece.empty());
    joined += piece;
    ++pieces;
  });
  EXPECT_GT(pieces, 1);
  EXPECT_EQ(joined, FeedRatesCsv(path, u, kNames));
  EXPECT_THROW(WriteFeedRatesCsv(path, u, {"c", "m"}, [](std::string_view) {}), Error);
}

TEST(FeedRates, HeaderAndRowsFollowThePath) {
  const std::string csv = Valid(3, 2);
  EXPECT_EQ(csv.substr(0, csv.find('\n')), "step,row,col,c,m,y");
  // Step 3 is the first of the second row, which runs right to left: row 1, col 2.
  std::size_t pos = 0;
  for (int i = 0; i < 4; ++i) pos = csv.find('\n', pos) + 1;
  EXPECT_EQ(csv.substr(pos, 6), "3,1,2,");
}

TEST(FeedRates, RejectsBadFiles) {
  const std::string good = Valid(3, 2);
  const std::string header = good.substr(0, good.find('\n') + 1);
  ExpectRejected("", "empty");
  ExpectRejected("a,b,c\n", "header");
  ExpectRejected(header + "0,0,0,0.5,0.5\n", "columns");
  ExpectRejected(header + "0,0,0,0.5,0.5,0.5\n", "off the simplex");
  ExpectRejected(header + "0,0,0,nan,0.5,0.5\n", "not finite");
  ExpectRejected(header + "0,0,0,-0.5,1,0.5\n", "negative");
  ExpectRejected(header + "0,0,0,abc,0.5,0.5\n", "not a number");
  ExpectRejected(header + "1,0,0,1,0,0\n", "out of sequence");
  ExpectRejected(header, "no feed-rate rows");
  // Too few and too many rows for a stated size.
  ExpectRejected(good, "needs 9", 3, 3);
  ExpectRejected(good, "needs 3", 3, 1);
  // A row at the wrong pixel for the serpentine path.
  std::string swapped = header +
                        "0,0,0,1,0,0\n1,0,1,1,0,0\n2,0,2,1,0,0\n3,1,0,1,0,0\n"
                        "4,1,1,1,0,0\n5,1,2,1,0,0\n";
  ExpectRejected(swapped, "serpentine");
}

TEST(FeedRates, MismatchedCommandsAreRejectedOnWrite) {
  std::mt19937 rng(2);
  EXPECT_THROW(FeedRatesCsv(Path::Serpentine(2, 2), RandomCommands(3, rng), kNames), Error);
  EXPECT_THROW(FeedRatesCsv(Path::Serpentine(2, 2), RandomCommands(4, rng), {"a", "b"}), Error);
}

}  // namespace
}  // namespace fusedep
