// Checkpoint containers (container.h).
#include "learn/container.h"

#include <fmt/format.h>

#include <cstring>

#include "util/error.h"
#include "util/files.h"

namespace fusedep::learn {
namespace {

void PutU64(std::string& out, std::uint64_t v) {
  char b[8];
  std::memcpy(b, &v, 8);
  out.append(b, 8);
}

std::uint64_t GetU64(std::string_view in, std::size_t pos) {
  std::uint64_t v;
  std::memcpy(&v, in.data() + pos, 8);
  return v;
}

}  // namespace

std::string PackParts(const char (&magic)[16], std::uint32_t version,
                      const std::vector<std::string>& parts) {
  std::string b(magic, 16);
  b.append(reinterpret_cast<const char*>(&version), 4);
  for (const std::string& part : parts) {
    PutU64(b, part.size());
    b += part;
  }
  PutU64(b, Fnv1a64(b));
  return b;
}

std::vector<std::string> UnpackParts(std::string_view b, const char (&magic)[16],
                                     std::uint32_t version, std::size_t count,
                                     const std::string& origin) {
  auto bad = [&](const std::string& why) { return Error(fmt::format("{}: {}", origin, why)); };
  if (b.size() < 16 + 4 + 8 * (count + 1) || std::memcmp(b.data(), magic, 16) != 0)
    throw bad("not a fusedep file of this kind");
  if (Fnv1a64(b.substr(0, b.size() - 8)) != GetU64(b, b.size() - 8))
    throw bad("checksum mismatch: the file is corrupt");
  std::uint32_t v;
  std::memcpy(&v, b.data() + 16, 4);
  if (v != version) throw bad("unsupported version");
  std::size_t pos = 20;
  std::vector<std::string> parts(count);
  for (auto& part : parts) {
    if (pos + 8 > b.size() - 8) throw bad("truncated");
    const std::uint64_t len = GetU64(b, pos);
    pos += 8;
    if (len > b.size() - 8 - pos) throw bad("truncated");
    part = std::string(b.substr(pos, len));
    pos += len;
  }
  return parts;
}

}  // namespace fusedep::learn
