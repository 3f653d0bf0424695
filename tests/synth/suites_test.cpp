// The shipped benchmark suites (bench/suites/*.yaml) describe sequences this renderer can make:
// every `synth:` block is a valid set of synth options.
#include <gtest/gtest.h>

#include <filesystem>

#include "dsmloop/synth/synth.h"
#include "dsmloop/util/options_io.h"

using namespace dsmloop;
namespace fs = std::filesystem;

namespace {
/// The block with ${shared} replaced (as the bench harness expands it) in every string.
nlohmann::json expandShared(nlohmann::json j, const std::string& shared) {
  if (j.is_string()) {
    std::string s = j.get<std::string>();
    for (size_t p; (p = s.find("${shared}")) != std::string::npos;) s.replace(p, 9, shared);
    return s;
  }
  if (j.is_object() || j.is_array())
    for (auto& v : j) v = expandShared(v, shared);
  return j;
}
}  // namespace

TEST(SynthSuites, EverySynthBlockOfTheShippedSuitesIsValid) {
  const fs::path dir = fs::path(DSMLOOP_SOURCE_DIR) / "bench" / "suites";
  int blocks = 0;
  for (const char* name : {"euroc-synth", "kitti00-street"}) {
    const nlohmann::json suite = loadYamlFile((dir / (std::string(name) + ".yaml")).string());
    for (const auto& seq : suite.at("sequences")) {
      ASSERT_TRUE(seq.contains("synth")) << name;
      synth::SynthOptions o;
      EXPECT_NO_THROW({
        optionsFromJson(expandShared(seq.at("synth"), DSMLOOP_SHARED_DATA), o);
        o.check();
      }) << name << " " << seq.at("name");
      // The suites are the full-length, stereo, realistic sequences of the protocol.
      EXPECT_EQ(o.frames, 0) << name;
      EXPECT_TRUE(o.stereo.enabled) << name;
      EXPECT_TRUE(o.realism.auto_exposure) << name;
      EXPECT_TRUE(synth::sceneNeedsPath(o.scene.name)) << name;
      ++blocks;
    }
  }
  EXPECT_EQ(blocks, 12);  // 11 EuRoC flights + KITTI 00
}
