// Text helpers: the rules for user-given strings that reach G-code, CSV and JSON, and the escape
// shared by the writers of SVG and HTML.
#pragma once
#include <cstddef>
#include <string>
#include <string_view>

namespace fusedep {

// What a string must be to reach a G-code comment, a CSV header or a message as one line: valid
// UTF-8, no control characters (bytes 0x00-0x1f and 0x7f: no line break can start a new G-code
// command), at most `max_bytes` bytes. Returns why `s` is not, or "" when it is.
std::string LineTextProblem(std::string_view s, std::size_t max_bytes);

// Lines of G-code given by the user (start and end code): lines joined by '\n', each a
// LineTextProblem-clean line where a tab is also allowed. Returns the problem, or "".
std::string CodeTextProblem(std::string_view s, std::size_t max_bytes);

// A material's name, which is a column of feedrates.csv and a G-code comment: a clean line of
// 1 to kMaxNameBytes bytes without a comma or double quote and without white space at either end.
inline constexpr std::size_t kMaxNameBytes = 64;
std::string NameProblem(std::string_view s);

// `s` made safe to quote in a one-line message: printable ASCII and valid UTF-8 sequences kept,
// a line break, carriage return, tab or NUL written as \n, \r, \t, \0, any other control byte or
// byte that is not part of valid UTF-8 as \xNN; cut after `max_bytes` bytes of input with "...".
// Text read from a user's file (a CSV field, a G-code word) goes through it before it reaches an
// error message, so a message stays one line of text whatever the file holds.
std::string Printable(std::string_view s, std::size_t max_bytes = 40);
// The length to which a whole message, file names and all, is made printable.
inline constexpr std::size_t kMessageBytes = 400;

// `s` with the five XML special characters replaced by entities (&amp; &lt; &gt; &quot; &#39;),
// safe inside element text and quoted attribute values of SVG and HTML.
inline std::string XmlEscape(std::string_view s) {
  std::string out;
  out.reserve(s.size());
  for (char c : s) {
    switch (c) {
      case '&':
        out += "&amp;";
        break;
      case '<':
        out += "&lt;";
        break;
      case '>':
        out += "&gt;";
        break;
      case '"':
        out += "&quot;";
        break;
      case '\'':
        out += "&#39;";
        break;
      default:
        out += c;
    }
  }
  return out;
}

}  // namespace fusedep
