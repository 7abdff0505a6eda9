#include "util/json.h"

#include <fmt/format.h>

#include <cmath>
#include <limits>

#include "util/error.h"
#include "util/text.h"

namespace fusedep {

using nlohmann::json;

namespace {

struct TooDeep {};

}  // namespace

json ParseJson(std::string_view text, const std::string& source, bool comments) {
  const json::parser_callback_t limit = [](int depth, json::parse_event_t event, json&) {
    if (depth >= kMaxJsonDepth &&
        (event == json::parse_event_t::object_start || event == json::parse_event_t::array_start))
      throw TooDeep{};
    return true;
  };
  try {
    return json::parse(text, limit, /*allow_exceptions=*/true, comments);
  } catch (const TooDeep&) {
    throw Error(
        fmt::format("{}: arrays and objects nest deeper than {} levels", source, kMaxJsonDepth));
  } catch (const json::parse_error& e) {  // its text quotes the input's bytes: made printable
    throw Error(fmt::format("{}: not valid JSON: {}", source, Printable(e.what(), kMessageBytes)));
  } catch (const json::out_of_range& e) {
    throw Error(fmt::format("{}: a number is out of range (values must be finite): {}", source,
                            Printable(e.what(), kMessageBytes)));
  } catch (const json::exception& e) {
    throw Error(fmt::format("{}: not valid JSON: {}", source, Printable(e.what(), kMessageBytes)));
  }
}

json FiniteOrNull(double v) { return std::isfinite(v) ? json(v) : json(); }

std::string JsonBrief(const json& value) {
  if (value.is_array()) return fmt::format("an array of {} values", value.size());
  if (value.is_object()) return fmt::format("an object of {} fields", value.size());
  std::string s = DumpJson(value);
  if (s.size() > 60) s = s.substr(0, 57) + "...";
  return s;
}

std::string DumpJson(const json& value, int indent) {
  return value.dump(indent, ' ', /*ensure_ascii=*/false, json::error_handler_t::replace);
}

JsonField::JsonField(const json& document, std::string name)
    : value_(&document), name_(std::move(name)), root_(true) {}

const json& JsonField::Require(bool (json::*is_kind)() const noexcept, const char* kind) const {
  if (!value_) throw Error(fmt::format("{} is missing", name_));
  if (!(value_->*is_kind)())
    throw Error(fmt::format("{} must be {}, not {}", name_, kind, JsonBrief(*value_)));
  return *value_;
}

JsonField JsonField::operator[](std::string_view key) const {
  const json& object = Require(&json::is_object, "an object");
  const std::string name =
      root_ ? fmt::format("{} field \"{}\"", name_, key) : fmt::format("{}[\"{}\"]", name_, key);
  const auto it = object.find(key);
  return JsonField(it == object.end() ? nullptr : &*it, name);
}

JsonField JsonField::operator[](std::size_t index) const {
  const json& array = Require(&json::is_array, "an array");
  return JsonField(index < array.size() ? &array[index] : nullptr,
                   fmt::format("{}[{}]", name_, index));
}

const json& JsonField::value() const {
  if (!value_) throw Error(fmt::format("{} is missing", name_));
  return *value_;
}

std::size_t JsonField::size() const { return Require(&json::is_array, "an array").size(); }

bool JsonField::Bool() const { return Require(&json::is_boolean, "true or false").get<bool>(); }

std::int64_t JsonField::Integer() const {
  const json& v = Require(&json::is_number_integer, "an integer");
  if (v.is_number_unsigned() &&
      v.get<std::uint64_t>() > static_cast<std::uint64_t>(std::numeric_limits<std::int64_t>::max()))
    throw Error(fmt::format("{} is out of range: {}", name_, JsonBrief(v)));
  return v.get<std::int64_t>();
}

std::int64_t JsonField::IntegerIn(std::int64_t lo, std::int64_t hi) const {
  const std::int64_t v = Integer();
  if (v < lo || v > hi) throw Error(fmt::format("{} = {} is outside [{}, {}]", name_, v, lo, hi));
  return v;
}

std::uint64_t JsonField::Unsigned() const {
  const json& v = Require(&json::is_number_integer, "a non-negative integer");
  if (!v.is_number_unsigned() && v.get<std::int64_t>() < 0)
    throw Error(fmt::format("{} must be a non-negative integer, not {}", name_, JsonBrief(v)));
  return v.get<std::uint64_t>();
}

double JsonField::Number() const { return Require(&json::is_number, "a number").get<double>(); }

double JsonField::NumberOrNull() const {
  if (value_ && value_->is_null()) return std::numeric_limits<double>::quiet_NaN();
  return Require(&json::is_number, "a number or null").get<double>();
}

std::string JsonField::String() const {
  return Require(&json::is_string, "a string").get<std::string>();
}

void ReadIfPresent(const JsonField& field, bool& out) {
  if (field.present()) out = field.Bool();
}

void ReadIfPresent(const JsonField& field, int& out) {
  if (field.present())
    out = static_cast<int>(
        field.IntegerIn(std::numeric_limits<int>::min(), std::numeric_limits<int>::max()));
}

void ReadIfPresent(const JsonField& field, std::int64_t& out) {
  if (field.present()) out = field.Integer();
}

void ReadIfPresent(const JsonField& field, double& out) {
  if (field.present()) out = field.Number();
}

void ReadIfPresent(const JsonField& field, std::string& out) {
  if (field.present()) out = field.String();
}

}  // namespace fusedep
