// File helpers: whole-file reads, atomic writes (temporary name, then rename), content hashes.
#pragma once
#include <cstdint>
#include <filesystem>
#include <functional>
#include <string>
#include <string_view>

namespace fusedep {

// Reads a whole file as bytes; throws Error naming the path when it cannot.
std::string ReadFile(const std::filesystem::path& path);

// Writes through `write` into a temporary file beside `path`, then renames it over `path`, so a
// reader never sees a half-written file. `write` receives the temporary path. On any exception
// the temporary file is removed and the exception propagates; `path` is left untouched.
void WriteAtomically(const std::filesystem::path& path,
                     const std::function<void(const std::filesystem::path& tmp)>& write);

// Same, for content already in memory.
void WriteFileAtomically(const std::filesystem::path& path, std::string_view content);

// Receives text in successive pieces (a file being written, a string being built). A piece is
// valid only during the call.
using TextSink = std::function<void(std::string_view piece)>;

// Like WriteFileAtomically for text produced in pieces: `produce` is called once with a sink that
// appends to the temporary file, so large outputs never sit in memory whole. On any exception
// (from `produce` or the file) the temporary file is removed and `path` is left untouched.
void WriteTextAtomically(const std::filesystem::path& path,
                         const std::function<void(const TextSink& sink)>& produce);

// 64-bit FNV-1a hash of bytes (a cache key, not a cryptographic digest).
std::uint64_t Fnv1a64(std::string_view bytes, std::uint64_t seed = 0xcbf29ce484222325ull);

// A file shipped in the source tree's data/ folder (materials, printers, samples): the built-in
// absolute path when it exists, else `rel` relative to data/ in the working directory.
std::filesystem::path DataFile(const std::string& rel);
// A file of the source tree outside data/ (configs/, models/), found the same way.
std::filesystem::path ProjectFile(const std::string& rel);

// Reports progress of a long computation as a fraction in [0, 1]; may be empty.
using ProgressFn = std::function<void(double fraction)>;

}  // namespace fusedep
