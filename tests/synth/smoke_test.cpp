#include <gtest/gtest.h>

#include <opencv2/imgcodecs.hpp>

#include "dsmloop/synth/synth.h"

using namespace dsmloop;
using namespace dsmloop::synth;

TEST(SynthSmoke, RendersRoomFrame) {
  SynthOptions o;
  o.frames = 10;
  Synthesizer s(o);
  RenderedFrame f = s.renderFrame(0);
  ASSERT_EQ(f.image.cols, 752);
  if (const char* dir = std::getenv("SYNTH_DUMP")) {
    for (size_t k : {0, 5}) cv::imwrite(std::string(dir) + "/room_" + std::to_string(k) + ".png", s.renderFrame(k).image);
  }
}

TEST(SynthSmoke, RendersCorridorFrames) {
  for (const char* scene : {"corridor", "aliasing"}) {
    SynthOptions o;
    o.scene.name = scene;
    o.trajectory.name = "corridor_laps";
    o.frames = 400;
    Synthesizer s(o);
    if (const char* dir = std::getenv("SYNTH_DUMP")) {
      for (size_t k : {0, 150, 300}) cv::imwrite(std::string(dir) + "/" + scene + "_" + std::to_string(k) + ".png", s.renderFrame(k).image);
    }
  }
}
