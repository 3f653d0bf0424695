#pragma once
// The room rendered from two poses a loop would relate (0.64 m apart, 7 degrees of yaw) with an
// ideal pinhole camera and 1 grey level of noise: the shared scene of the loop verification and
// direct refinement tests.
#include <memory>

#include "dsmloop/geometry/sim3.h"
#include "dsmloop/synth/motion.h"
#include "dsmloop/synth/renderer.h"
#include "dsmloop/synth/scene.h"

namespace dsmloop::test {

struct LoopTestScene {
  synth::Scene scene;
  std::unique_ptr<synth::SynthCamera> cam;
  PinholeCamera pinhole;
  SE3 T_world_query, T_world_match;
  synth::RenderedFrame query_frame, match_frame;

  /// `match_exposure`: the match view's exposure (the query's is 1).
  explicit LoopTestScene(double match_exposure = 1.0) {
    synth::SceneOptions so;
    so.name = "room";
    so.texture_size = 512;
    so.use_photos = false;
    scene = synth::buildScene(so, 7);
    synth::SynthCameraOptions co;
    co.distortion.clear();
    cam = std::make_unique<synth::SynthCamera>(co);
    pinhole = cam->pinhole();
    const synth::Renderer r(scene, *cam);
    T_world_query = synth::poseFromYawPitchRoll(Vec3(-0.5, 0.3, 1.3), -0.04, -0.05, 0.0);
    T_world_match = synth::poseFromYawPitchRoll(Vec3(-0.3, -0.3, 1.4), 0.08, 0.0, 0.05);
    synth::RealismOptions real;
    real.noise_sigma = 1.0;
    query_frame = r.render(T_world_query, real, 1.0, 11);
    match_frame = r.render(T_world_match, real, match_exposure, 12);
  }
  /// x_match = S * x_query with the query map in units of metres / s_true.
  Sim3 truth(double s_true) const {
    const SE3 T_mq = T_world_match.inverse() * T_world_query;
    return Sim3(T_mq.quat(), T_mq.translation(), s_true);
  }
};

}  // namespace dsmloop::test
