#include "util/files.h"

#include <fcntl.h>
#include <fmt/format.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <csignal>
#include <cstring>
#include <fstream>

#include "util/error.h"
#include "util/text.h"

namespace fusedep {

namespace fs = std::filesystem;

namespace {

// Temporaries that exist right now, for the signal handler: fixed slots of plain characters, so
// that the handler neither allocates nor locks. A slot is claimed, filled, then marked live.
constexpr int kSlots = 256;
struct TempSlot {
  std::atomic<bool> claimed{false};
  std::atomic<bool> live{false};
  char path[4096];
};
TempSlot g_slots[kSlots];
std::atomic<OutputTransaction*> g_transaction{nullptr};

int RegisterTemporary(const fs::path& tmp) {
  const std::string& s = tmp.native();
  if (s.size() >= sizeof(TempSlot::path)) return -1;
  for (int i = 0; i < kSlots; ++i) {
    bool expected = false;
    if (!g_slots[i].claimed.compare_exchange_strong(expected, true)) continue;
    std::memcpy(g_slots[i].path, s.c_str(), s.size() + 1);
    g_slots[i].live.store(true, std::memory_order_release);
    return i;
  }
  return -1;  // more temporaries than slots: this one is not removed on a signal
}

void ReleaseTemporary(int slot) {
  if (slot < 0) return;
  g_slots[slot].live.store(false, std::memory_order_release);
  g_slots[slot].claimed.store(false, std::memory_order_release);
}

extern "C" void RemoveTemporariesAndDie(int sig) {
  for (TempSlot& slot : g_slots)
    if (slot.live.load(std::memory_order_acquire)) ::unlink(slot.path);
  // SA_RESETHAND restored the default action: the signal ends the process once this returns.
  ::raise(sig);
}

void RemoveQuietly(const fs::path& p) {
  std::error_code ignored;
  fs::remove(p, ignored);
}

}  // namespace

std::string ReadFile(const fs::path& path, std::uint64_t max_bytes) {
  // O_NONBLOCK: opening a FIFO must not wait for a writer; the type check below refuses it.
  const int fd = ::open(path.c_str(), O_RDONLY | O_NONBLOCK | O_CLOEXEC);
  if (fd < 0) {
    const int err = errno;
    if (err == ENOENT) throw Error(fmt::format("{}: no such file", path.string()));
    throw Error(fmt::format("{}: cannot open: {}", path.string(), std::strerror(err)));
  }
  struct Closer {
    int fd;
    ~Closer() { ::close(fd); }
  } closer{fd};
  struct stat st {};
  if (::fstat(fd, &st) != 0)
    throw Error(fmt::format("{}: cannot read: {}", path.string(), std::strerror(errno)));
  if (S_ISDIR(st.st_mode)) throw Error(fmt::format("{}: is a directory", path.string()));
  if (!S_ISREG(st.st_mode))
    throw Error(
        fmt::format("{}: not a regular file (a device, FIFO or socket); fusedep reads "
                    "only regular files",
                    path.string()));
  const auto size = static_cast<std::uint64_t>(st.st_size);
  if (size > max_bytes)
    throw Error(fmt::format("{}: {} bytes, more than the {} bytes fusedep reads from such a file",
                            path.string(), size, max_bytes));
  std::string out;
  out.resize(static_cast<std::size_t>(size));
  std::size_t got = 0;
  for (;;) {
    if (got == out.size()) {  // the file may have grown since fstat: read on, within the cap
      if (out.size() > max_bytes)
        throw Error(fmt::format("{}: more than the {} bytes fusedep reads from such a file",
                                path.string(), max_bytes));
      out.resize(std::min<std::uint64_t>(max_bytes + 1, out.size() + 65536));
    }
    const ssize_t n = ::read(fd, out.data() + got, out.size() - got);
    if (n < 0) {
      if (errno == EINTR) continue;
      throw Error(fmt::format("{}: read error: {}", path.string(), std::strerror(errno)));
    }
    if (n == 0) break;
    got += static_cast<std::size_t>(n);
  }
  out.resize(got);
  return out;
}

namespace {

// The temporary of `path` for process `pid`: NAME.PID.tmp beside it.
fs::path TemporaryName(const fs::path& path, long pid) {
  fs::path tmp = path;
  tmp += fmt::format(".{}.tmp", pid);
  return tmp;
}

// The process id of a temporary of `path` (NAME.PID.tmp), or -1 when `name` is not one.
long TemporaryPid(const std::string& name, const std::string& output) {
  const std::string prefix = output + ".", suffix = ".tmp";
  if (name.size() <= prefix.size() + suffix.size() || name.compare(0, prefix.size(), prefix) != 0 ||
      name.compare(name.size() - suffix.size(), suffix.size(), suffix) != 0)
    return -1;
  const std::string digits = name.substr(prefix.size(), name.size() - prefix.size() - 4);
  if (digits.size() > 10 || digits.find_first_not_of("0123456789") != std::string::npos) return -1;
  return std::stol(digits);
}

}  // namespace

void RemoveStaleTemporaries(const fs::path& path) {
  const fs::path dir = path.parent_path().empty() ? fs::path(".") : path.parent_path();
  const std::string output = path.filename().string();
  std::error_code ec;
  for (fs::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec)) {
    const long pid = TemporaryPid(it->path().filename().string(), output);
    if (pid <= 0 || pid == static_cast<long>(::getpid())) continue;
    if (::kill(static_cast<pid_t>(pid), 0) == 0 || errno != ESRCH) continue;  // alive (or unknown)
    struct stat st {};
    if (::lstat(it->path().c_str(), &st) == 0 && S_ISREG(st.st_mode) && st.st_uid == ::geteuid())
      ::unlink(it->path().c_str());
  }
}

namespace {

// A temporary file created for one output: its name, the descriptor it was created with, and the
// path through which the writer opens it. On Linux that path is /proc/self/fd/N, which opens the
// file that was created whatever its name has become, so a link put in its place meanwhile is
// never followed.
struct Temporary {
  fs::path name;
  int fd = -1;
  fs::path handle;
};

bool ProcFdWorks() {
  static const bool works = ::access("/proc/self/fd", X_OK) == 0;
  return works;
}

// Creates `tmp` exclusively (O_EXCL | O_NOFOLLOW: never an existing file, never through a link).
// The name is this process's own, so whatever is there already is a leftover of an earlier
// process with this id, an earlier write of the same output by this one, or someone else's: it is
// removed (unlink does not follow links) and the name created afresh, once.
Temporary CreateTemporary(const fs::path& tmp, const fs::path& path) {
  constexpr int kFlags = O_WRONLY | O_CREAT | O_EXCL | O_NOFOLLOW | O_CLOEXEC;
  int fd = ::open(tmp.c_str(), kFlags, 0666);
  if (fd < 0 && errno == EEXIST) {
    ::unlink(tmp.c_str());
    fd = ::open(tmp.c_str(), kFlags, 0666);
  }
  if (fd < 0)
    throw Error(fmt::format("{}: cannot create its temporary file {}: {}", path.string(),
                            tmp.filename().string(), std::strerror(errno)));
  Temporary t{tmp, fd, tmp};
  if (ProcFdWorks()) t.handle = fmt::format("/proc/self/fd/{}", fd);
  return t;
}

// The file's identity (device and inode) from its descriptor.
FileIdentity IdentityOf(int fd) {
  struct stat st {};
  if (::fstat(fd, &st) != 0) return {};
  return {static_cast<std::uint64_t>(st.st_dev), static_cast<std::uint64_t>(st.st_ino)};
}

}  // namespace

void CheckTemporaryIsOurs(const fs::path& tmp, const FileIdentity& id, const fs::path& path) {
  struct stat st {};
  if (::lstat(tmp.c_str(), &st) != 0 || !S_ISREG(st.st_mode) ||
      static_cast<std::uint64_t>(st.st_dev) != id.device ||
      static_cast<std::uint64_t>(st.st_ino) != id.inode)
    throw Error(fmt::format(
        "{}: its temporary file {} was removed or replaced while fusedep wrote it; not written",
        path.string(), tmp.filename().string()));
}

void WriteAtomically(const fs::path& path, const std::function<void(const fs::path& tmp)>& write,
                     RenameWhen when) {
  fs::path dir = path.parent_path();
  if (!dir.empty()) {
    std::error_code ec;
    fs::create_directories(dir, ec);
    if (ec) throw Error(fmt::format("{}: cannot create directory: {}", dir.string(), ec.message()));
  }
  RemoveStaleTemporaries(path);
  const fs::path tmp = TemporaryName(path, ::getpid());
  const int slot = RegisterTemporary(tmp);
  FileIdentity id;
  try {
    Temporary t = CreateTemporary(tmp, path);
    struct Closer {
      int& fd;
      ~Closer() {
        if (fd >= 0) ::close(fd);
      }
    } closer{t.fd};
    id = IdentityOf(t.fd);
    write(t.handle);
  } catch (...) {
    RemoveQuietly(tmp);
    ReleaseTemporary(slot);
    throw;
  }
  OutputTransaction* transaction = g_transaction.load();
  if (transaction && when == RenameWhen::kWithTransaction) {
    transaction->Add(tmp, path, slot, id);
    return;
  }
  try {
    CheckTemporaryIsOurs(tmp, id, path);
  } catch (...) {
    ReleaseTemporary(slot);
    throw;
  }
  std::error_code ec;
  fs::rename(tmp, path, ec);
  if (ec) RemoveQuietly(tmp);
  ReleaseTemporary(slot);
  if (ec) throw Error(fmt::format("{}: cannot write: {}", path.string(), ec.message()));
}

void CheckOutputFolder(const fs::path& dir) {
  std::error_code ec;
  if (dir.empty() || fs::is_directory(dir, ec)) return;
  if (fs::exists(fs::symlink_status(dir, ec)))
    throw Error(
        fmt::format("{}: exists and is not a folder; name a folder for the outputs", dir.string()));
}

void CreateOutputFolder(const fs::path& dir) {
  std::error_code ec;
  if (fs::is_directory(dir, ec)) return;
  CheckOutputFolder(dir);
  ec.clear();
  fs::create_directories(dir, ec);
  if (ec || !fs::is_directory(dir))
    throw Error(fmt::format("{}: cannot create the output folder: {}", dir.string(),
                            ec ? ec.message() : std::string("not a folder")));
}

fs::path ResolveNamedFile(const fs::path& naming_file, const std::string& named,
                          const std::string& what) {
  const fs::path folder =
      naming_file.parent_path().empty() ? fs::path(".") : naming_file.parent_path();
  const fs::path rel(named);
  bool inside = !named.empty() && rel.is_relative() && !rel.has_root_name();
  for (const fs::path& part : rel)
    if (part == "..") inside = false;
  std::error_code ec;
  if (inside) {  // no link may lead out of the folder either
    const fs::path base = fs::weakly_canonical(folder, ec);
    const fs::path full = ec ? fs::path() : fs::weakly_canonical(folder / rel, ec);
    const auto mismatch = std::mismatch(base.begin(), base.end(), full.begin(), full.end());
    inside = !ec && mismatch.first == base.end();
  }
  if (!inside)
    throw Error(fmt::format(
        "{}: {} '{}' is not a file inside the folder of {} ({}): a file named in another file "
        "must lie in that file's folder, without '..', an absolute path or a link leading out",
        Printable(naming_file.string(), kMessageBytes), what, Printable(named, kMessageBytes),
        Printable(naming_file.filename().string()), Printable(folder.string(), kMessageBytes)));
  return folder / rel;
}

namespace {

// Opens `tmp` for writing; the errors name `path`, the file the user asked for.
std::ofstream OpenForWriting(const fs::path& tmp, const fs::path& path) {
  std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
  if (!out)
    throw Error(
        fmt::format("{}: cannot open for writing: {}", path.string(), std::strerror(errno)));
  return out;
}

void CheckWritten(std::ofstream& out, const fs::path& path) {
  if (!out) throw Error(fmt::format("{}: write failed (disk full?)", path.string()));
}

}  // namespace

void WriteFileAtomically(const fs::path& path, std::string_view content, RenameWhen when) {
  WriteAtomically(
      path,
      [&](const fs::path& tmp) {
        std::ofstream out = OpenForWriting(tmp, path);
        out.write(content.data(), static_cast<std::streamsize>(content.size()));
        out.close();
        CheckWritten(out, path);
      },
      when);
}

void WriteTextAtomically(const fs::path& path,
                         const std::function<void(const TextSink& sink)>& produce) {
  WriteAtomically(path, [&](const fs::path& tmp) {
    std::ofstream out = OpenForWriting(tmp, path);
    produce([&](std::string_view piece) {
      out.write(piece.data(), static_cast<std::streamsize>(piece.size()));
      CheckWritten(out, path);
    });
    out.close();
    CheckWritten(out, path);
  });
}

OutputTransaction::OutputTransaction() {
  OutputTransaction* expected = nullptr;
  if (!g_transaction.compare_exchange_strong(expected, this))
    throw Error("internal: an output transaction is already open");
}

OutputTransaction::~OutputTransaction() {
  Discard();
  OutputTransaction* self = this;
  g_transaction.compare_exchange_strong(self, nullptr);
}

void OutputTransaction::Add(const fs::path& tmp, const fs::path& path, int slot,
                            const FileIdentity& id) {
  const std::lock_guard<std::mutex> lock(mutex_);
  for (Pending& p : pending_)
    if (p.tmp == tmp) {  // the same output written again: its temporary was made afresh
      ReleaseTemporary(slot);
      p.id = id;
      return;
    }
  pending_.push_back({tmp, path, slot, id});
}

void OutputTransaction::Commit() {
  const std::lock_guard<std::mutex> lock(mutex_);
  for (std::size_t i = 0; i < pending_.size(); ++i) {
    std::error_code ec;
    std::string problem;
    try {
      CheckTemporaryIsOurs(pending_[i].tmp, pending_[i].id, pending_[i].path);
      fs::rename(pending_[i].tmp, pending_[i].path, ec);
      if (ec)
        problem = fmt::format("{}: cannot write: {}", pending_[i].path.string(), ec.message());
    } catch (const Error& e) {
      problem = e.what();
    }
    if (!problem.empty()) {
      pending_.erase(pending_.begin(), pending_.begin() + static_cast<std::ptrdiff_t>(i));
      throw Error(problem);
    }
    ReleaseTemporary(pending_[i].slot);
  }
  pending_.clear();
}

void OutputTransaction::Discard() {
  const std::lock_guard<std::mutex> lock(mutex_);
  for (const Pending& p : pending_) {
    RemoveQuietly(p.tmp);
    ReleaseTemporary(p.slot);
  }
  pending_.clear();
}

void RemoveTemporariesOnSignals() {
  struct sigaction sa {};
  sa.sa_handler = RemoveTemporariesAndDie;
  sigemptyset(&sa.sa_mask);
  sa.sa_flags = SA_RESETHAND;
  sigaction(SIGINT, &sa, nullptr);
  sigaction(SIGTERM, &sa, nullptr);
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
