// Suite files: parsing, variables, and the errors (each naming the file).
#include "dsmloop/bench/suite.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>

#include "dsmloop/util/error.h"

namespace dsmloop::bench {
namespace {
namespace fs = std::filesystem;

class SuiteFile : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("dsmloop_suite_test_" + std::to_string(::getpid()));
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  std::string write(const std::string& name, const std::string& text) {
    const fs::path p = dir_ / name;
    std::ofstream(p) << text;
    return p.string();
  }
  SuiteVariables vars() const {
    SuiteVariables v;
    v.shared = "/data/shared";
    return v;
  }
  /// The message of the InputError that loading the file throws ("" when none).
  std::string errorOf(const std::string& file) {
    try {
      loadSuite(file, vars());
    } catch (const InputError& e) {
      return e.what();
    }
    return "";
  }
  fs::path dir_;
};

TEST_F(SuiteFile, ParsesSequencesPathsAndSynthBlocks) {
  const std::string f = write("s.yaml", R"(name: demo
description: two sequences
root: /data/root
cameras: [left, right]
sequences:
  - name: A
  - name: "00"
    path: sub/${root}x
    groundtruth: ${shared}/gt.txt
    synth:
      scene: {name: hall}
      trajectory: {name: "${shared}/reference/A.txt"}
      frames: 0
)");
  const Suite s = loadSuite(f, vars());
  EXPECT_EQ(s.name, "demo");
  EXPECT_EQ(s.root, "/data/root");
  EXPECT_EQ(s.cameras, (std::vector<std::string>{"left", "right"}));
  ASSERT_EQ(s.sequences.size(), 2u);
  EXPECT_EQ(s.sequences[0].path, "/data/root/A");  // the default path is the name
  EXPECT_TRUE(s.sequences[0].synth_yaml.empty());
  EXPECT_TRUE(s.sequences[0].groundtruth.empty());
  EXPECT_EQ(s.sequences[1].name, "00");
  EXPECT_EQ(s.sequences[1].path, "/data/root/sub/data/rootx");
  EXPECT_EQ(s.sequences[1].groundtruth, "/data/shared/gt.txt");
  EXPECT_NE(s.sequences[1].synth_yaml.find("/data/shared/reference/A.txt"), std::string::npos) << s.sequences[1].synth_yaml;
  EXPECT_NE(s.sequences[1].synth_yaml.find("frames: 0"), std::string::npos) << s.sequences[1].synth_yaml;

  SuiteVariables v = vars();
  v.root_override = "/elsewhere";
  EXPECT_EQ(loadSuite(f, v).sequences[0].path, "/elsewhere/A");
  EXPECT_EQ(selectSequences(s, {"00"}).size(), 1u);
  EXPECT_THROW(selectSequences(s, {"B"}), InputError);
}

TEST_F(SuiteFile, ErrorsNameTheFile) {
  const std::string missing = write("missing.yaml", "name: x\nroot: r\n");
  EXPECT_NE(errorOf(missing).find(missing + ": no 'sequences' list"), std::string::npos) << errorOf(missing);
  const std::string empty = write("empty.yaml", "name: x\nsequences: []\n");
  EXPECT_NE(errorOf(empty).find(empty + ": 'sequences' is empty"), std::string::npos) << errorOf(empty);
  const std::string unknown = write("unknown.yaml", "name: x\nsequence: [{name: a}]\n");
  EXPECT_NE(errorOf(unknown).find(unknown + ": unknown key 'sequence'"), std::string::npos) << errorOf(unknown);
  const std::string unknown_seq = write("unknown_seq.yaml", "sequences: [{name: a, gt: x}]\n");
  EXPECT_NE(errorOf(unknown_seq).find(unknown_seq + ": unknown key 'sequences[0].gt'"), std::string::npos) << errorOf(unknown_seq);
  const std::string no_name = write("no_name.yaml", "sequences: [{path: a}]\n");
  EXPECT_NE(errorOf(no_name).find("sequences[0].name' is missing"), std::string::npos) << errorOf(no_name);
  const std::string twice = write("twice.yaml", "sequences: [{name: a}, {name: a}]\n");
  EXPECT_NE(errorOf(twice).find("listed twice"), std::string::npos);
  const std::string camera = write("camera.yaml", "cameras: [middle]\nsequences: [{name: a}]\n");
  EXPECT_NE(errorOf(camera).find(camera + ": camera 'middle'"), std::string::npos) << errorOf(camera);
  const std::string var = write("var.yaml", "root: ${DSMLOOP_TEST_SURELY_UNSET}\nsequences: [{name: a}]\n");
  EXPECT_NE(errorOf(var).find("${DSMLOOP_TEST_SURELY_UNSET} is not set"), std::string::npos) << errorOf(var);
  const std::string bad_yaml = write("bad.yaml", "sequences: [\n");
  EXPECT_NE(errorOf(bad_yaml).find(bad_yaml + ": invalid YAML"), std::string::npos) << errorOf(bad_yaml);
}

TEST(SuiteVariablesTest, Expansion) {
  const std::map<std::string, std::string> v = {{"root", "/r"}};
  EXPECT_EQ(expandVariables("${root}/a", v, "x"), "/r/a");
  EXPECT_EQ(expandVariables("${DSMLOOP_TEST_SURELY_UNSET:-data/euroc}", v, "x"), "data/euroc");
  ::setenv("DSMLOOP_TEST_SET_VAR", "/e", 1);
  EXPECT_EQ(expandVariables("${DSMLOOP_TEST_SET_VAR:-no}/b", v, "x"), "/e/b");
  EXPECT_THROW(expandVariables("${root", v, "x"), InputError);
}

TEST(ShippedSuites, AllLoad) {
  // The four suites parse (their synth blocks are checked by `dsmloop synth` when rendering).
  SuiteVariables v = defaultSuiteVariables(DSMLOOP_SOURCE_DIR);
  for (const char* name : {"euroc", "euroc-synth", "kitti00-street", "shared"}) {
    const Suite s = loadSuite(findSuiteFile(name, DSMLOOP_SOURCE_DIR), v);
    EXPECT_FALSE(s.sequences.empty()) << name;
  }
  const Suite e = loadSuite(findSuiteFile("euroc-synth", DSMLOOP_SOURCE_DIR), v);
  EXPECT_EQ(e.sequences.size(), 11u);
  EXPECT_EQ(e.cameras.size(), 2u);
  for (const SuiteSequence& q : e.sequences) EXPECT_NE(q.synth_yaml.find("hall"), std::string::npos) << q.name;
  EXPECT_EQ(loadSuite(findSuiteFile("kitti00-street", DSMLOOP_SOURCE_DIR), v).sequences[0].name, "00");
  EXPECT_THROW(findSuiteFile("no-such-suite", DSMLOOP_SOURCE_DIR), InputError);
}

}  // namespace
}  // namespace dsmloop::bench
