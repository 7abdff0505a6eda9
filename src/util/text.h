// Text helpers shared by the writers of SVG and HTML.
#pragma once
#include <string>
#include <string_view>

namespace fusedep {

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
