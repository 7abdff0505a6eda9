// The container of training checkpoints and data files: a 16-byte magic, a u32 version, parts
// (each a u64 length then its bytes) and an FNV-1a 64 checksum of everything before it, all
// little-endian. Internal to the learn layer.
#pragma once
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

namespace fusedep::learn {

// The container's bytes.
std::string PackParts(const char (&magic)[16], std::uint32_t version,
                      const std::vector<std::string>& parts);

// The `count` parts of a container; throws Error naming `origin` and the problem for anything
// else (wrong magic or version, a checksum mismatch, truncation).
std::vector<std::string> UnpackParts(std::string_view bytes, const char (&magic)[16],
                                     std::uint32_t version, std::size_t count,
                                     const std::string& origin);

}  // namespace fusedep::learn
