// JSON that a user hands fusedep: parsed within bounds, described briefly in messages, and
// written without failing on file names that are not UTF-8.
#pragma once
#include <cstddef>
#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>
#include <string_view>

namespace fusedep {

// The deepest nesting of arrays and objects accepted in any input JSON (fusedep's own files nest
// at most 4 deep). Deeper documents are refused while parsing, before anything walks or dumps
// them recursively.
inline constexpr int kMaxJsonDepth = 64;

// Parses `text`; throws Error starting with `source` for invalid JSON, a number outside the range
// of a double (1e999: JSON has no infinity) or nesting deeper than kMaxJsonDepth.
// `comments` allows // and /* */ comments.
nlohmann::json ParseJson(std::string_view text, const std::string& source, bool comments = false);

// A short description of a value for an error message: a scalar as JSON (cut at 60 characters),
// an array or object by its kind and size. Never walks nested values.
std::string JsonBrief(const nlohmann::json& value);

// v as a JSON number when it is finite, otherwise null (how fusedep writes a value that is not
// defined or not measured: the PSNR of identical images is +infinity, JSON has no infinity).
nlohmann::json FiniteOrNull(double v);

// value.dump(indent) with any byte sequence that is not UTF-8 (a file name from the command line
// or a folder listing) replaced by U+FFFD instead of throwing.
std::string DumpJson(const nlohmann::json& value, int indent = -1);

// A checked view of one value inside a parsed JSON document, for reading files field by field:
// every accessor checks that the value is there and of the kind asked for, and otherwise throws
// Error naming the value, e.g. `checkpoint F: metadata field "rows"[2][4] must be a number, not
// "x"` or `... field "iteration" is missing`. Never a JSON exception. The document must outlive
// the view.
class JsonField {
 public:
  // The whole document, named `name` in messages (e.g. "checkpoint F: metadata").
  JsonField(const nlohmann::json& document, std::string name);

  // A field of this object, or an element of this array; a missing one is reported when read.
  // Throws if this value is missing or not an object (an array).
  JsonField operator[](std::string_view key) const;
  JsonField operator[](std::size_t index) const;

  bool present() const { return value_ != nullptr; }
  // The value itself, of any kind (throws if missing).
  const nlohmann::json& value() const;
  const std::string& name() const { return name_; }
  // The elements of an array.
  std::size_t size() const;

  bool Bool() const;
  std::int64_t Integer() const;
  // An integer within [lo, hi].
  std::int64_t IntegerIn(std::int64_t lo, std::int64_t hi) const;
  std::uint64_t Unsigned() const;
  double Number() const;
  // A number, or NaN for null (how fusedep writes a value that was not measured).
  double NumberOrNull() const;
  std::string String() const;

 private:
  JsonField(const nlohmann::json* value, std::string name)
      : value_(value), name_(std::move(name)) {}
  const nlohmann::json& Require(bool (nlohmann::json::*is_kind)() const noexcept,
                                const char* kind) const;

  const nlohmann::json* value_;
  std::string name_;
  bool root_ = false;
};

// An optional field of an options file: read into `out`, checked for out's kind (an int must be
// an integer within int's range), when it is there; `out` keeps its default when it is missing.
void ReadIfPresent(const JsonField& field, bool& out);
void ReadIfPresent(const JsonField& field, int& out);
void ReadIfPresent(const JsonField& field, std::int64_t& out);
void ReadIfPresent(const JsonField& field, double& out);
void ReadIfPresent(const JsonField& field, std::string& out);

}  // namespace fusedep
