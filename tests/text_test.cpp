// Tests of util/text: what user-given strings may hold where they reach G-code, CSV and JSON.
#include "util/text.h"

#include <gtest/gtest.h>

namespace fusedep {
namespace {

TEST(Text, LinesHoldNoControlCharactersAndAreUtf8) {
  EXPECT_EQ(LineTextProblem("Mixing 5 \"Prusa\" ähnlich", 100), "");
  EXPECT_NE(LineTextProblem("p\nM104 S300", 100).find("0x0a at 2"), std::string::npos);
  EXPECT_NE(LineTextProblem("p\rM104", 100).find("0x0d"), std::string::npos);
  EXPECT_NE(LineTextProblem("tab\there", 100).find("0x09"), std::string::npos);
  EXPECT_NE(LineTextProblem(std::string("nul\0x", 5), 100).find("0x00"), std::string::npos);
  EXPECT_NE(LineTextProblem("del\x7f", 100).find("0x7f"), std::string::npos);
  EXPECT_EQ(LineTextProblem("x\xff", 100), "is not valid UTF-8");
  EXPECT_EQ(LineTextProblem("\xc0\xaf", 100), "is not valid UTF-8");  // overlong '/'
  EXPECT_NE(LineTextProblem("abcdef", 5).find("6 bytes long, more than 5"), std::string::npos);
}

TEST(Text, CodeMayBreakLinesAndUseTabsButNothingElse) {
  EXPECT_EQ(CodeTextProblem("G28\nG1 Z5\t; lift\n", 100), "");
  EXPECT_NE(CodeTextProblem("G28\nM104 S200\rM104 S300", 100).find("line 2"), std::string::npos);
  EXPECT_NE(CodeTextProblem("G28\n\x1b[2J", 100).find("line 2"), std::string::npos);
}

TEST(Text, NamesAreCsvColumnsThatReadBack) {
  for (const char* ok : {"cyan", "blå PLA 2", "K-1 (matte)"}) EXPECT_EQ(NameProblem(ok), "") << ok;
  EXPECT_EQ(NameProblem(""), "is empty");
  for (const char* bad : {"cy,an", "say \"cyan\""})
    EXPECT_NE(NameProblem(bad).find("comma or a double quote"), std::string::npos) << bad;
  for (const char* bad : {" cyan", "cyan ", "   "})
    EXPECT_NE(NameProblem(bad).find("space"), std::string::npos) << bad;
  EXPECT_NE(NameProblem("cy\nan").find("control character"), std::string::npos);
  EXPECT_EQ(NameProblem(std::string(kMaxNameBytes, 'c')), "");
  EXPECT_NE(NameProblem(std::string(kMaxNameBytes + 1, 'c')).find("bytes"), std::string::npos);
}

// Text from a user's file in a message: printable ASCII and UTF-8 kept, every other byte escaped,
// cut after the limit.
TEST(Text, PrintableEscapesWhatIsNotText) {
  EXPECT_EQ(Printable("X1e3"), "X1e3");
  EXPECT_EQ(Printable(std::string("a\nb\r\t\0c", 7)), "a\\nb\\r\\t\\0c");
  EXPECT_EQ(Printable("\x1b[2J\x7f"), "\\x1b[2J\\x7f");
  EXPECT_EQ(Printable("bl\xc3\xa5"), "bl\xc3\xa5");         // UTF-8 (å) kept
  EXPECT_EQ(Printable("\xc3(\xff"), "\\xc3(\\xff");         // a broken sequence, a stray byte
  EXPECT_EQ(Printable("\xed\xa0\x80"), "\\xed\\xa0\\x80");  // a surrogate is not UTF-8
  EXPECT_EQ(Printable(std::string(50, 'z'), 40), std::string(40, 'z') + "...");
}

}  // namespace
}  // namespace fusedep
