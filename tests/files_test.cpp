// Tests of util/files: bounded reads that refuse what is not a regular file, and output
// transactions that rename every output only when all were written.
#include "util/files.h"

#include <gtest/gtest.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <csignal>
#include <fstream>
#include <functional>

#include "support/temp_dir.h"
#include "util/error.h"

namespace fusedep {
namespace {

namespace fs = std::filesystem;
using testing::TempDir;

std::string ErrorOf(const std::function<void()>& f) {
  try {
    f();
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

std::vector<std::string> Listing(const fs::path& dir) {
  std::vector<std::string> names;
  for (const auto& e : fs::directory_iterator(dir)) names.push_back(e.path().filename().string());
  std::sort(names.begin(), names.end());
  return names;
}

TEST(Files, ReadFileReadsRegularFilesAndFollowsLinks) {
  TempDir dir;
  std::ofstream(dir / "a.txt") << "hello";
  EXPECT_EQ(ReadFile(dir / "a.txt"), "hello");
  fs::create_symlink(dir / "a.txt", dir / "link.txt");
  EXPECT_EQ(ReadFile(dir / "link.txt"), "hello");
  EXPECT_EQ(ReadFile(dir / "a.txt", 5), "hello");  // the cap is inclusive
}

TEST(Files, ReadFileRefusesDevicesFifosFoldersAndFilesOverItsCap) {
  TempDir dir;
  std::ofstream(dir / "six.txt") << "123456";
  const std::string big = ErrorOf([&] { ReadFile(dir / "six.txt", 5); });
  EXPECT_NE(big.find("6 bytes, more than the 5"), std::string::npos) << big;
  // /dev/zero never ends: it must be refused, not read until memory runs out.
  EXPECT_NE(ErrorOf([] { ReadFile("/dev/zero"); }).find("not a regular file"), std::string::npos);
  // A FIFO without a writer must not block the reader.
  ASSERT_EQ(::mkfifo((dir / "fifo").c_str(), 0600), 0);
  EXPECT_NE(ErrorOf([&] { ReadFile(dir / "fifo"); }).find("not a regular file"), std::string::npos);
  fs::create_symlink("/dev/zero", dir / "zero-link");
  EXPECT_NE(ErrorOf([&] { ReadFile(dir / "zero-link"); }).find("not a regular file"),
            std::string::npos);
  EXPECT_NE(ErrorOf([&] { ReadFile(dir.path()); }).find("is a directory"), std::string::npos);
  EXPECT_NE(ErrorOf([&] { ReadFile(dir / "absent"); }).find("no such file"), std::string::npos);
}

TEST(Files, TransactionRenamesEveryOutputOnlyOnCommit) {
  TempDir dir;
  {
    OutputTransaction outputs;
    WriteFileAtomically(dir / "a.txt", "a");
    WriteFileAtomically(dir / "sub" / "b.txt", "b");
    WriteFileAtomically(dir / "a.txt", "a again");  // the later content wins
    EXPECT_FALSE(fs::exists(dir / "a.txt"));
    EXPECT_FALSE(fs::exists(dir / "sub" / "b.txt"));
    outputs.Commit();
  }
  EXPECT_EQ(ReadFile(dir / "a.txt"), "a again");
  EXPECT_EQ(ReadFile(dir / "sub" / "b.txt"), "b");
  EXPECT_EQ(Listing(dir.path()), (std::vector<std::string>{"a.txt", "sub"}));
}

TEST(Files, TransactionWithoutCommitLeavesNothingAndKeepsOldFiles) {
  TempDir dir;
  WriteFileAtomically(dir / "old.txt", "old");
  try {
    OutputTransaction outputs;
    WriteFileAtomically(dir / "old.txt", "new");
    WriteFileAtomically(dir / "other.txt", "other");
    WriteAtomically(dir / "failing.txt", [](const fs::path& tmp) {
      std::ofstream(tmp) << "half";
      throw Error("write failed");
    });
    outputs.Commit();
    ADD_FAILURE() << "no error";
  } catch (const Error&) {
  }
  EXPECT_EQ(ReadFile(dir / "old.txt"), "old");
  EXPECT_EQ(Listing(dir.path()), (std::vector<std::string>{"old.txt"}));
  // Outside a transaction, and for kNow inside one, a write is renamed at once.
  OutputTransaction outputs;
  WriteFileAtomically(dir / "cache.bin", "c", RenameWhen::kNow);
  EXPECT_EQ(ReadFile(dir / "cache.bin"), "c");
}

// A write that fails for lack of space (here the file-size limit, which root cannot ignore as it
// ignores permissions) is an Error naming the file, and leaves no temporary behind.
TEST(Files, FailedWriteIsAnErrorAndLeavesNoTemporary) {
  TempDir dir;
  const pid_t child = ::fork();
  ASSERT_GE(child, 0);
  if (child == 0) {
    ::signal(SIGXFSZ, SIG_IGN);
    struct rlimit limit {
      4096, 4096
    };
    ::setrlimit(RLIMIT_FSIZE, &limit);
    int code = 0;
    try {
      WriteFileAtomically(dir / "big.bin", std::string(100000, 'x'));
      code = 10;
    } catch (const Error& e) {
      code = std::string(e.what()).find("big.bin") != std::string::npos ? 0 : 11;
    }
    ::_exit(code);
  }
  int status = 0;
  ASSERT_EQ(::waitpid(child, &status, 0), child);
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 0) << "10: no error; 11: the error does not name the file";
  EXPECT_TRUE(Listing(dir.path()).empty());
}

// The temporary of an output for this process, NAME.PID.tmp.
fs::path OurTemporary(const fs::path& path) {
  fs::path tmp = path;
  tmp += "." + std::to_string(::getpid()) + ".tmp";
  return tmp;
}

// A link put at the temporary's name before the write (anyone who can write to the folder can
// guess NAME.PID.tmp) was followed: the file it named was overwritten, and the output itself
// became the link.
TEST(Files, TemporariesAreCreatedWithoutFollowingALink) {
  TempDir dir;
  const fs::path victim = dir / "victim.txt";
  std::ofstream(victim) << "precious";
  fs::create_directories(dir / "out");
  const fs::path out = dir / "out" / "metrics.json";
  fs::create_symlink(victim, OurTemporary(out));
  WriteFileAtomically(out, "{}");
  EXPECT_EQ(ReadFile(victim), "precious");
  EXPECT_FALSE(fs::is_symlink(fs::symlink_status(out)));
  EXPECT_EQ(ReadFile(out), "{}");
  EXPECT_EQ(Listing(dir / "out"), (std::vector<std::string>{"metrics.json"}));
}

// A link put in the temporary's place while it is written is not written through, and the
// output is not renamed from it: the write is an error and nothing outside changes.
TEST(Files, ATemporaryReplacedWhileWrittenIsAnError) {
  TempDir dir;
  const fs::path victim = dir / "victim.txt";
  std::ofstream(victim) << "precious";
  const fs::path out = dir / "metrics.json";
  const std::string e = ErrorOf([&] {
    WriteAtomically(out, [&](const fs::path& tmp) {
      fs::remove(OurTemporary(out));
      fs::create_symlink(victim, OurTemporary(out));
      std::ofstream(tmp) << "written";
    });
  });
  EXPECT_NE(e.find("replaced while fusedep wrote it"), std::string::npos) << e;
  EXPECT_EQ(ReadFile(victim), "precious");
  EXPECT_FALSE(fs::exists(fs::symlink_status(out)));
  // Inside a transaction the check is at the commit.
  OutputTransaction outputs;
  WriteAtomically(out, [&](const fs::path& tmp) { std::ofstream(tmp) << "written"; });
  fs::remove(OurTemporary(out));
  fs::create_symlink(victim, OurTemporary(out));
  EXPECT_NE(ErrorOf([&] { outputs.Commit(); }).find("replaced"), std::string::npos);
  EXPECT_EQ(ReadFile(victim), "precious");
  EXPECT_FALSE(fs::exists(fs::symlink_status(out)));
}

// SIGKILL leaves NAME.PID.tmp behind; the next write of NAME removes those of processes that no
// longer exist (and no other file).
TEST(Files, TemporariesOfDeadProcessesAreRemoved) {
  TempDir dir;
  const pid_t child = ::fork();
  ASSERT_GE(child, 0);
  if (child == 0) ::_exit(0);
  ASSERT_EQ(::waitpid(child, nullptr, 0), child);  // its id now names no process
  const fs::path out = dir / "painted.gcode";
  const std::string dead = "painted.gcode." + std::to_string(child) + ".tmp";
  std::ofstream(dir / dead) << "27 MB of G-code";
  std::ofstream(dir / "painted.gcode.1.tmp") << "init's: a live process";
  std::ofstream(dir / ("other.gcode." + std::to_string(child) + ".tmp")) << "another output's";
  std::ofstream(dir / "painted.gcode.x.tmp") << "not a process id";
  WriteFileAtomically(out, "G1 X1\n");
  EXPECT_EQ(
      Listing(dir.path()),
      (std::vector<std::string>{"other.gcode." + std::to_string(child) + ".tmp", "painted.gcode",
                                "painted.gcode.1.tmp", "painted.gcode.x.tmp"}));
}

// An output folder that is a file was a filesystem_error (exit status 2); a file named in a file
// must lie in that file's folder.
TEST(Files, OutputFoldersAndNamedFilesAreCheckedWithPlainErrors) {
  TempDir dir;
  std::ofstream(dir / "file") << "x";
  EXPECT_NE(ErrorOf([&] { CreateOutputFolder(dir / "file"); }).find("is not a folder"),
            std::string::npos);
  EXPECT_NE(ErrorOf([&] { CreateOutputFolder(dir / "file" / "sub"); }).find("cannot create"),
            std::string::npos);
  CreateOutputFolder(dir / "a" / "b");
  EXPECT_TRUE(fs::is_directory(dir / "a" / "b"));
  const fs::path obj = dir / "m.obj";
  EXPECT_EQ(ResolveNamedFile(obj, "lib.mtl", "mtllib"), dir / "lib.mtl");
  EXPECT_EQ(ResolveNamedFile(obj, "tex/a.png", "map_Kd"), dir / "tex" / "a.png");
  for (const char* bad : {"/etc/shadow", "../x.mtl", "a/../../x", ""})
    EXPECT_NE(ErrorOf([&] { ResolveNamedFile(obj, bad, "mtllib"); }).find("inside the folder"),
              std::string::npos)
        << bad;
  fs::create_symlink("/dev", dir / "dev");  // a link inside the folder leading out of it
  EXPECT_NE(ErrorOf([&] { ResolveNamedFile(obj, "dev/zero", "mtllib"); }).find("inside"),
            std::string::npos);
}

}  // namespace
}  // namespace fusedep
