// Scene container (quads, light maps, brute-force intersection) and the built-in scenes.
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <limits>

#include <opencv2/imgcodecs.hpp>
#include <tbb/parallel_for.h>

#include "dsmloop/synth/scene.h"
#include "dsmloop/util/options.h"
#include "rng.h"
#include "scene_parts.h"

namespace dsmloop::synth {

using namespace detail;

// ---------------------------------------------------------------------------------------------
// Scene

int Scene::addTexture(Texture t) {
  textures_.push_back(std::move(t));
  return static_cast<int>(textures_.size()) - 1;
}

int Scene::addQuad(Quad q) {
  q.id = static_cast<int>(quads_.size());
  if (q.object < 0) q.object = newObject();
  if (q.surface < 0) q.surface = newSurface();
  quads_.push_back(q);
  finalized_ = false;
  return q.id;
}

void Scene::addQuadSplit(const Quad& q, double max_piece_m) {
  const int ku = std::max(1, static_cast<int>(std::ceil(q.edge_u.norm() / max_piece_m - 1e-9)));
  const int kv = std::max(1, static_cast<int>(std::ceil(q.edge_v.norm() / max_piece_m - 1e-9)));
  const int object = q.object >= 0 ? q.object : newObject();
  const int surface = q.surface >= 0 ? q.surface : newSurface();
  for (int j = 0; j < kv; ++j)
    for (int i = 0; i < ku; ++i) {
      Quad p = q;
      const double s0 = static_cast<double>(i) / ku, r0 = static_cast<double>(j) / kv;
      p.origin = q.point(s0, r0);
      p.edge_u = q.edge_u / ku;
      p.edge_v = q.edge_v / kv;
      p.uv0 = q.uv0 + s0 * q.du + r0 * q.dv;
      p.du = q.du / ku;
      p.dv = q.dv / kv;
      p.object = object;
      p.surface = surface;
      addQuad(p);
    }
}

namespace detail {
void randomMapping(Quad& q, double texel_m, int tex_size, Rng& rng) {
  const double lu = q.edge_u.norm() / texel_m, lv = q.edge_v.norm() / texel_m;
  Eigen::Vector2d a(lu, 0), b(0, lv);
  const int turn = rng.integer(0, 3);
  for (int i = 0; i < turn; ++i) {
    a = Eigen::Vector2d(-a.y(), a.x());
    b = Eigen::Vector2d(-b.y(), b.x());
  }
  if (rng.chance(0.5)) {
    a.x() = -a.x();
    b.x() = -b.x();
  }
  q.du = a;
  q.dv = b;
  q.uv0 = Eigen::Vector2d(rng.uniform(0, tex_size), rng.uniform(0, tex_size));
}
}  // namespace detail

namespace {
/// The 6 faces of the box [lo, hi] (outward normals), bottom last.
std::vector<Quad> boxFaces(const Vec3& lo, const Vec3& hi) {
  const double dx = hi.x() - lo.x(), dy = hi.y() - lo.y(), dz = hi.z() - lo.z();
  const Vec3 o[6] = {Vec3(hi.x(), lo.y(), lo.z()), Vec3(lo.x(), hi.y(), lo.z()), Vec3(hi.x(), hi.y(), lo.z()),
                     Vec3(lo.x(), lo.y(), lo.z()), Vec3(lo.x(), lo.y(), hi.z()), Vec3(lo.x(), hi.y(), lo.z())};
  const Vec3 u[6] = {Vec3(0, dy, 0), Vec3(0, -dy, 0), Vec3(-dx, 0, 0), Vec3(dx, 0, 0), Vec3(dx, 0, 0), Vec3(dx, 0, 0)};
  const Vec3 v[6] = {Vec3(0, 0, dz), Vec3(0, 0, dz), Vec3(0, 0, dz), Vec3(0, 0, dz), Vec3(0, dy, 0), Vec3(0, -dy, 0)};
  std::vector<Quad> faces(6);
  for (int f = 0; f < 6; ++f) {
    faces[static_cast<size_t>(f)].origin = o[f];
    faces[static_cast<size_t>(f)].edge_u = u[f];
    faces[static_cast<size_t>(f)].edge_v = v[f];
  }
  return faces;
}
}  // namespace

int Scene::addBox(const Vec3& lo, const Vec3& hi, int texture, double texel_m, uint64_t uv_seed,
                  bool skip_bottom, float gain, float offset, const Mat3& R) {
  Rng rng(uv_seed);
  const int object = newObject();
  const int tex_size = textures_.at(static_cast<size_t>(texture)).size();
  const std::vector<Quad> faces = boxFaces(lo, hi);
  for (size_t f = 0; f < faces.size(); ++f) {
    if (f == 5 && skip_bottom) continue;
    Quad q = faces[f];
    q.texture = texture;
    q.albedo_gain = gain;
    q.albedo_offset = offset;
    q.object = object;
    randomMapping(q, texel_m, tex_size, rng);
    q.origin = R * q.origin;
    q.edge_u = R * q.edge_u;
    q.edge_v = R * q.edge_v;
    addQuadSplit(q, kPieceM);
  }
  return object;
}

double Scene::shadingAt(const Vec3& p, const Vec3& n) const {
  double s = ambient_;
  for (const PointLight& l : lights_) {
    const Vec3 d = l.position - p;
    const double dist2 = d.squaredNorm();
    const double c = n.dot(d) / std::sqrt(dist2);
    if (c > 0) s += l.intensity * c / (1.0 + 0.25 * dist2);
  }
  return s;
}

void Scene::finalize(double cell_m) {
  lightmaps_.assign(quads_.size(), LightMap{});
  for (size_t i = 0; i < quads_.size(); ++i) {
    const Quad& q = quads_[i];
    LightMap& lm = lightmaps_[i];
    lm.nu = std::max(1, static_cast<int>(std::ceil(q.edge_u.norm() / cell_m)));
    lm.nv = std::max(1, static_cast<int>(std::ceil(q.edge_v.norm() / cell_m)));
    lm.v.resize(static_cast<size_t>(lm.nu + 1) * (lm.nv + 1));
    const Vec3 n = q.normal();
    for (int j = 0; j <= lm.nv; ++j)
      for (int k = 0; k <= lm.nu; ++k)
        lm.v[static_cast<size_t>(j) * (lm.nu + 1) + k] =
            static_cast<float>(shadingAt(q.point(static_cast<double>(k) / lm.nu, static_cast<double>(j) / lm.nv), n));
  }
  finalized_ = true;
}

std::optional<Hit> Scene::intersect(const Vec3& origin, const Vec3& dir, double t_min) const {
  std::optional<Hit> best;
  for (const Quad& q : quads_) {
    const Vec3 n = q.edge_u.cross(q.edge_v);
    const double area = n.norm();
    const Vec3 nn = n / area;
    const double denom = dir.dot(nn);
    if (denom >= 0) continue;  // back face or parallel
    const double t = (q.origin - origin).dot(nn) / denom;
    if (!(t > t_min) || (best && t >= best->t)) continue;
    const Vec3 p = origin + t * dir - q.origin;
    const double s = p.dot(q.edge_v.cross(nn)) / area;
    const double r = p.dot(nn.cross(q.edge_u)) / area;
    if (s < 0 || s > 1 || r < 0 || r > 1) continue;
    best = Hit{t, q.id, s, r};
  }
  return best;
}

namespace {
double segmentDistance(const Vec3& p, const Vec3& a, const Vec3& b) {
  const Vec3 ab = b - a;
  const double t = std::clamp((p - a).dot(ab) / ab.squaredNorm(), 0.0, 1.0);
  return (p - (a + t * ab)).norm();
}
}  // namespace

double Scene::distanceToGeometry(const Vec3& x) const {
  double best = std::numeric_limits<double>::infinity();
  for (const Quad& q : quads_) {
    const Vec3 n = q.edge_u.cross(q.edge_v);
    const double area = n.norm();
    const Vec3 nn = n / area;
    const Vec3 p = x - q.origin;
    const double s = p.dot(q.edge_v.cross(nn)) / area;
    const double r = p.dot(nn.cross(q.edge_u)) / area;
    double d;
    if (s >= 0 && s <= 1 && r >= 0 && r <= 1) {
      d = std::abs(p.dot(nn));
    } else {
      const Vec3 c00 = q.origin, c10 = q.point(1, 0), c01 = q.point(0, 1), c11 = q.point(1, 1);
      d = std::min({segmentDistance(x, c00, c10), segmentDistance(x, c10, c11),
                    segmentDistance(x, c11, c01), segmentDistance(x, c01, c00)});
    }
    best = std::min(best, d);
  }
  return best;
}

// ---------------------------------------------------------------------------------------------
// Built-in scenes

void SceneOptions::check() const {
  const auto names = sceneNames();
  requireOption(std::find(names.begin(), names.end(), name) != names.end(), "scene.name",
                "unknown scene '" + name + "' (known: room, corridor, aliasing, hall, street)");
  requireOption(texture_size >= 256 && texture_size <= 4096 && (texture_size & (texture_size - 1)) == 0,
                "scene.texture_size", "must be a power of two in [256, 4096]");
  requireOption(std::isfinite(texel_m) && texel_m >= 1e-4 && texel_m <= 0.1, "scene.texel_m",
                "must be in [0.0001, 0.1]");
  requireOption(std::isfinite(margin_m) && margin_m >= 0.5 && margin_m <= 100, "scene.margin_m", "must be in [0.5, 100]");
  requireOption(std::isfinite(clearance_m) && clearance_m >= 0.05 && clearance_m <= 10 && clearance_m < margin_m,
                "scene.clearance_m", "must be in [0.05, 10] and below scene.margin_m");
}

std::vector<std::string> sceneNames() { return {"room", "corridor", "aliasing", "hall", "street"}; }

bool sceneNeedsPath(const std::string& name) { return name == "hall" || name == "street"; }

std::string sceneDescription(const std::string& name) {
  if (name == "room")
    return "room: 8 x 6 x 2.8 m room with furniture (cabinets, sofa, desk, shelf, boxes) at several "
           "depths, posters; trajectories circle, figure8, excursion";
  if (name == "corridor")
    return "corridor: closed square ring corridor (12 x 12 m outside, 2.4 m wide, 36 m lap), doors, "
           "posters, cabinets, all places distinct; trajectories corridor_laps, excursion";
  if (name == "aliasing")
    return "aliasing: the ring corridor built from 12 identical 2.4 m segments and 4 identical corners "
           "(only small number plates differ): perceptual aliasing; trajectories corridor_laps, excursion";
  if (name == "hall")
    return "hall: a furnished hall sized to a trajectory file's bounding box plus scene.margin_m (EuRoC's "
           "trajectories at their true size), shelves, crates, pillars, posters; never closer than "
           "scene.clearance_m to the path";
  if (name == "street")
    return "street: a street network built along a driving trajectory file (KITTI poses): facades with "
           "windows, doors and signs, parked cars, poles, a marked road, open crossings where the path meets itself";
  return name + ": unknown";
}

namespace detail {

Quad wallQuad(const Eigen::Vector2d& p0, const Eigen::Vector2d& p1, double z0, double z1) {
  Quad q;
  q.origin = Vec3(p0.x(), p0.y(), z0);
  q.edge_u = Vec3(p1.x() - p0.x(), p1.y() - p0.y(), 0);
  q.edge_v = Vec3(0, 0, z1 - z0);
  return q;
}

Quad flatQuad(double x0, double x1, double y0, double y1, double z, bool up) {
  Quad q;
  if (up) {
    q.origin = Vec3(x0, y0, z);
    q.edge_u = Vec3(x1 - x0, 0, 0);
    q.edge_v = Vec3(0, y1 - y0, 0);
  } else {
    q.origin = Vec3(x0, y1, z);
    q.edge_u = Vec3(x1 - x0, 0, 0);
    q.edge_v = Vec3(0, y0 - y1, 0);
  }
  return q;
}

void posterMapping(Quad& q, int tex_size) {
  q.uv0 = Eigen::Vector2d(0, tex_size);
  q.du = Eigen::Vector2d(tex_size, 0);
  q.dv = Eigen::Vector2d(0, -tex_size);
}

Quad posterQuad(const Vec3& c, const Vec3& n, double w, double h, int tex, int tex_size) {
  const Vec3 right = (-n).cross(Vec3::UnitZ()).normalized();
  Quad q;
  q.edge_u = right * w;
  q.edge_v = Vec3::UnitZ() * h;
  q.origin = c - 0.5 * q.edge_u - 0.5 * q.edge_v + 0.01 * n;
  q.texture = tex;
  posterMapping(q, tex_size);
  return q;
}

Quad rotated(const Quad& q, const Mat3& R) {
  Quad r = q;
  r.origin = R * q.origin;
  r.edge_u = R * q.edge_u;
  r.edge_v = R * q.edge_v;
  return r;
}

/// The photographs used as posters when visp-images-data is installed (fixed list, fixed order).
std::vector<std::string> photoCandidates(const std::string& dir) {
  const char* files[] = {"Klimt/Klimt.pgm",
                         "Solvay/Solvay_conference_1927_Version2_1024x705.png",
                         "mbt/cube/image0000.pgm",
                         "mbt/cube/image0120.pgm",
                         "mbt-depth/Castle-simu/Images/Image_0001.pgm",
                         "cube/image.0040.pgm",
                         "ellipse-1/image.0001.pgm",
                         "mire/mire.pgm"};
  std::vector<std::string> out;
  for (const char* f : files) out.push_back(dir + "/" + f);
  return out;
}

SceneTextures makeTextures(Scene& scene, const SceneOptions& o, uint64_t seed, std::vector<double>* photo_aspect) {
  SceneTextures t;
  const int n = o.texture_size;
  const int ps = std::max(256, n / 2);
  Rng pick(Rng::mix(seed, 999));
  const TextureStyle floor_style = pick.chance(0.5) ? TextureStyle::Floor : TextureStyle::Wood;
  // All procedural textures, generated in parallel (each from its own seed: deterministic).
  struct Job {
    TextureStyle style;
    int size;
  };
  const std::vector<Job> jobs = {{TextureStyle::Wall, n},      {TextureStyle::Wall, n},    {TextureStyle::Wall, n},
                                 {TextureStyle::Clutter, n},   {TextureStyle::Clutter, n}, {TextureStyle::Clutter, n},
                                 {floor_style, n},             {TextureStyle::Ceiling, n}, {TextureStyle::Wood, n},
                                 {TextureStyle::Poster, ps},   {TextureStyle::Poster, ps}, {TextureStyle::Poster, ps}};
  std::vector<Texture> made(jobs.size());
  tbb::parallel_for(size_t{0}, jobs.size(), [&](size_t i) {
    made[i] = makeProceduralTexture(jobs[i].style, Rng::mix(seed, 1000 + i), jobs[i].size);
  });
  std::vector<int> id;
  for (Texture& m : made) id.push_back(scene.addTexture(std::move(m)));
  t.walls = {id[0], id[1], id[2]};
  t.clutter = {id[3], id[4], id[5]};
  t.floor = id[6];
  t.ceiling = id[7];
  t.wood = id[8];
  t.posters = {id[9], id[10], id[11]};
  cv::Mat lamp(8, 8, CV_32F, cv::Scalar(1.0));
  t.lamp = scene.addTexture(Texture::fromImage(lamp, 8));
  std::vector<std::string> used;
  if (o.use_photos && std::filesystem::is_directory(o.photo_dir)) {
    for (const std::string& path : photoCandidates(o.photo_dir)) {
      std::error_code ec;
      if (!std::filesystem::is_regular_file(path, ec)) continue;
      cv::Mat img = cv::imread(path, cv::IMREAD_GRAYSCALE);
      if (img.empty()) continue;
      t.photos.push_back(scene.addTexture(Texture::fromImage(img, ps)));
      photo_aspect->push_back(static_cast<double>(img.cols) / img.rows);
      used.push_back(std::filesystem::path(path).filename().string());
    }
  }
  if (used.empty()) {
    scene.texture_source = "procedural";
  } else {
    scene.texture_source = "procedural+photos (" + std::to_string(used.size()) + " from " + o.photo_dir + ")";
  }
  return t;
}

void addPoster(Scene& scene, const SceneTextures& tx, const std::vector<double>& aspect, Rng& rng,
               const Vec3& c, const Vec3& n, double height, int tex_size) {
  int tex;
  double ar = rng.uniform(0.7, 1.4);
  if (!tx.photos.empty() && rng.chance(0.6)) {
    const int i = rng.integer(0, static_cast<int>(tx.photos.size()) - 1);
    tex = tx.photos[static_cast<size_t>(i)];
    ar = aspect[static_cast<size_t>(i)];
  } else {
    tex = tx.posters[static_cast<size_t>(rng.integer(0, static_cast<int>(tx.posters.size()) - 1))];
  }
  Quad q = posterQuad(c, n, height * ar, height, tex, scene.textures()[static_cast<size_t>(tex)].size());
  scene.addQuad(q);
}

}  // namespace detail

namespace {

void buildRoom(Scene& scene, const SceneOptions& o, uint64_t seed) {
  std::vector<double> aspect;
  const SceneTextures tx = makeTextures(scene, o, seed, &aspect);
  Rng rng(Rng::mix(seed, 7));
  const double X = 4.0, Y = 3.0, H = 2.8;
  const int n = o.texture_size;
  auto wall = [&](Eigen::Vector2d a, Eigen::Vector2d b, int tex) {
    Quad q = wallQuad(a, b, 0, H);
    q.texture = tex;
    randomMapping(q, o.texel_m, n, rng);
    q.du = Eigen::Vector2d(q.edge_u.norm() / o.texel_m, 0);  // walls stay upright
    q.dv = Eigen::Vector2d(0, -q.edge_v.norm() / o.texel_m);
    scene.addQuadSplit(q, kPieceM);
  };
  wall({X, -Y}, {-X, -Y}, tx.walls[0]);  // south, facing +y
  wall({-X, Y}, {X, Y}, tx.walls[1]);    // north, facing -y
  wall({-X, -Y}, {-X, Y}, tx.walls[2]);  // west, facing +x
  wall({X, Y}, {X, -Y}, tx.walls[0]);    // east, facing -x
  {
    Quad f = flatQuad(-X, X, -Y, Y, 0, true);
    f.texture = tx.floor;
    randomMapping(f, o.texel_m * 1.5, n, rng);
    scene.addQuadSplit(f, kPieceM);
    Quad c = flatQuad(-X, X, -Y, Y, H, false);
    c.texture = tx.ceiling;
    randomMapping(c, o.texel_m * 1.5, n, rng);
    scene.addQuadSplit(c, kPieceM);
  }
  auto box = [&](Vec3 lo, Vec3 hi, int tex, float gain = 1.f, float off = 0.f) {
    scene.addBox(lo, hi, tex, o.texel_m, rng.next(), true, gain, off);
  };
  const auto& C = tx.clutter;
  box({-3.2, 2.45, 0}, {-1.6, 2.98, 1.9}, tx.wood);                  // cabinet (north-west)
  box({-3.0, 2.3, 1.9}, {-2.4, 2.8, 2.15}, C[0]);                     // box on the cabinet
  box({0.8, 2.2, 0}, {3.0, 2.98, 0.45}, C[1], 0.7f, 0.05f);          // sofa seat
  box({0.8, 2.7, 0.45}, {3.0, 2.98, 1.05}, C[1], 0.7f, 0.05f);       // sofa back
  box({3.25, -1.0, 0.72}, {3.98, 1.0, 0.77}, tx.wood);               // desk top
  box({3.3, 0.45, 0}, {3.95, 0.95, 0.72}, tx.wood, 0.8f, 0.1f);      // drawers
  box({3.65, -0.4, 0.77}, {3.72, 0.4, 1.25}, C[2], 0.4f, 0.02f);     // monitor
  box({3.4, -0.9, 0.77}, {3.7, -0.6, 0.95}, C[0]);                   // things on the desk
  box({-3.7, -2.7, 0}, {-2.9, -1.9, 0.55}, C[1]);                    // boxes on the floor
  box({-3.6, -2.6, 0.55}, {-3.1, -2.1, 0.9}, C[2]);
  box({-3.6, -0.5, 0}, {-3.0, 0.5, 2.1}, C[0]);                      // shelf (west)
  box({1.6, -2.98, 0}, {2.6, -2.35, 1.2}, tx.wood);                  // cabinet (south)
  box({1.8, -2.8, 1.2}, {2.3, -2.45, 1.5}, C[1]);
  box({-0.3, -2.98, 0}, {0.3, -2.6, 2.0}, C[2], 0.8f, 0.1f);         // column
  box({-1.5, -2.95, 0}, {-0.9, -2.5, 0.8}, C[0]);                    // low cabinet
  // Posters on the walls (photographs when available).
  addPoster(scene, tx, aspect, rng, {-0.5, Y, 1.7}, -Vec3::UnitY(), 0.8, n);
  addPoster(scene, tx, aspect, rng, {2.0, Y, 1.75}, -Vec3::UnitY(), 0.6, n);
  addPoster(scene, tx, aspect, rng, {-1.0, -Y, 1.6}, Vec3::UnitY(), 0.7, n);
  addPoster(scene, tx, aspect, rng, {3.1, -Y, 1.8}, Vec3::UnitY(), 0.5, n);
  addPoster(scene, tx, aspect, rng, {-X, 1.6, 1.5}, Vec3::UnitX(), 0.9, n);
  addPoster(scene, tx, aspect, rng, {-X, -1.4, 1.6}, Vec3::UnitX(), 0.6, n);
  addPoster(scene, tx, aspect, rng, {X, 1.9, 1.6}, -Vec3::UnitX(), 0.7, n);
  addPoster(scene, tx, aspect, rng, {X, -2.0, 1.5}, -Vec3::UnitX(), 0.6, n);
  // Ceiling lamps (luminous panels) and the lights they cast.
  for (double x : {-1.8, 1.8}) {
    Quad lamp = flatQuad(x - 0.3, x + 0.3, -0.3, 0.3, H - 0.01, false);
    lamp.texture = tx.lamp;
    lamp.albedo_gain = 0.f;
    lamp.albedo_offset = 2.5f;  // bright (saturates at normal exposure)
    scene.addQuad(lamp);
    scene.addLight({Vec3(x, 0, H - 0.2), 1.3});
  }
  scene.addLight({Vec3(0, -2.0, 2.2), 0.5});
  scene.setAmbient(0.3);
  scene.layout = "room";
  scene.free_lo = Vec3(-2.0, -1.3, 0.8);
  scene.free_hi = Vec3(2.0, 1.3, 2.0);
  scene.height = H;
}

/// Square ring corridor: outer half-size A, inner half-size B, height H. Built from one side
/// (three straight 2.4 m segments plus a corner, corridor along +x at y in [-A, -B]) rotated by
/// 0, 90, 180, 270 degrees. `aliasing`: every segment and corner identical but for small plates.
void buildRing(Scene& scene, const SceneOptions& o, uint64_t seed, bool aliasing) {
  std::vector<double> aspect;
  const SceneTextures tx = makeTextures(scene, o, seed, &aspect);
  const double A = 6.0, B = 3.6, H = 2.6, seg = 2.4;
  const int n = o.texture_size;
  Rng varied(Rng::mix(seed, 11));
  // Plates: small distinct signs, the only difference between aliased places.
  std::vector<Texture> plate_tex(16);
  tbb::parallel_for(0, 16, [&](int i) {
    plate_tex[static_cast<size_t>(i)] = makeProceduralTexture(TextureStyle::Poster, Rng::mix(seed, 5000 + i), 256);
  });
  std::vector<int> plates;
  for (Texture& p : plate_tex) plates.push_back(scene.addTexture(std::move(p)));
  int plate_i = 0;
  const Vec3 up = Vec3::UnitZ();
  for (int side = 0; side < 4; ++side) {
    const double ang = side * M_PI / 2;
    const Mat3 R = Eigen::AngleAxisd(ang, up).toRotationMatrix();
    auto add = [&](Quad q, double split = kPieceM) { scene.addQuadSplit(rotated(q, R), split); };
    auto addBoxRot = [&](Vec3 lo, Vec3 hi, int tex, uint64_t uvs, float gain = 1.f, float off = 0.f) {
      // Built in the side frame and turned with it (textures turn too: exact repetition).
      scene.addBox(lo, hi, tex, o.texel_m, uvs, true, gain, off, R);
    };
    for (int s = 0; s <= 3; ++s) {  // s = 0..2 straight segments, 3 = the corner
      // Identical random decisions for every segment (aliasing) or fresh ones (corridor).
      Rng same(Rng::mix(seed, s == 3 ? 99 : 42));
      Rng& rng = aliasing ? same : varied;
      const double x0 = s < 3 ? -B + s * seg : B, x1 = s < 3 ? x0 + seg : A;
      auto mapWall = [&](Quad& q, int tex) {
        q.texture = tex;
        q.uv0 = Eigen::Vector2d(rng.uniform(0, n), rng.uniform(0, n));
        q.du = Eigen::Vector2d(q.edge_u.norm() / o.texel_m, 0);
        q.dv = Eigen::Vector2d(0, -q.edge_v.norm() / o.texel_m);
      };
      const int wall_tex = tx.walls[static_cast<size_t>(rng.integer(0, 2))];
      Quad outer = wallQuad({x1, -A}, {x0, -A}, 0, H);  // faces +y
      mapWall(outer, wall_tex);
      add(outer);
      if (s == 3) {
        Quad east = wallQuad({A, -B}, {A, -A}, 0, H);  // faces -x
        mapWall(east, wall_tex);
        add(east);
      } else {
        Quad inner = wallQuad({x0, -B}, {x1, -B}, 0, H);  // faces -y
        mapWall(inner, tx.walls[static_cast<size_t>(rng.integer(0, 2))]);
        add(inner);
      }
      Quad floor = flatQuad(x0, x1, -A, -B, 0, true);
      floor.texture = tx.floor;
      randomMapping(floor, o.texel_m * 1.5, n, rng);
      add(floor);
      Quad ceil = flatQuad(x0, x1, -A, -B, H, false);
      ceil.texture = tx.ceiling;
      randomMapping(ceil, o.texel_m * 1.5, n, rng);
      add(ceil);
      // Ceiling lamp at the segment centre.
      const double xc = 0.5 * (x0 + x1), yc = -0.5 * (A + B);
      Quad lamp = flatQuad(xc - 0.5, xc + 0.5, yc - 0.15, yc + 0.15, H - 0.01, false);
      lamp.texture = tx.lamp;
      lamp.albedo_gain = 0.f;
      lamp.albedo_offset = 2.5f;
      add(lamp);
      scene.addLight({R * Vec3(xc, yc, H - 0.2), rng.uniform(0.35, 0.6)});
      if (s < 3) {
        // A door in the outer wall, with its plate; a poster on the inner wall.
        const double door_x = x0 + rng.uniform(0.2, seg - 1.1);
        Quad door = wallQuad({door_x + 0.9, -A + 0.01}, {door_x, -A + 0.01}, 0, 2.05);
        door.texture = tx.wood;
        door.albedo_gain = static_cast<float>(rng.uniform(0.5, 1.0));
        randomMapping(door, o.texel_m, n, rng);
        add(door);
        Quad plate = wallQuad({door_x + 1.25, -A + 0.01}, {door_x + 1.0, -A + 0.01}, 1.45, 1.6);
        plate.texture = plates[static_cast<size_t>(plate_i++ % plates.size())];
        posterMapping(plate, 256);
        add(plate);
        const double px = x0 + rng.uniform(0.6, seg - 0.6);
        const double ph = rng.uniform(0.5, 0.8);
        Vec3 c(px, -B, rng.uniform(1.3, 1.7));
        Quad poster;
        if (aliasing) {
          poster = posterQuad(c, -Vec3::UnitY(), ph, ph, tx.posters[0], scene.textures()[static_cast<size_t>(tx.posters[0])].size());
          scene.addQuad(rotated(poster, R));
        } else {
          // addPoster places the quad directly, so rotate the centre and normal instead.
          addPoster(scene, tx, aspect, rng, R * c, R * (-Vec3::UnitY()), ph, n);
        }
        // A cabinet or bench against the outer wall in some segments.
        if (rng.chance(aliasing ? 1.0 : 0.6)) {
          const double bx = x0 + rng.uniform(0.0, seg - 0.8);
          const double bw = rng.uniform(0.5, 0.8), bd = rng.uniform(0.3, 0.4), bh = rng.uniform(0.4, 1.2);
          addBoxRot(Vec3(bx, -A + 0.02, 0), Vec3(bx + bw, -A + 0.02 + bd, bh),
                    tx.clutter[static_cast<size_t>(rng.integer(0, 2))], rng.next());
        }
      } else {
        // Corner: a column in the outer corner, a poster on the end wall.
        addBoxRot(Vec3(A - 0.55, -A + 0.02, 0), Vec3(A - 0.02, -A + 0.55, H - 0.3),
                  tx.clutter[static_cast<size_t>(rng.integer(0, 2))], rng.next());
        if (aliasing) {
          Quad poster = posterQuad(Vec3(A, -0.5 * (A + B), 1.5), -Vec3::UnitX(), 0.7, 0.7, tx.posters[1],
                                   scene.textures()[static_cast<size_t>(tx.posters[1])].size());
          scene.addQuad(rotated(poster, R));
        } else {
          addPoster(scene, tx, aspect, rng, R * Vec3(A, -0.5 * (A + B), 1.5), R * (-Vec3::UnitX()), 0.7, n);
        }
      }
    }
  }
  scene.setAmbient(0.3);
  scene.layout = "ring";
  scene.ring_outer = A;
  scene.ring_inner = B;
  scene.height = H;
  // Free region for fitted trajectory files: the straight part of the south corridor.
  scene.free_lo = Vec3(-B, -A + 0.7, 0.8);
  scene.free_hi = Vec3(B, -B - 0.5, 1.9);
}

}  // namespace

Scene buildScene(const SceneOptions& options, uint64_t seed, const std::vector<SE3>& path) {
  options.check();
  if (sceneNeedsPath(options.name) && path.empty())
    throw InputError("scene " + options.name + " is built around a camera path: give a trajectory file");
  Scene scene;
  scene.name = options.name;
  if (options.name == "room") buildRoom(scene, options, seed);
  else if (options.name == "corridor") buildRing(scene, options, seed, false);
  else if (options.name == "aliasing") buildRing(scene, options, seed, true);
  else if (options.name == "hall") buildHall(scene, options, seed, path);
  else buildStreet(scene, options, seed, path);
  scene.finalize();
  return scene;
}

}  // namespace dsmloop::synth
