#include "util/text.h"

#include <fmt/format.h>

#include <algorithm>
#include <nlohmann/json.hpp>

namespace fusedep {

namespace {

bool IsUtf8(std::string_view s) {
  try {  // nlohmann's writer validates UTF-8 strictly (no overlongs, surrogates or stray bytes)
    (void)nlohmann::json(std::string(s)).dump();
    return true;
  } catch (const nlohmann::json::type_error&) {
    return false;
  }
}

std::string ControlProblem(std::string_view s, bool tab_allowed) {
  for (std::size_t i = 0; i < s.size(); ++i) {
    const auto c = static_cast<unsigned char>(s[i]);
    if ((c < 0x20 && !(tab_allowed && c == '\t')) || c == 0x7f)
      return fmt::format("contains a control character (byte 0x{:02x} at {})", c, i + 1);
  }
  return "";
}

std::string CommonProblem(std::string_view s, std::size_t max_bytes) {
  if (s.size() > max_bytes)
    return fmt::format("is {} bytes long, more than {}", s.size(), max_bytes);
  if (!IsUtf8(s)) return "is not valid UTF-8";
  return "";
}

}  // namespace

std::string LineTextProblem(std::string_view s, std::size_t max_bytes) {
  std::string problem = CommonProblem(s, max_bytes);
  return problem.empty() ? ControlProblem(s, false) : problem;
}

std::string CodeTextProblem(std::string_view s, std::size_t max_bytes) {
  std::string problem = CommonProblem(s, max_bytes);
  if (!problem.empty()) return problem;
  std::size_t line = 1, start = 0;
  for (;;) {
    const std::size_t end = s.find('\n', start);
    const std::string_view text =
        s.substr(start, end == std::string_view::npos ? end : end - start);
    problem = ControlProblem(text, true);
    if (!problem.empty()) return fmt::format("line {} {}", line, problem);
    if (end == std::string_view::npos) return "";
    start = end + 1;
    ++line;
  }
}

namespace {

// The length of the valid UTF-8 sequence at s[i] (2 to 4), or 0 when there is none.
std::size_t Utf8SequenceAt(std::string_view s, std::size_t i) {
  const auto c = static_cast<unsigned char>(s[i]);
  const std::size_t n = c >= 0xc2 && c <= 0xdf   ? 2
                        : c >= 0xe0 && c <= 0xef ? 3
                        : c >= 0xf0 && c <= 0xf4 ? 4
                                                 : 0;
  if (n == 0 || i + n > s.size()) return 0;
  for (std::size_t k = 1; k < n; ++k)
    if ((static_cast<unsigned char>(s[i + k]) & 0xc0) != 0x80) return 0;
  return IsUtf8(s.substr(i, n)) ? n : 0;  // overlongs and surrogates are not UTF-8
}

}  // namespace

std::string Printable(std::string_view s, std::size_t max_bytes) {
  std::string out;
  const std::size_t end = std::min(s.size(), max_bytes);
  for (std::size_t i = 0; i < end;) {
    const auto c = static_cast<unsigned char>(s[i]);
    if (c >= 0x20 && c < 0x7f) {
      out += static_cast<char>(c);
      ++i;
    } else if (c == '\n' || c == '\r' || c == '\t' || c == 0) {
      out += c == '\n' ? "\\n" : c == '\r' ? "\\r" : c == '\t' ? "\\t" : "\\0";
      ++i;
    } else if (const std::size_t n = c >= 0x80 ? Utf8SequenceAt(s, i) : 0; n > 0) {
      out.append(s.substr(i, n));
      i += n;
    } else {
      out += fmt::format("\\x{:02x}", c);
      ++i;
    }
  }
  if (s.size() > max_bytes) out += "...";
  return out;
}

std::string NameProblem(std::string_view s) {
  if (s.empty()) return "is empty";
  std::string problem = LineTextProblem(s, kMaxNameBytes);
  if (!problem.empty()) return problem;
  if (s.find_first_of(",\"") != std::string_view::npos)
    return "contains a comma or a double quote (it is a column of feedrates.csv)";
  if (s.front() == ' ' || s.back() == ' ')
    return "begins or ends with a space (feedrates.csv would not read it back)";
  return "";
}

}  // namespace fusedep
