// Replays the fuzzers' kept corpus (fuzz/corpus/<target>/: inputs that reached new code, and every
// input that once crashed a target) through the same entry points as the libFuzzer binaries.
// A target must return without an exception other than the InputError it handles itself.
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include "fuzz_targets.h"

namespace dsmloop::fuzz {
void PrintTo(const Target& t, std::ostream* os) { *os << t.name; }
}  // namespace dsmloop::fuzz

namespace {

namespace fs = std::filesystem;

std::vector<uint8_t> readBytes(const fs::path& p) {
  std::ifstream f(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(f), std::istreambuf_iterator<char>()};
}

class CorpusReplay : public testing::TestWithParam<dsmloop::fuzz::Target> {};

TEST_P(CorpusReplay, EveryInputEndsCleanly) {
  const dsmloop::fuzz::Target& t = GetParam();
  const fs::path dir = fs::path(DSMLOOP_SOURCE_DIR) / "fuzz" / "corpus" / t.name;
  ASSERT_TRUE(fs::is_directory(dir)) << dir << " is missing";
  std::vector<fs::path> files;
  for (const auto& e : fs::directory_iterator(dir))
    if (e.is_regular_file()) files.push_back(e.path());
  std::sort(files.begin(), files.end());
  EXPECT_FALSE(files.empty()) << "no corpus for " << t.name;
  for (const auto& f : files) {
    const std::vector<uint8_t> bytes = readBytes(f);
    SCOPED_TRACE(f.string());
    EXPECT_NO_THROW(t.fn(bytes.data(), bytes.size()));
  }
  // Degenerate inputs every target must take.
  EXPECT_NO_THROW(t.fn(nullptr, 0));
  const uint8_t zeros[64] = {};
  EXPECT_NO_THROW(t.fn(zeros, sizeof zeros));
}

INSTANTIATE_TEST_SUITE_P(Fuzz, CorpusReplay, testing::ValuesIn(dsmloop::fuzz::targets()),
                         [](const testing::TestParamInfo<dsmloop::fuzz::Target>& i) { return std::string(i.param.name); });

}  // namespace
