// Shared by the libFuzzer harnesses: the input as a file, and the one rule every loader keeps.
#pragma once
#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <string>
#include <string_view>

#include "util/error.h"

namespace fusedep::fuzz {

// The input written to a file of this process's scratch folder (loaders that take a path read it
// back through ReadFile, as they read users' files).
inline std::filesystem::path InputFile(std::string_view bytes, const char* name) {
  static const std::filesystem::path dir = [] {
    std::filesystem::path d =
        std::filesystem::temp_directory_path() / ("fusedep-fuzz-" + std::to_string(::getpid()));
    std::filesystem::create_directories(d);
    return d;
  }();
  const std::filesystem::path file = dir / name;
  std::ofstream out(file, std::ios::binary | std::ios::trunc);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  return file;
}

inline std::string_view Bytes(const std::uint8_t* data, std::size_t size) {
  return {reinterpret_cast<const char*>(data), size};
}

// A loader may accept its input or reject it with fusedep::Error (one line for the user). Any
// other exception escapes the harness, and libFuzzer reports it as a crash, like a sanitizer
// report or a signal.
template <class F>
void OnlyErrors(F&& load) {
  try {
    load();
  } catch (const fusedep::Error&) {
  }
}

// OnlyErrors, and the message of the Error must be one line of text: no line break or other
// control byte (text from the input reaches a message only through util/text.h's Printable).
template <class F>
void OnlyOneLineErrors(F&& load) {
  try {
    load();
  } catch (const fusedep::Error& e) {
    for (const char* p = e.what(); *p; ++p) {
      const auto c = static_cast<unsigned char>(*p);
      if (c < 0x20 || c == 0x7f) __builtin_trap();
    }
  }
}

}  // namespace fusedep::fuzz
