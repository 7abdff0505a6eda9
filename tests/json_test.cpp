// Tests of util/json: bounded parsing of user JSON, brief descriptions, and dumps that survive
// bytes that are not UTF-8.
#include "util/json.h"

#include <gtest/gtest.h>

#include <cmath>

#include "util/error.h"

namespace fusedep {
namespace {

std::string ErrorOf(std::string_view text, bool comments = false) {
  try {
    ParseJson(text, "f.json", comments);
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

std::string Nested(int depth) { return std::string(depth, '[') + std::string(depth, ']'); }

TEST(Json, NestingIsBoundedAtTheLimit) {
  EXPECT_EQ(ParseJson(Nested(kMaxJsonDepth), "f.json").dump(), Nested(kMaxJsonDepth));
  const std::string deeper = ErrorOf(Nested(kMaxJsonDepth + 1));
  EXPECT_NE(deeper.find("f.json"), std::string::npos) << deeper;
  EXPECT_NE(deeper.find("deeper than 64"), std::string::npos) << deeper;
  // Objects count as levels too, and a depth far beyond the stack's is refused just the same.
  std::string objects;
  for (int i = 0; i < kMaxJsonDepth + 1; ++i) objects += "{\"a\":";
  objects += "1" + std::string(kMaxJsonDepth + 1, '}');
  EXPECT_NE(ErrorOf(objects).find("deeper"), std::string::npos);
  EXPECT_NE(ErrorOf(Nested(1000000)).find("deeper"), std::string::npos);
}

TEST(Json, OverflowingNumbersAndSyntaxErrorsNameTheSource) {
  for (const char* text : {"{\"x\": 1e999}", "[-1e400]"}) {
    const std::string e = ErrorOf(text);
    EXPECT_NE(e.find("f.json: a number is out of range"), std::string::npos) << e;
  }
  EXPECT_NE(ErrorOf("{\"x\": }").find("f.json: not valid JSON"), std::string::npos);
  EXPECT_NE(ErrorOf("\"\xff\"").find("not valid JSON"), std::string::npos);  // not UTF-8
  EXPECT_NE(ErrorOf("{/* c */ \"x\": 1}").find("not valid JSON"), std::string::npos);
  EXPECT_EQ(ParseJson("{/* c */ \"x\": 1}", "f.json", true)["x"], 1);
  EXPECT_EQ(ParseJson("{\"x\": 5e-324}", "f.json")["x"].get<double>(), 5e-324);
}

TEST(Json, BriefNeverDumpsContainers) {
  EXPECT_EQ(JsonBrief(nlohmann::json::parse(Nested(kMaxJsonDepth))), "an array of 1 values");
  EXPECT_EQ(JsonBrief(nlohmann::json::parse("{\"a\": 1, \"b\": 2}")), "an object of 2 fields");
  EXPECT_EQ(JsonBrief(3.5), "3.5");
  EXPECT_EQ(JsonBrief(std::string(100, 'x')), "\"" + std::string(56, 'x') + "...");
}

TEST(Json, DumpReplacesBytesThatAreNotUtf8) {
  const nlohmann::json j = {{"image", std::string("x\xff.png")}};
  EXPECT_THROW((void)j.dump(), nlohmann::json::type_error);     // what a plain dump does
  EXPECT_EQ(DumpJson(j), "{\"image\":\"x\xef\xbf\xbd.png\"}");  // U+FFFD
}

// The message of reading `read` from the document `text`.
template <class F>
std::string FieldError(std::string_view text, F&& read) {
  const nlohmann::json j = ParseJson(text, "f.json");
  try {
    read(JsonField(j, "f.json: metadata"));
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

TEST(JsonField, ReadsEveryKind) {
  const nlohmann::json j = ParseJson(
      R"({"b": true, "i": -3, "u": 18446744073709551615, "x": 2.5, "n": null, "s": "t",
          "a": [1, [2, 3]]})",
      "f.json");
  const JsonField f(j, "f.json");
  EXPECT_TRUE(f["b"].Bool());
  EXPECT_EQ(f["i"].Integer(), -3);
  EXPECT_EQ(f["u"].Unsigned(), 18446744073709551615ull);
  EXPECT_EQ(f["x"].Number(), 2.5);
  EXPECT_EQ(f["i"].Number(), -3.0);  // an integer is a number
  EXPECT_TRUE(std::isnan(f["n"].NumberOrNull()));
  EXPECT_EQ(f["x"].NumberOrNull(), 2.5);
  EXPECT_EQ(f["s"].String(), "t");
  EXPECT_EQ(f["a"].size(), 2u);
  EXPECT_EQ(f["a"][1][0].Integer(), 2);
  EXPECT_TRUE(f["s"].present());
  EXPECT_FALSE(f["absent"].present());
}

TEST(JsonField, ErrorsNameTheDocumentAndTheField) {
  auto has = [](const std::string& message, const std::string& part) {
    return message.find(part) != std::string::npos;
  };
  std::string e = FieldError(R"({"a": 1})", [](const JsonField& f) { f["b"].Integer(); });
  EXPECT_TRUE(has(e, "f.json: metadata field \"b\" is missing")) << e;
  e = FieldError(R"({"a": "1"})", [](const JsonField& f) { f["a"].Integer(); });
  EXPECT_TRUE(has(e, "f.json: metadata field \"a\" must be an integer, not \"1\"")) << e;
  e = FieldError(R"({"a": 1.5})", [](const JsonField& f) { f["a"].Integer(); });
  EXPECT_TRUE(has(e, "must be an integer")) << e;
  e = FieldError(R"({"a": -1})", [](const JsonField& f) { f["a"].Unsigned(); });
  EXPECT_TRUE(has(e, "must be a non-negative integer")) << e;
  e = FieldError(R"({"a": 9223372036854775808})", [](const JsonField& f) { f["a"].Integer(); });
  EXPECT_TRUE(has(e, "out of range")) << e;
  e = FieldError(R"({"a": [1, {"k": true}]})", [](const JsonField& f) { f["a"][1]["k"].String(); });
  EXPECT_TRUE(has(e, "f.json: metadata field \"a\"[1][\"k\"] must be a string, not true")) << e;
  e = FieldError(R"({"a": [1]})", [](const JsonField& f) { f["a"][3].Number(); });
  EXPECT_TRUE(has(e, "field \"a\"[3] is missing")) << e;
  e = FieldError(R"({"a": 1})", [](const JsonField& f) { f["a"][0].Number(); });
  EXPECT_TRUE(has(e, "field \"a\" must be an array, not 1")) << e;
  e = FieldError(R"([1])", [](const JsonField& f) { f["a"].Bool(); });
  EXPECT_TRUE(has(e, "f.json: metadata must be an object, not an array of 1 values")) << e;
  e = FieldError(R"({"a": null})", [](const JsonField& f) { f["a"].Bool(); });
  EXPECT_TRUE(has(e, "must be true or false, not null")) << e;
}

}  // namespace
}  // namespace fusedep
