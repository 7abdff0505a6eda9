#include "util/files.h"

#include <fmt/format.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <fstream>
#include <sstream>

#include "util/error.h"

namespace fusedep {

namespace fs = std::filesystem;

std::string ReadFile(const fs::path& path) {
  std::error_code ec;
  if (!fs::exists(path, ec)) throw Error(fmt::format("{}: no such file", path.string()));
  if (fs::is_directory(path, ec)) throw Error(fmt::format("{}: is a directory", path.string()));
  std::ifstream in(path, std::ios::binary);
  if (!in) throw Error(fmt::format("{}: cannot open: {}", path.string(), std::strerror(errno)));
  std::ostringstream ss;
  ss << in.rdbuf();
  if (in.bad()) throw Error(fmt::format("{}: read error", path.string()));
  return ss.str();
}

void WriteAtomically(const fs::path& path, const std::function<void(const fs::path& tmp)>& write) {
  fs::path dir = path.parent_path();
  if (!dir.empty()) {
    std::error_code ec;
    fs::create_directories(dir, ec);
    if (ec) throw Error(fmt::format("{}: cannot create directory: {}", dir.string(), ec.message()));
  }
  fs::path tmp = path;
  tmp += fmt::format(".{}.tmp", ::getpid());
  try {
    write(tmp);
    std::error_code ec;
    fs::rename(tmp, path, ec);
    if (ec) throw Error(fmt::format("{}: cannot write: {}", path.string(), ec.message()));
  } catch (...) {
    std::error_code ignored;
    fs::remove(tmp, ignored);
    throw;
  }
}

void WriteFileAtomically(const fs::path& path, std::string_view content) {
  WriteAtomically(path, [&](const fs::path& tmp) {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) throw Error(fmt::format("{}: cannot open for writing", path.string()));
    out.write(content.data(), static_cast<std::streamsize>(content.size()));
    out.close();
    if (!out) throw Error(fmt::format("{}: write failed (disk full?)", path.string()));
  });
}

void WriteTextAtomically(const fs::path& path,
                         const std::function<void(const TextSink& sink)>& produce) {
  WriteAtomically(path, [&](const fs::path& tmp) {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) throw Error(fmt::format("{}: cannot open for writing", path.string()));
    produce([&](std::string_view piece) {
      out.write(piece.data(), static_cast<std::streamsize>(piece.size()));
      if (!out) throw Error(fmt::format("{}: write failed (disk full?)", path.string()));
    });
    out.close();
    if (!out) throw Error(fmt::format("{}: write failed (disk full?)", path.string()));
  });
}

#ifndef FUSEDEP_DATA_DIR
#define FUSEDEP_DATA_DIR ""
#endif

fs::path DataFile(const std::string& rel) {
  const fs::path built_in = fs::path(FUSEDEP_DATA_DIR) / rel;
  std::error_code ec;
  if (!std::string_view(FUSEDEP_DATA_DIR).empty() && fs::exists(built_in, ec)) return built_in;
  return fs::path("data") / rel;
}

fs::path ProjectFile(const std::string& rel) {
  const fs::path built_in = fs::path(FUSEDEP_DATA_DIR).parent_path() / rel;
  std::error_code ec;
  if (!std::string_view(FUSEDEP_DATA_DIR).empty() && fs::exists(built_in, ec)) return built_in;
  return fs::path(rel);
}

std::uint64_t Fnv1a64(std::string_view bytes, std::uint64_t seed) {
  std::uint64_t h = seed;
  for (unsigned char c : bytes) {
    h ^= c;
    h *= 0x100000001b3ull;  // FNV-1a 64-bit prime (Fowler, Noll, Vo)
  }
  return h;
}

}  // namespace fusedep
