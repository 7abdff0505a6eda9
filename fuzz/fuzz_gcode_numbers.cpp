// Fuzzes the G-code reader's number grammar through a round trip: the input is read as the words
// of extruding moves (after M83, so that E is new material), painted with a mix that changes
// every step, and the painted G-code read back. A file the reader accepts must paint into one it
// accepts again, with every move's deposit kept (the writer rewrites E words inside the lines, so
// a word the reader split where the firmware does not, X1e3, came back as garbage before).
// Errors must be one line.
#include <cmath>

#include "fuzz/fuzz_paint.h"
#include "fuzz/fuzz_support.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view bytes = fusedep::fuzz::Bytes(data, size);
  fusedep::fuzz::OnlyOneLineErrors([&] {
    std::string text = "M83\n";
    std::size_t start = 0;  // each input line becomes a G1 move's words
    while (start < bytes.size()) {
      std::size_t end = bytes.find('\n', start);
      if (end == std::string_view::npos) end = bytes.size();
      if (end - start > 4000) return;  // room for the writer's longer E words under 4096 bytes
      text += "G1 ";
      text += bytes.substr(start, end - start);
      text += '\n';
      start = end + 1;
    }
    const fusedep::Toolpath tp = fusedep::ReadToolpath(text);
    double in = 0;
    for (const fusedep::ToolpathMove& m : tp.moves) in += m.deposit;
    if (!(in > 0)) return;
    const std::string painted = fusedep::fuzz::PaintAlternating(tp, 16);
    fusedep::Toolpath back;
    try {
      back = fusedep::ReadToolpath(painted);
    } catch (const fusedep::Error&) {
      __builtin_trap();  // what fusedep wrote, fusedep must read
    }
    double out = 0;
    for (const fusedep::ToolpathMove& m : back.moves) out += m.deposit;
    if (std::abs(in - out) > 1e-6 * std::max(1.0, std::abs(in)) + 1e-4) __builtin_trap();
  });
  return 0;
}
