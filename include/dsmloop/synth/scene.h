#pragma once
// Scenes of the synthetic renderer: textured one-sided parallelograms ("quads": walls, floors,
// box faces, posters) lit by point lights whose (view-independent, Lambertian) shading is baked
// into a per-quad light map. Ray casting against quads is exact; textures are mip-mapped.
#include <cmath>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "dsmloop/geometry/se3.h"

namespace dsmloop::synth {

/// A square, power-of-two, wrap-around grey texture (albedo in [0, 1]) with its mip pyramid.
class Texture {
 public:
  Texture() = default;
  Texture(const Texture& o) : levels_(o.levels_), padded_(o.padded_) { relink(); }
  Texture(Texture&& o) noexcept : levels_(std::move(o.levels_)), padded_(std::move(o.padded_)) { relink(); }
  Texture& operator=(const Texture& o) {
    levels_ = o.levels_;
    padded_ = o.padded_;
    relink();
    return *this;
  }
  Texture& operator=(Texture&& o) noexcept {
    levels_ = std::move(o.levels_);
    padded_ = std::move(o.padded_);
    relink();
    return *this;
  }
  /// From a CV_32F (values in [0, 1]) or CV_8U image; resized to `size` x `size` (power of two).
  static Texture fromImage(const cv::Mat& image, int size);
  int size() const { return levels_.empty() ? 0 : levels_[0].cols; }
  int levels() const { return static_cast<int>(levels_.size()); }
  /// Level i as an image (CV_32F).
  const cv::Mat& level(int i) const { return levels_[static_cast<size_t>(i)]; }
  /// Trilinear sample at (u, v) in level-0 texel units (texel i covers [i, i+1)); `lod` = log2 of
  /// the footprint in level-0 texels (clamped to the pyramid).
  float sample(float u, float v, float lod) const {
    const int top = static_cast<int>(levels_.size()) - 1;
    if (lod <= 0.f) return sampleLevel(u, v, 0);
    if (lod >= static_cast<float>(top)) return sampleLevel(u, v, top);
    const int l0 = static_cast<int>(lod);
    const float f = lod - static_cast<float>(l0);
    const float a = sampleLevel(u, v, l0);
    return a + f * (sampleLevel(u, v, l0 + 1) - a);
  }
  /// Bilinear sample of one level (wrap-around).
  float sampleLevel(float u, float v, int level) const {
    const Level& L = info_[static_cast<size_t>(level)];
    const float x = u * L.scale - 0.5f, y = v * L.scale - 0.5f;
    const int xi = floorToInt(x), yi = floorToInt(y);
    const float ax = x - static_cast<float>(xi), ay = y - static_cast<float>(yi);
    const unsigned x0 = static_cast<unsigned>(xi) & L.mask, y0 = static_cast<unsigned>(yi) & L.mask;
    // Padded rows and an extra row: the right and lower neighbours need no wrapping.
    const float* r0 = L.data + static_cast<size_t>(y0) * L.stride + x0;
    const float* r1 = r0 + L.stride;
    const float a = r0[0] + ax * (r0[1] - r0[0]);
    const float b = r1[0] + ax * (r1[1] - r1[0]);
    return a + ay * (b - a);
  }
  static int floorToInt(float x) {
    const int i = static_cast<int>(x);
    return i - (x < static_cast<float>(i) ? 1 : 0);
  }

 private:
  /// Each level is also stored with one extra (wrapped) column and row, so that bilinear
  /// lookups need no wrapping of the right and lower neighbours.
  struct Level {
    const float* data = nullptr;
    unsigned mask = 0;    // size - 1
    size_t stride = 0;    // size + 1
    float scale = 1.f;    // 2^-level
  };
  void buildPadded();
  void relink();  // info_ from levels_ / padded_
  std::vector<cv::Mat> levels_;               // CV_32F, level 0 first
  std::vector<std::vector<float>> padded_;   // the same texels, in the layout of info_
  std::vector<Level> info_;
};

/// Facade: a building front (plaster or brick noise, a grid of windows with frames, sills and
/// varying blinds); Road: asphalt (fine grain, repaired patches, cracks, stains).
enum class TextureStyle { Clutter, Wall, Floor, Ceiling, Wood, Poster, Facade, Road };

/// Natural-image-like procedural texture: multi-scale (1/f) periodic noise plus shapes with sharp
/// edges and corners (rectangles, polygons, blobs, strokes), weakly textured areas, style-specific
/// structure (floor tiles, wood grain, ceiling panels). Deterministic in `seed`.
Texture makeProceduralTexture(TextureStyle style, uint64_t seed, int size);

/// A one-sided parallelogram: points origin + s * edge_u + r * edge_v, s, r in [0, 1]. Visible
/// from the side its normal (edge_u x edge_v, normalised) points to.
struct Quad {
  Vec3 origin = Vec3::Zero();
  Vec3 edge_u = Vec3::UnitX();
  Vec3 edge_v = Vec3::UnitY();
  int texture = 0;           ///< index into Scene::textures()
  /// Texture coordinates (level-0 texels): uv = uv0 + s * du + r * dv.
  Eigen::Vector2d uv0 = Eigen::Vector2d::Zero(), du = Eigen::Vector2d(256, 0), dv = Eigen::Vector2d(0, 256);
  float albedo_gain = 1.0f, albedo_offset = 0.0f;  ///< albedo = offset + gain * texture
  int id = -1;               ///< set by Scene::addQuad (index)
  int object = -1;           ///< which object (wall, box, poster) it belongs to; for tests/debug
  int surface = -1;          ///< pieces of one split quad share it (no geometric edge between them)

  Vec3 normal() const { return edge_u.cross(edge_v).normalized(); }
  Vec3 point(double s, double r) const { return origin + s * edge_u + r * edge_v; }
};

struct PointLight {
  Vec3 position = Vec3::Zero();
  double intensity = 1.0;  ///< irradiance contribution at 1 m, facing the light
};

/// Nearest intersection of a ray with the scene.
struct Hit {
  double t = 0;    ///< distance along the ray (ray direction units)
  int quad = -1;
  double s = 0, r = 0;  ///< parameters on the quad
};

class Scene {
 public:
  Scene() = default;
  Scene(Scene&&) = default;
  Scene& operator=(Scene&&) = default;

  int addTexture(Texture t);
  /// Adds a quad (its id is its index). Returns the id.
  int addQuad(Quad q);
  /// Adds a quad split into pieces of at most `max_piece_m` along each edge (continuous texture
  /// mapping; pieces make the per-tile culling of the renderer effective). The pieces share the
  /// quad's `surface` when it is set, else a new one.
  void addQuadSplit(const Quad& q, double max_piece_m);
  /// Box [lo, hi] with outward-facing faces (the bottom face is skipped when `skip_bottom`),
  /// rotated by R about the origin. Texture mapping: `texel_m` metres per texel, random offsets
  /// from `uv_seed`.
  int addBox(const Vec3& lo, const Vec3& hi, int texture, double texel_m, uint64_t uv_seed,
             bool skip_bottom = true, float gain = 1.0f, float offset = 0.0f, const Mat3& R = Mat3::Identity());
  void addLight(const PointLight& l) { lights_.push_back(l); }
  void setAmbient(double a) { ambient_ = a; }
  int newObject() { return next_object_++; }
  int newSurface() { return next_surface_++; }

  /// Bakes the light maps (call after adding everything; the renderer requires it).
  void finalize(double cell_m);
  /// Bakes with the scene's `lightmap_cell_m`.
  void finalize() { finalize(lightmap_cell_m); }
  bool finalized() const { return finalized_; }

  const std::vector<Quad>& quads() const { return quads_; }
  const std::vector<Texture>& textures() const { return textures_; }
  const std::vector<PointLight>& lights() const { return lights_; }

  /// Shading (irradiance factor) at parameters (s, r) of quad `q`, from the light map.
  float shading(int qi, float s, float r) const {
    const LightMap& lm = lightmaps_[static_cast<size_t>(qi)];
    const float x = std::min(std::max(s, 0.f), 1.f) * static_cast<float>(lm.nu);
    const float y = std::min(std::max(r, 0.f), 1.f) * static_cast<float>(lm.nv);
    const int x0 = std::min(static_cast<int>(x), lm.nu - 1), y0 = std::min(static_cast<int>(y), lm.nv - 1);
    const float ax = x - static_cast<float>(x0), ay = y - static_cast<float>(y0);
    const float* r0 = &lm.v[static_cast<size_t>(y0) * (lm.nu + 1)];
    const float* r1 = r0 + (lm.nu + 1);
    const float a = r0[x0] + ax * (r0[x0 + 1] - r0[x0]);
    const float b = r1[x0] + ax * (r1[x0 + 1] - r1[x0]);
    return a + ay * (b - a);
  }
  struct LightMapView {
    int nu, nv;
    const float* v;  // (nu + 1) x (nv + 1), row r = 0..nv
  };
  LightMapView lightMap(int qi) const {
    const LightMap& lm = lightmaps_[static_cast<size_t>(qi)];
    return {lm.nu, lm.nv, lm.v.data()};
  }
  /// Exact shading at a world point with normal n (what the light map samples).
  double shadingAt(const Vec3& p, const Vec3& n) const;
  /// Albedo (texture * gain + offset) at parameters (s, r) of quad `q` with mip level `lod`.
  float albedo(int qi, float s, float r, float lod) const {
    const Quad& q = quads_[static_cast<size_t>(qi)];
    const float u = static_cast<float>(q.uv0.x() + s * q.du.x() + r * q.dv.x());
    const float v = static_cast<float>(q.uv0.y() + s * q.du.y() + r * q.dv.y());
    return q.albedo_offset + q.albedo_gain * textures_[static_cast<size_t>(q.texture)].sample(u, v, lod);
  }

  /// Brute-force nearest hit over all quads (front faces only, t > t_min); for tests and checks.
  std::optional<Hit> intersect(const Vec3& origin, const Vec3& dir, double t_min = 1e-9) const;
  /// Distance from a point to the nearest quad (exact, for clearance checks).
  double distanceToGeometry(const Vec3& p) const;

  /// Human-readable scene facts (name, which textures were used).
  std::string name;
  std::string texture_source = "procedural";  ///< "procedural" or "procedural+photos (...)"
  /// Axis-aligned region that camera paths may use (the free space, away from objects).
  Vec3 free_lo = Vec3::Zero(), free_hi = Vec3::Zero();
  /// "room", "ring" or "path" (built around a trajectory file): which built-in trajectories fit.
  std::string layout;
  /// Ring layouts: half-size of the outer and inner squares and the height.
  double ring_outer = 0, ring_inner = 0, height = 0;
  /// Light-map cell used by finalize() (10 cm; the street, lit only by far lights over
  /// km-sized surfaces, uses coarser cells).
  double lightmap_cell_m = 0.1;

 private:
  struct LightMap {
    int nu = 0, nv = 0;
    std::vector<float> v;  // (nu + 1) x (nv + 1)
  };
  std::vector<Texture> textures_;
  std::vector<Quad> quads_;
  std::vector<LightMap> lightmaps_;
  std::vector<PointLight> lights_;
  double ambient_ = 0.25;
  int next_object_ = 0;
  int next_surface_ = 0;
  bool finalized_ = false;
};

/// Scene options. The layout of each scene is fixed; `seed` changes its textures and details.
struct SceneOptions {
  std::string name = "room";  ///< room | corridor | aliasing | hall | street
  int texture_size = 1024;    ///< texels per side of the procedural textures (power of two)
  double texel_m = 0.005;     ///< metres per texel on walls and objects
  bool use_photos = true;     ///< use photographs from visp-images-data as posters, when installed
  std::string photo_dir = "/usr/share/visp-images-data/ViSP-images";
  /// hall: free space kept around the path's bounding box up to the walls, floor and ceiling
  /// (furniture stands in it, always at least `clearance_m` from the path).
  double margin_m = 2.5;
  /// hall, street: the least distance from any camera position of the path to any surface.
  double clearance_m = 0.5;

  template <class V>
  void visit(V& v) {
    v("name", name); v("texture_size", texture_size); v("texel_m", texel_m);
    v("use_photos", use_photos); v("photo_dir", photo_dir); v("margin_m", margin_m);
    v("clearance_m", clearance_m);
  }
  void check() const;
};

/// Names of the built-in scenes.
std::vector<std::string> sceneNames();
/// One line describing a scene, for `dsmloop synth --list`.
std::string sceneDescription(const std::string& name);
/// True for the scenes built around a camera path (hall, street): they need a trajectory file.
bool sceneNeedsPath(const std::string& name);
/// Builds a scene (finalized). Scenes built around a path (sceneNeedsPath) take the camera poses
/// (camera-to-world, z-up world) of every frame in `path`. Throws InputError for an unknown name
/// or a missing path.
Scene buildScene(const SceneOptions& options, uint64_t seed, const std::vector<SE3>& path = {});

}  // namespace dsmloop::synth
