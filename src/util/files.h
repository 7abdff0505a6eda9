// File helpers: bounded whole-file reads, atomic writes (temporary name, then rename), output
// transactions (every output of a command renamed only when all succeeded), content hashes.
#pragma once
#include <cstdint>
#include <filesystem>
#include <functional>
#include <mutex>
#include <string>
#include <string_view>
#include <vector>

namespace fusedep {

// The most bytes fusedep reads from each kind of input file (README "Limits"). A larger file is
// refused before it is read: every loader reads the whole file into memory.
inline constexpr std::uint64_t kMaxJsonFileBytes = 4ull << 20;     // materials, printer, config
inline constexpr std::uint64_t kMaxImageFileBytes = 256ull << 20;  // PNG or JPEG
inline constexpr std::uint64_t kMaxFeedRatesBytes = 2ull << 30;    // feedrates.csv
inline constexpr std::uint64_t kMaxPolicyBytes = 256ull << 20;     // policy.pt
inline constexpr std::uint64_t kMaxCheckpointBytes = 2ull << 30;   // training checkpoints
inline constexpr std::uint64_t kMaxReadBytes = 2ull << 30;         // anything else

// Reads a whole regular file (symbolic links are followed) as bytes. Throws Error naming the path
// when it is missing, not a regular file (a directory, device, FIFO or socket: never read, so a
// FIFO cannot hang and /dev/zero cannot exhaust memory), larger than `max_bytes`, or unreadable.
std::string ReadFile(const std::filesystem::path& path, std::uint64_t max_bytes = kMaxReadBytes);

// A file's identity: device and inode.
struct FileIdentity {
  std::uint64_t device = 0, inode = 0;
};

// When WriteAtomically renames its temporary file: at once, or (kWithTransaction, the default)
// at the Commit of the OutputTransaction alive at the time, if any.
enum class RenameWhen { kWithTransaction, kNow };

// Writes through `write` into a temporary file beside `path`, then renames it over `path`, so a
// reader never sees a half-written file. On any exception the temporary file is removed and the
// exception propagates; `path` is left untouched. While the temporary exists it is removed if the
// process gets SIGINT or SIGTERM (after RemoveTemporariesOnSignals).
//
// The temporary is NAME.PID.tmp (PID: this process), created exclusively and without following
// links (O_CREAT | O_EXCL | O_NOFOLLOW): whatever was at that name is removed first, never written
// through. `write` receives a path that opens the file created (/proc/self/fd/N on Linux), not
// the name, so a link put in its place while it is written is not followed either; before the
// rename the name must still be that file (a regular file, the same inode), else Error and
// nothing is renamed. Before creating it, temporaries of the same output left by processes that
// no longer exist (NAME.PID.tmp of a killed fusedep) are removed (RemoveStaleTemporaries).
void WriteAtomically(const std::filesystem::path& path,
                     const std::function<void(const std::filesystem::path& tmp)>& write,
                     RenameWhen when = RenameWhen::kWithTransaction);

// Removes NAME.PID.tmp beside `path` for every PID that is not a running process: the
// temporaries of `path` that a killed process (SIGKILL, a crash, a power cut) left. Only regular
// files owned by this user are removed, never a link; errors are ignored.
void RemoveStaleTemporaries(const std::filesystem::path& path);

// Throws Error unless `tmp` is still a regular file with identity `id` (checked before renaming
// a temporary over `path`).
void CheckTemporaryIsOurs(const std::filesystem::path& tmp, const FileIdentity& id,
                          const std::filesystem::path& path);

// Creates the output folder `dir` (and its parents) unless it is one. Throws Error naming it when
// it is a file (or anything but a folder) or cannot be created.
void CreateOutputFolder(const std::filesystem::path& dir);
// The check CreateOutputFolder starts with, without creating anything (for a command that checks
// where its outputs go before its work): Error when `dir` exists and is not a folder.
void CheckOutputFolder(const std::filesystem::path& dir);

// The file that `named` (a path written inside `naming_file`: an OBJ's mtllib, an MTL's map_Kd, a
// layout's materials_file) names, relative to naming_file's folder. It must lie inside that
// folder: not empty, not absolute, no '..' component, and no link leading out of the folder;
// otherwise Error naming both files. `what` names the field in the message ("mtllib"). The file
// itself is then read with ReadFile, which refuses what is not a regular file.
std::filesystem::path ResolveNamedFile(const std::filesystem::path& naming_file,
                                       const std::string& named, const std::string& what);

// Same, for content already in memory.
void WriteFileAtomically(const std::filesystem::path& path, std::string_view content,
                         RenameWhen when = RenameWhen::kWithTransaction);

// Receives text in successive pieces (a file being written, a string being built). A piece is
// valid only during the call.
using TextSink = std::function<void(std::string_view piece)>;

// Like WriteFileAtomically for text produced in pieces: `produce` is called once with a sink that
// appends to the temporary file, so large outputs never sit in memory whole. On any exception
// (from `produce` or the file) the temporary file is removed and `path` is left untouched.
void WriteTextAtomically(const std::filesystem::path& path,
                         const std::function<void(const TextSink& sink)>& produce);

// The outputs of one command, all or nothing. While a transaction is alive, WriteAtomically (from
// any thread) leaves each finished output under its temporary name; Commit renames them all. A
// transaction destroyed without Commit (an error was thrown) removes its temporaries, so a failed
// command leaves none of its outputs. One transaction at a time.
class OutputTransaction {
 public:
  OutputTransaction();
  ~OutputTransaction();
  OutputTransaction(const OutputTransaction&) = delete;
  OutputTransaction& operator=(const OutputTransaction&) = delete;

  // Renames every temporary to its final name, in the order they were written. Throws Error
  // (after removing the temporaries not yet renamed) when a rename fails.
  void Commit();

  // Used by WriteAtomically: a finished temporary waiting for Commit (it takes over `slot`).
  void Add(const std::filesystem::path& tmp, const std::filesystem::path& path, int slot,
           const FileIdentity& id);

 private:
  struct Pending {
    std::filesystem::path tmp, path;
    int slot;
    FileIdentity id;
  };
  void Discard();
  std::mutex mutex_;
  std::vector<Pending> pending_;
};

// Installs handlers for SIGINT and SIGTERM that remove the temporaries being written or waiting
// for a Commit, then end the process by the same signal (exit status 128 + signal in a shell).
void RemoveTemporariesOnSignals();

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
