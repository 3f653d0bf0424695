#pragma once
#include <filesystem>
#include <string>
#include <unistd.h>

#include "dsmloop/synth/synth.h"

namespace synth_test {

/// Options that build quickly (small textures); everything else at its defaults.
inline dsmloop::synth::SynthOptions fastOptions(const std::string& scene = "room", const std::string& traj = "circle") {
  dsmloop::synth::SynthOptions o;
  o.scene.name = scene;
  o.scene.texture_size = 256;
  o.scene.texel_m = 0.01;
  o.trajectory.name = traj;
  o.frames = 5;
  return o;
}

/// A fresh temporary folder, removed at destruction.
struct TempDir {
  std::filesystem::path path;
  explicit TempDir(const std::string& tag) {
    static int counter = 0;
    path = std::filesystem::temp_directory_path() /
           ("dsmloop_synth_" + tag + "_" + std::to_string(::getpid()) + "_" + std::to_string(counter++));
    std::filesystem::remove_all(path);
    std::filesystem::create_directories(path);
  }
  ~TempDir() {
    std::error_code ec;
    std::filesystem::remove_all(path, ec);
  }
};

}  // namespace synth_test
