// AtomicFile: the final name appears only with the whole content; failures name the file.
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <iterator>

#include "dsmloop/util/atomic_file.h"
#include "dsmloop/util/error.h"

namespace {
namespace fs = std::filesystem;

class AtomicFileTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("dsmloop_atomic_" + std::to_string(::getpid()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  static std::string read(const fs::path& p) {
    std::ifstream f(p, std::ios::binary);
    return {std::istreambuf_iterator<char>(f), std::istreambuf_iterator<char>()};
  }
  fs::path dir_;
};

TEST_F(AtomicFileTest, TheFinalNameAppearsOnlyOnCommit) {
  const fs::path p = dir_ / "out.txt";
  std::ofstream(p) << "old";
  {
    dsmloop::AtomicFile f(p.string());
    f.stream() << "new content";
    EXPECT_EQ(read(p), "old");  // not replaced while being written
    EXPECT_TRUE(fs::exists(p.string() + ".partial"));
    f.commit();
  }
  EXPECT_EQ(read(p), "new content");
  EXPECT_FALSE(fs::exists(p.string() + ".partial"));
}

TEST_F(AtomicFileTest, AnAbandonedWriteLeavesTheOldFileAndNoTemporary) {
  const fs::path p = dir_ / "out.txt";
  std::ofstream(p) << "old";
  try {
    dsmloop::AtomicFile f(p.string());
    f.stream() << "half";
    throw std::runtime_error("failure on the way");
  } catch (const std::runtime_error&) {
  }
  EXPECT_EQ(read(p), "old");
  EXPECT_FALSE(fs::exists(p.string() + ".partial"));
}

TEST_F(AtomicFileTest, AFolderThatDoesNotExistNamesTheFile) {
  const std::string p = (dir_ / "missing" / "out.txt").string();
  try {
    dsmloop::writeFileAtomic(p, "x");
    FAIL() << "no error";
  } catch (const dsmloop::InputError& e) {
    EXPECT_EQ(std::string(e.what()), p + ": cannot write: No such file or directory");
  }
}

}  // namespace
