#pragma once
// Building blocks shared by the built-in scenes (scene.cpp: room and rings; scene_hall.cpp;
// scene_street.cpp): quads of common shapes, texture mappings, the texture set of a scene, posters.
#include <cstdint>
#include <string>
#include <vector>

#include "dsmloop/synth/scene.h"
#include "rng.h"

namespace dsmloop::synth::detail {

/// Large surfaces are split into pieces of at most this size (tighter culling per image tile).
constexpr double kPieceM = 1.5;

/// Texture mapping for a quad of the given edge lengths: metric scale, random offset and a random
/// quarter turn / mirror, so that neighbouring surfaces never show the same part of a texture.
void randomMapping(Quad& q, double texel_m, int tex_size, Rng& rng);
/// Vertical wall from p0 to p1 (x, y) between heights z0 and z1; its normal points to the right
/// of the direction p0 -> p1.
Quad wallQuad(const Eigen::Vector2d& p0, const Eigen::Vector2d& p1, double z0, double z1);
/// Horizontal rectangle [x0, x1] x [y0, y1] at height z, facing up or down.
Quad flatQuad(double x0, double x1, double y0, double y1, double z, bool up);
/// Mapping covering the whole texture once, upright when seen from the front (for posters).
void posterMapping(Quad& q, int tex_size);
/// Poster centred at `c` on a wall with normal n (horizontal), 1 cm in front of it.
Quad posterQuad(const Vec3& c, const Vec3& n, double w, double h, int tex, int tex_size);
/// The quad turned by R about the origin.
Quad rotated(const Quad& q, const Mat3& R);

/// Texture ids of a scene's standard set.
struct SceneTextures {
  std::vector<int> walls, clutter, posters, photos;
  int floor = 0, ceiling = 0, wood = 0, lamp = 0;
};
/// Adds the standard texture set (3 walls, 3 clutter, floor, ceiling, wood, 3 posters, a lamp,
/// and the photographs when installed) to the scene; `photo_aspect` gets each photo's aspect.
SceneTextures makeTextures(Scene& scene, const SceneOptions& o, uint64_t seed, std::vector<double>* photo_aspect);
/// Adds a poster: a photograph when available (60% of the time), else a procedural one.
void addPoster(Scene& scene, const SceneTextures& tx, const std::vector<double>& aspect, Rng& rng,
               const Vec3& c, const Vec3& n, double height, int tex_size);

/// Scenes built around a camera path (camera-to-world poses, z-up world): the path's samples.
void buildHall(Scene& scene, const SceneOptions& o, uint64_t seed, const std::vector<SE3>& path);
void buildStreet(Scene& scene, const SceneOptions& o, uint64_t seed, const std::vector<SE3>& path);

}  // namespace dsmloop::synth::detail
