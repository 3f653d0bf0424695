// The street: a street network built once along a driving trajectory (KITTI poses), so that a
// drive's revisits see the same streets again. The path is resampled every metre; a sample that
// comes within `kSameStreetM` of an earlier sample of a distant part of the path (a revisit) adds
// nothing, so every street is built once. Along the remaining samples: a road strip (asphalt,
// dashed centre line, an edge line), kerbs and sidewalks, parked cars, poles (street lights,
// signs) and a row of buildings on each side. Everything that stands is kept a fixed distance
// from every sample of the whole path (`kBuildingClearM` for buildings, less for cars and poles),
// which leaves the crossings open and keeps facades off every road the car drives. Far walls
// (sky) and a far ground close the world; far "sun" lights shade facades by orientation.
#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <unordered_map>

#include <tbb/parallel_for.h>

#include "dsmloop/util/error.h"
#include "scene_parts.h"

namespace dsmloop::synth::detail {

namespace {

using V2 = Eigen::Vector2d;

constexpr double kCamHeightM = 1.65;     // camera above the road (KITTI)
constexpr double kStepM = 1.0;           // path resampling
constexpr double kBreakM = 10.0;         // a jump between poses larger than this breaks the path
constexpr double kSameStreetM = 4.5;     // a revisit within this of an earlier sample adds nothing
constexpr double kRevisitArcM = 40.0;    // ... when the earlier sample is this far back along the path
constexpr double kRoadRightM = 5.0, kRoadLeftM = 6.5;      // road edges (kerbs) from the path
constexpr double kWalkRightM = 8.8, kWalkLeftM = 10.3;     // sidewalk outer edges = facade lines
constexpr double kBuildingClearM = 8.3;  // buildings: least distance to every path sample
constexpr double kCarClearM = 2.6;       // parked cars
constexpr double kPoleClearM = 4.0;      // poles
constexpr double kWalkClearM = 4.6;      // kerbs and sidewalks
constexpr double kFacadePieceM = 4.0;    // facades and roads are split into pieces this large

struct Sample {
  V2 p;           // position (x, y)
  double z = 0;   // road height (camera height minus kCamHeightM)
  double s = 0;   // arc length along the path
  V2 d;           // direction of travel (unit)
  bool fresh = true;  // false: a revisit of an earlier street
  int piece = 0;  // continuous piece of the path
};

/// Oriented rectangle in the plane: centre, unit axis a (b = a turned left), half sizes.
struct Rect {
  V2 c, a;
  double ha = 0, hb = 0;
  V2 b() const { return V2(-a.y(), a.x()); }
  double distance(const V2& p) const {
    const V2 q = p - c;
    const double u = std::max(std::abs(q.dot(a)) - ha, 0.0), v = std::max(std::abs(q.dot(b())) - hb, 0.0);
    return std::hypot(u, v);
  }
  double radius() const { return std::hypot(ha, hb); }
  std::array<V2, 4> corners() const {  // counter-clockwise
    const V2 bb = b();
    return {c - ha * a - hb * bb, c + ha * a - hb * bb, c + ha * a + hb * bb, c - ha * a + hb * bb};
  }
};

bool rectsOverlap(const Rect& x, const Rect& y) {
  const V2 axes[4] = {x.a, x.b(), y.a, y.b()};
  const auto cx = x.corners(), cy = y.corners();
  for (const V2& ax : axes) {
    double lo1 = 1e300, hi1 = -1e300, lo2 = 1e300, hi2 = -1e300;
    for (const V2& p : cx) { lo1 = std::min(lo1, p.dot(ax)); hi1 = std::max(hi1, p.dot(ax)); }
    for (const V2& p : cy) { lo2 = std::min(lo2, p.dot(ax)); hi2 = std::max(hi2, p.dot(ax)); }
    if (hi1 <= lo2 || hi2 <= lo1) return false;
  }
  return true;
}

/// Uniform grid hash of indices by position.
class Hash2 {
 public:
  explicit Hash2(double cell) : cell_(cell) {}
  void insert(const V2& lo, const V2& hi, int id) {
    for (int64_t i = key(lo.x()); i <= key(hi.x()); ++i)
      for (int64_t j = key(lo.y()); j <= key(hi.y()); ++j) map_[pack(i, j)].push_back(id);
  }
  void insert(const V2& p, int id) { insert(p, p, id); }
  template <class F>
  void visit(const V2& lo, const V2& hi, F&& f) const {
    for (int64_t i = key(lo.x()); i <= key(hi.x()); ++i)
      for (int64_t j = key(lo.y()); j <= key(hi.y()); ++j) {
        const auto it = map_.find(pack(i, j));
        if (it == map_.end()) continue;
        for (int id : it->second)
          if (!f(id)) return;
      }
  }

 private:
  int64_t key(double x) const { return static_cast<int64_t>(std::floor(x / cell_)); }
  static int64_t pack(int64_t i, int64_t j) { return (i << 32) ^ (j & 0xffffffffLL); }
  double cell_;
  std::unordered_map<int64_t, std::vector<int>> map_;
};

/// The path resampled every kStepM (in the plane), split where it jumps.
std::vector<Sample> resample(const std::vector<SE3>& path) {
  std::vector<Sample> out;
  double s = 0, next = 0;
  int piece = 0;
  for (size_t k = 0; k < path.size(); ++k) {
    const Vec3 p = path[k].translation();
    if (k == 0) {
      out.push_back({p.head<2>(), p.z() - kCamHeightM, 0.0, V2::UnitX(), true, 0});
      next = kStepM;
      continue;
    }
    const Vec3 q = path[k - 1].translation();
    const double len = (p - q).head<2>().norm();
    if (len > kBreakM) {  // a jump: a new piece
      ++piece;
      s += 2 * kRevisitArcM;
      out.push_back({p.head<2>(), p.z() - kCamHeightM, s, V2::UnitX(), true, piece});
      next = s + kStepM;
      continue;
    }
    while (len > 0 && next <= s + len) {
      const double f = (next - s) / len;
      const Vec3 x = q + f * (p - q);
      out.push_back({x.head<2>(), x.z() - kCamHeightM, next, V2::UnitX(), true, piece});
      next += kStepM;
    }
    s += len;
  }
  // Directions from neighbours 2 m either way within the piece.
  for (size_t i = 0; i < out.size(); ++i) {
    size_t a = i, b = i;
    for (int k = 0; k < 2 && a > 0 && out[a - 1].piece == out[i].piece; ++k) --a;
    for (int k = 0; k < 2 && b + 1 < out.size() && out[b + 1].piece == out[i].piece; ++k) ++b;
    const V2 d = out[b].p - out[a].p;
    if (d.norm() > 1e-6) out[i].d = d.normalized();
    else if (i > 0) out[i].d = out[i - 1].d;
  }
  return out;
}

}  // namespace

void buildStreet(Scene& scene, const SceneOptions& o, uint64_t seed, const std::vector<SE3>& path) {
  if (path.size() < 2) throw InputError("scene street: the path needs at least 2 poses");
  std::vector<Sample> S = resample(path);
  if (S.size() < 10) throw InputError("scene street: the path moves less than 10 m");
  Vec3 lo = path.front().translation(), hi = lo;
  for (const SE3& T : path) {
    lo = lo.cwiseMin(T.translation());
    hi = hi.cwiseMax(T.translation());
  }
  if ((hi.x() - lo.x()) > 2e4 || (hi.y() - lo.y()) > 2e4)
    throw InputError("scene street: the path spans more than 20 km");

  const int n = o.texture_size;
  std::vector<double> aspect;
  const SceneTextures tx = makeTextures(scene, o, seed, &aspect);
  // Street textures: facades, asphalt, paving, signs (all distinct seeds).
  constexpr int kFacades = 10, kSigns = 32;
  struct Job {
    TextureStyle style;
    int size;
  };
  std::vector<Job> jobs;
  for (int i = 0; i < kFacades; ++i) jobs.push_back({TextureStyle::Facade, n});
  jobs.push_back({TextureStyle::Road, n});
  jobs.push_back({TextureStyle::Floor, n});
  jobs.push_back({TextureStyle::Road, n});
  const int ss = std::max(128, n / 4);
  for (int i = 0; i < kSigns; ++i) jobs.push_back({TextureStyle::Poster, ss});
  std::vector<Texture> made(jobs.size());
  tbb::parallel_for(size_t{0}, jobs.size(), [&](size_t i) {
    made[i] = makeProceduralTexture(jobs[i].style, Rng::mix(seed, 7000 + i), jobs[i].size);
  });
  std::vector<int> facade_tex, sign_tex;
  int road_tex = 0, walk_tex = 0, ground_tex = 0;
  // The road pieces (and the ground cells) are mapped by world position and meet without an edge
  // worth antialiasing: one surface each, so the renderer does not supersample their seams.
  const int road_surface = scene.newSurface(), ground_surface = scene.newSurface();
  for (size_t i = 0; i < made.size(); ++i) {
    const int id = scene.addTexture(std::move(made[i]));
    if (i < kFacades) facade_tex.push_back(id);
    else if (i == kFacades) road_tex = id;
    else if (i == kFacades + 1) walk_tex = id;
    else if (i == kFacades + 2) ground_tex = id;
    else sign_tex.push_back(id);
  }
  Rng rng(Rng::mix(seed, 77));

  // --- Which samples are new streets (not revisits).
  Hash2 sample_hash(8.0);
  for (size_t i = 0; i < S.size(); ++i) sample_hash.insert(S[i].p, static_cast<int>(i));
  {
    Hash2 fresh_hash(8.0);
    for (size_t i = 0; i < S.size(); ++i) {
      const V2 r(kSameStreetM, kSameStreetM);
      bool seen = false;
      fresh_hash.visit(S[i].p - r, S[i].p + r, [&](int j) {
        if (S[i].s - S[static_cast<size_t>(j)].s > kRevisitArcM && (S[static_cast<size_t>(j)].p - S[i].p).norm() < kSameStreetM &&
            std::abs(S[static_cast<size_t>(j)].z - S[i].z) < 3.0)
          seen = true;
        return !seen;
      });
      S[i].fresh = !seen;
      if (!seen) fresh_hash.insert(S[i].p, static_cast<int>(i));
    }
  }
  // Least distance (in the plane) from a rectangle to any path sample, up to `need`.
  auto clearOfPath = [&](const Rect& r, double need) {
    const double e = r.radius() + need;
    bool ok = true;
    sample_hash.visit(r.c - V2(e, e), r.c + V2(e, e), [&](int j) {
      if (r.distance(S[static_cast<size_t>(j)].p) < need) ok = false;
      return ok;
    });
    return ok;
  };
  // Is a point near a sample of another street crossing this one (not parallel to `d`)?
  auto nearCrossing = [&](const V2& p, const V2& d, double radius) {
    bool near = false;
    sample_hash.visit(p - V2(radius, radius), p + V2(radius, radius), [&](int j) {
      const Sample& q = S[static_cast<size_t>(j)];
      if ((q.p - p).norm() < radius && std::abs(q.d.dot(d)) < 0.8) near = true;
      return !near;
    });
    return near;
  };
  // Road height near a point: the lowest road sample within 12 m (nearest further away).
  auto groundAt = [&](const V2& p) {
    double z = std::numeric_limits<double>::infinity();
    sample_hash.visit(p - V2(12, 12), p + V2(12, 12), [&](int j) {
      if ((S[static_cast<size_t>(j)].p - p).norm() < 12) z = std::min(z, S[static_cast<size_t>(j)].z);
      return true;
    });
    if (std::isfinite(z)) return z;
    double best = std::numeric_limits<double>::infinity();
    for (const Sample& q : S) {
      const double d = (q.p - p).squaredNorm();
      if (d < best) { best = d; z = q.z; }
    }
    return z;
  };
  // Road height at a point: a weighted mean over the samples within 8 m, so that every place has
  // one road even where the passes' heights disagree (KITTI's ground truth differs by up to
  // 1.6 m between visits of the same street) and crossing streets meet at one height.
  auto roadZ = [&](const V2& p) {
    // Never more than 0.8 m above a nearby pass's own road (the camera keeps its clearance).
    double sw = 0, sz = 0, cap = std::numeric_limits<double>::infinity();
    // (the road pieces are level across their 11.5 m: a pass up to 10 m aside caps them too).
    sample_hash.visit(p - V2(10, 10), p + V2(10, 10), [&](int j) {
      const double d = (S[static_cast<size_t>(j)].p - p).norm();
      if (d < 8) {
        const double w = std::exp(-0.5 * (d / 2.5) * (d / 2.5));
        sw += w;
        sz += w * S[static_cast<size_t>(j)].z;
      }
      if (d < 10) cap = std::min(cap, S[static_cast<size_t>(j)].z + 0.8 + 0.05 * d);
      return true;
    });
    return sw > 0 ? std::min(sz / sw, cap) : groundAt(p);
  };
  // Placed objects (buildings, cars, poles, in the plane): no two overlap.
  std::vector<Rect> placed;
  Hash2 placed_hash(16.0);
  auto freeOfPlaced = [&](const Rect& r) {
    Rect t = r;
    t.ha -= 0.05;
    t.hb -= 0.05;
    const double e = r.radius();
    bool ok = true;
    placed_hash.visit(r.c - V2(e, e), r.c + V2(e, e), [&](int j) {
      const Rect& q = placed[static_cast<size_t>(j)];
      if ((q.c - r.c).norm() < q.radius() + e && rectsOverlap(t, q)) ok = false;
      return ok;
    });
    return ok;
  };
  auto place = [&](const Rect& r) {
    placed.push_back(r);
    const double e = r.radius();
    placed_hash.insert(r.c - V2(e, e), r.c + V2(e, e), static_cast<int>(placed.size()) - 1);
  };
  // World-xy texture mapping (overlapping road pieces show the same texture).
  auto worldMapping = [&](Quad& q, double texel) {
    q.uv0 = V2(std::fmod(q.origin.x() / texel, n), std::fmod(q.origin.y() / texel, n));
    q.du = q.edge_u.head<2>() / texel;
    q.dv = q.edge_v.head<2>() / texel;
  };
  auto at3 = [&](const V2& p, double z) { return Vec3(p.x(), p.y(), z); };

  const double road_texel = 20.0 / n, walk_texel = 4.0 / n;
  // --- Road, markings, kerbs and sidewalks along the new streets, in 4 m segments.
  const int seg = 4;
  for (size_t i = 0; i + 1 < S.size();) {
    // [i, j]: up to `seg` steps within a piece; the ends of a piece get a longer road.
    size_t j = i;
    while (j < i + seg && j + 1 < S.size() && S[j + 1].piece == S[i].piece) ++j;
    const bool first = i == 0 || S[i - 1].piece != S[i].piece;
    const bool last = j + 1 >= S.size() || S[j + 1].piece != S[i].piece;
    const size_t i_now = i;
    i = last ? j + 1 : j;
    if (j == i_now) continue;
    const size_t i0 = i_now;
    bool fresh = false;
    for (size_t k = i0; k <= j; ++k) fresh = fresh || S[k].fresh;
    if (!fresh) {
      // A revisit adds no road, except at the ends of the path when no road lies under them.
      if (!first && !last) continue;
      const Sample& E = last ? S[j] : S[i0];
      const auto below = scene.intersect(at3(E.p, E.z + kCamHeightM), -Vec3::UnitZ());
      if (below && below->t < kCamHeightM + 1.0) continue;
    }
    const Sample &A = S[i0], &B = S[j];
    const V2 chord = B.p - A.p;
    const double len = chord.norm();
    if (len < 1e-6) continue;
    const V2 d = chord / len, nl(-d.y(), d.x());
    // Overlap at the ends covers the outside of bends.
    const double turn = std::acos(std::clamp(A.d.dot(B.d), -1.0, 1.0));
    const double ext = std::min(4.0, kRoadLeftM * std::tan(0.5 * std::min(turn + 0.1, 1.2)) + 0.3);
    const double ext0 = first ? 6.0 : ext, ext1 = last ? 6.0 : ext;
    const Vec3 a3 = at3(A.p, roadZ(A.p)), b3 = at3(B.p, roadZ(B.p));
    const Vec3 along = (b3 - a3) / len;  // unit in the plane, with the slope
    const Vec3 n3(nl.x(), nl.y(), 0);
    {
      Quad q;
      q.origin = a3 - ext0 * along - kRoadRightM * n3;
      q.edge_u = (len + ext0 + ext1) * along;
      q.edge_v = (kRoadRightM + kRoadLeftM) * n3;
      q.texture = road_tex;
      q.surface = road_surface;
      worldMapping(q, road_texel);
      q.albedo_gain = 1.0f;
      scene.addQuadSplit(q, kFacadePieceM);
    }
    // Markings: dashed centre line (3 m dash, 6 m gap) and a solid line at the parking lane,
    // 1 cm above the road; they stop at crossings.
    auto marking = [&](double lat, double s0, double s1, double width) {
      const double f0 = (s0 - A.s) / (B.s - A.s), f1 = (s1 - A.s) / (B.s - A.s);
      const V2 m = A.p + 0.5 * (f0 + f1) * chord + lat * nl;
      if (nearCrossing(m, d, kRoadLeftM + 1.0)) return;
      Quad q;
      q.origin = a3 + f0 * (b3 - a3) + (lat - 0.5 * width) * n3 + Vec3(0, 0, 0.01);
      q.edge_u = (f1 - f0) * (b3 - a3);
      q.edge_v = width * n3;
      q.texture = tx.lamp;
      q.albedo_gain = 0.f;
      q.albedo_offset = 0.8f;
      scene.addQuad(q);
    };
    for (double s0 = std::floor(A.s / 9.0) * 9.0; s0 < B.s; s0 += 9.0) {
      const double a = std::max(s0, A.s), b = std::min(s0 + 3.0, B.s);
      if (b > a + 0.05) marking(1.75, a, b, 0.12);
    }
    marking(-3.0, A.s, B.s, 0.15);
    // Kerbs (a face towards the road and a top) and sidewalks, raised 12 cm.
    for (int side = 0; side < 2; ++side) {
      const double sg = side == 0 ? -1.0 : 1.0;
      const double e0 = side == 0 ? kRoadRightM : kRoadLeftM, e1 = side == 0 ? kWalkRightM : kWalkLeftM;
      Rect r{0.5 * (A.p + B.p) + sg * 0.5 * (e0 + e1) * nl, d, 0.5 * len + ext, 0.5 * (e1 - e0)};
      if (!clearOfPath(r, kWalkClearM)) continue;
      const Vec3 base = a3 - ext * along + sg * e0 * n3;
      // The face looks at the road: its normal (edge_u x z) points to the right of edge_u.
      Quad face;
      face.edge_u = (len + 2 * ext) * along * (side == 0 ? -1.0 : 1.0);
      face.origin = (side == 0 ? base + (len + 2 * ext) * along : base) + Vec3(0, 0, -0.03);
      face.edge_v = Vec3(0, 0, 0.15);
      face.texture = walk_tex;
      randomMapping(face, walk_texel, n, rng);
      face.albedo_gain = 0.7f;
      face.albedo_offset = 0.15f;
      scene.addQuad(face);
      Quad top;
      top.origin = base + Vec3(0, 0, 0.12);
      top.edge_u = (len + 2 * ext) * along;
      top.edge_v = sg * (e1 - e0) * n3;
      if (side == 0) {  // keep the normal up: edge_u x edge_v must point to +z
        top.origin += top.edge_v;
        top.edge_v = -top.edge_v;
      }
      top.texture = walk_tex;
      worldMapping(top, walk_texel);
      top.albedo_gain = 0.9f;
      top.albedo_offset = 0.05f;
      scene.addQuadSplit(top, kFacadePieceM);
    }
  }

  // --- Buildings, cars and poles along the runs of new samples, on both sides.
  double tallest = 0;
  // Position at arc s in the run starting at sample i0 (samples of a piece are kStepM apart).
  auto posAt = [&](size_t i0, double s) {
    const double f = std::max(0.0, (s - S[i0].s) / kStepM);
    size_t k = std::min(S.size() - 1, i0 + static_cast<size_t>(f));
    while (k > i0 && S[k].piece != S[i0].piece) --k;
    if (k + 1 >= S.size() || S[k + 1].piece != S[i0].piece) return S[k].p;
    const double a = std::clamp(f - static_cast<double>(k - i0), 0.0, 1.0);
    return V2(S[k].p + a * (S[k + 1].p - S[k].p));
  };
  int last_facade[2] = {-1, -1};
  int sign_i = 0;
  auto addBuilding = [&](const Rect& r, int side) {
    // side 0: right of the path (its front is the +b face), 1: left (front = -b face).
    int ft;
    do ft = rng.integer(0, kFacades - 1); while (ft == last_facade[side]);
    last_facade[side] = ft;
    const int tex = facade_tex[static_cast<size_t>(ft)];
    const double texel = 25.6 / n * rng.uniform(0.9, 1.15);
    const double floor_m = n / 8.0 * texel;
    const auto c = r.corners();
    double zr = std::numeric_limits<double>::infinity();
    for (const V2& p : c) zr = std::min(zr, groundAt(p));
    const double z0 = zr - 0.4, H = floor_m * rng.integer(3, 6) + rng.uniform(0.3, 1.2);
    tallest = std::max(tallest, H);
    const float gain = static_cast<float>(rng.uniform(0.75, 1.1)), off = static_cast<float>(rng.uniform(-0.05, 0.08));
    const int object = scene.newObject();
    const double bay = n / (rng.chance(0.25) ? 16.0 : 8.0);
    double u = bay * rng.integer(0, 15);
    const double v0 = n + (zr - z0) / texel + (n / 8.0) * rng.integer(0, 7);
    for (int e = 0; e < 4; ++e) {
      const V2 p0 = c[static_cast<size_t>(e)], p1 = c[static_cast<size_t>((e + 1) % 4)];
      Quad q = wallQuad(p0, p1, z0, z0 + H);
      q.texture = tex;
      q.object = object;
      q.uv0 = V2(u, v0);
      q.du = V2(q.edge_u.norm() / texel, 0);
      q.dv = V2(0, -H / texel);
      u += q.edge_u.norm() / texel;
      q.albedo_gain = gain;
      q.albedo_offset = off;
      scene.addQuadSplit(q, kFacadePieceM);
    }
    // The front: doors, a shop sign, sometimes a poster or photograph.
    const int fe = side == 0 ? 2 : 0;
    const V2 f0 = c[static_cast<size_t>(fe)], f1 = c[static_cast<size_t>((fe + 1) % 4)];
    const V2 fu = (f1 - f0).normalized();
    const double fl = (f1 - f0).norm();
    const Vec3 nout(fu.y(), -fu.x(), 0);
    const int doors = fl > 14 ? 2 : 1;
    for (int k = 0; k < doors; ++k) {
      const double x = fl * (k + rng.uniform(0.25, 0.75)) / doors;
      const V2 p = f0 + x * fu;
      Quad door = posterQuad(at3(p, zr + 1.15), nout, 1.2, 2.3, tx.wood, n);
      door.origin.z() = zr - 0.05;
      door.edge_v = Vec3(0, 0, 2.35);
      randomMapping(door, 2.0 * o.texel_m, n, rng);
      door.albedo_gain = static_cast<float>(rng.uniform(0.35, 0.8));
      scene.addQuad(door);
      if (rng.chance(0.6)) {  // shop sign over the door
        const double w = std::min(fl - 1.0, rng.uniform(2.0, 4.5));
        const V2 sp = f0 + std::clamp(x, 0.5 * w + 0.2, fl - 0.5 * w - 0.2) * fu;
        Quad sign = posterQuad(at3(sp, zr + floor_m * 0.92), nout, w, rng.uniform(0.5, 0.8),
                               sign_tex[static_cast<size_t>(sign_i++ % kSigns)], ss);
        sign.origin += 0.02 * nout;
        scene.addQuad(sign);
      }
    }
    if (rng.chance(0.35)) {
      const V2 p = f0 + fl * rng.uniform(0.2, 0.8) * fu;
      addPoster(scene, tx, aspect, rng, at3(p, zr + 1.5) + 0.02 * nout, nout, rng.uniform(0.8, 1.3), n);
    }
  };
  auto addCar = [&](const V2& c, const V2& d, double zr) {
    const double ang = std::atan2(d.y(), d.x());
    const Mat3 R = Eigen::AngleAxisd(ang, Vec3::UnitZ()).toRotationMatrix();
    const Vec3 cl = R.transpose() * Vec3(c.x(), c.y(), zr);
    const int tex = tx.clutter[static_cast<size_t>(rng.integer(0, 2))];
    const float g = static_cast<float>(rng.uniform(0.25, 0.85));
    const double len = rng.uniform(3.9, 4.6), cab = rng.uniform(2.0, 2.6), back = rng.uniform(0.1, 0.5);
    scene.addBox(cl + Vec3(-0.45 * len, -0.8, 0.0), cl + Vec3(0.45 * len, 0.8, 0.3), tex, 4 * o.texel_m, rng.next(), true,
                 0.1f, 0.03f, R);
    scene.addBox(cl + Vec3(-0.5 * len, -0.9, 0.3), cl + Vec3(0.5 * len, 0.9, 0.95), tex, 2 * o.texel_m, rng.next(), true,
                 g, 0.05f, R);
    scene.addBox(cl + Vec3(-0.5 * cab - back, -0.78, 0.95), cl + Vec3(0.5 * cab - back, 0.78, rng.uniform(1.4, 1.55)), tex,
                 2 * o.texel_m, rng.next(), true, 0.3f * g, 0.02f, R);
  };
  auto addPole = [&](const V2& c, const V2& d, const V2& to_road, double zr, bool light) {
    const double h = light ? rng.uniform(6.5, 8.0) : rng.uniform(2.6, 3.2);
    scene.addBox(Vec3(c.x() - 0.08, c.y() - 0.08, zr), Vec3(c.x() + 0.08, c.y() + 0.08, zr + h), tx.clutter[0],
                 2 * o.texel_m, rng.next(), true, 0.3f, 0.25f);
    if (light) {  // arm and lamp head over the road edge
      const double ang = std::atan2(to_road.y(), to_road.x());
      const Mat3 R = Eigen::AngleAxisd(ang, Vec3::UnitZ()).toRotationMatrix();
      const Vec3 cl = R.transpose() * Vec3(c.x(), c.y(), zr + h);
      scene.addBox(cl + Vec3(0, -0.05, -0.1), cl + Vec3(1.6, 0.05, 0), tx.clutter[1], 2 * o.texel_m, rng.next(), false,
                   0.3f, 0.2f, R);
      scene.addBox(cl + Vec3(1.2, -0.15, -0.25), cl + Vec3(1.8, 0.15, -0.1), tx.lamp, 1.0, rng.next(), false, 0.f, 0.9f, R);
    } else {  // a sign facing the oncoming traffic
      const V2 sp = c - 0.1 * d;
      const double w = rng.uniform(0.5, 0.8);
      Quad sign = posterQuad(at3(sp, zr + h - 0.5 * w), Vec3(-d.x(), -d.y(), 0), w, w,
                             sign_tex[static_cast<size_t>(sign_i++ % kSigns)], ss);
      scene.addQuad(sign);
      Quad back = sign;  // the back of the sign
      back.origin = sign.origin + sign.edge_u + Vec3(d.x(), d.y(), 0) * 0.02;
      back.edge_u = -sign.edge_u;
      back.texture = tx.walls[0];
      randomMapping(back, o.texel_m * 2, n, rng);
      back.albedo_gain = 0.4f;
      scene.addQuad(back);
    }
  };
  for (size_t i = 0; i < S.size();) {
    if (!S[i].fresh) { ++i; continue; }
    size_t e = i;  // the run of new samples [i, e]
    while (e + 1 < S.size() && S[e + 1].fresh && S[e + 1].piece == S[i].piece) ++e;
    const double s_end = S[e].s;
    for (int side = 0; side < 2; ++side) {
      const double sg = side == 0 ? -1.0 : 1.0;
      // Buildings.
      double s = S[i].s + rng.uniform(0.0, 3.0);
      while (s + 6.0 <= s_end) {
        double w = rng.uniform(8.0, 20.0);
        bool done = false;
        for (int attempt = 0; attempt < 3 && !done; ++attempt, w *= 0.6) {
          if (w < 6.0) break;
          const double s1 = std::min(s + w, s_end);
          if (s1 - s < 6.0) break;
          const V2 p0 = posAt(i, s), p1 = posAt(i, s1);
          const double cl = (p1 - p0).norm();
          if (cl < 0.8 * (s1 - s)) continue;  // a tight bend: try shorter
          const V2 d = (p1 - p0) / cl, nl(-d.y(), d.x());
          const double depth = rng.uniform(9.0, 15.0);
          const double offs = (side == 0 ? kWalkRightM : kWalkLeftM) + rng.uniform(0.0, 0.6);
          const Rect r{0.5 * (p0 + p1) + sg * (offs + 0.5 * depth) * nl, d, 0.5 * cl, 0.5 * depth};
          if (!clearOfPath(r, kBuildingClearM) || !freeOfPlaced(r)) continue;
          place(r);
          addBuilding(r, side);
          s = s1 + (rng.chance(0.15) ? rng.uniform(2.0, 6.0) : 0.0);
          done = true;
        }
        if (!done) s += 2.0;
      }
      // Parked cars in the parking lane, some slots empty; poles on the sidewalk.
      const double lane = side == 0 ? -4.0 : 5.4;
      for (double sc = S[i].s + rng.uniform(0, 6); sc + 5 <= s_end; sc += rng.uniform(5.0, 7.0)) {
        if (!rng.chance(0.55)) continue;
        const V2 p0 = posAt(i, sc), p1 = posAt(i, sc + 4.5);
        if ((p1 - p0).norm() < 4.4) continue;  // bend
        const V2 d = (p1 - p0).normalized(), nl(-d.y(), d.x());
        const Rect r{0.5 * (p0 + p1) + lane * nl, d, 2.3, 0.95};
        if (!clearOfPath(r, kCarClearM) || !freeOfPlaced(r)) continue;
        place(r);
        addCar(r.c, side == 0 ? d : V2(-d), roadZ(r.c));
      }
      const double pole_lat = side == 0 ? -(kRoadRightM + 0.5) : kRoadLeftM + 0.5;
      for (double sp = S[i].s + rng.uniform(3, 20); sp + 1 <= s_end; sp += rng.uniform(18.0, 32.0)) {
        const V2 p0 = posAt(i, sp), p1 = posAt(i, sp + 1);
        if ((p1 - p0).norm() < 0.5) continue;
        const V2 d = (p1 - p0).normalized(), nl(-d.y(), d.x());
        const Rect r{p0 + pole_lat * nl, d, 0.1, 0.1};
        if (!clearOfPath(r, kPoleClearM) || !freeOfPlaced(r)) continue;
        place(r);
        const bool light = rng.chance(0.6);
        const V2 fwd = side == 0 ? d : V2(-d);  // direction of the traffic on that side
        addPole(r.c, fwd, -sg * nl, roadZ(r.c), light);
      }
    }
    i = e + 1;
  }

  // Corners and gaps: more buildings wherever they fit (the outsides of bends stay open otherwise).
  for (size_t i = 0; i < S.size(); i += 3) {
    if (!S[i].fresh) continue;
    for (int side = 0; side < 2; ++side) {
      const double sg = side == 0 ? -1.0 : 1.0;
      const V2 d = S[i].d, nl(-d.y(), d.x());
      const double w = rng.uniform(7.0, 14.0), depth = rng.uniform(8.0, 14.0);
      const double offs = (side == 0 ? kWalkRightM : kWalkLeftM) + rng.uniform(0.0, 4.0);
      const Rect r{S[i].p + sg * (offs + 0.5 * depth) * nl, d, 0.5 * w, 0.5 * depth};
      if (!clearOfPath(r, kBuildingClearM) || !freeOfPlaced(r)) continue;
      place(r);
      addBuilding(r, side);
    }
  }

  // --- Ground (10 cm below the lowest nearby road) in 8 m cells within 60 m of the path.
  {
    const double cell = 8.0, reach = 60.0;
    Hash2 done(cell);
    std::unordered_map<int64_t, double> node_z;
    auto nodeZ = [&](int64_t i, int64_t j) {
      const int64_t key = (i << 32) ^ (j & 0xffffffffLL);
      const auto it = node_z.find(key);
      if (it != node_z.end()) return it->second;
      const double z = groundAt(V2(i * cell, j * cell)) - 0.1;
      node_z[key] = z;
      return z;
    };
    std::vector<std::pair<int64_t, int64_t>> cells;
    {
      std::unordered_map<int64_t, char> seen;
      const int64_t r = static_cast<int64_t>(std::ceil(reach / cell));
      for (const Sample& q : S) {
        const int64_t ci = static_cast<int64_t>(std::floor(q.p.x() / cell)), cj = static_cast<int64_t>(std::floor(q.p.y() / cell));
        for (int64_t i = ci - r; i <= ci + r; ++i)
          for (int64_t j = cj - r; j <= cj + r; ++j) {
            const int64_t key = (i << 32) ^ (j & 0xffffffffLL);
            if (seen.count(key)) continue;
            const V2 mid((i + 0.5) * cell, (j + 0.5) * cell);
            if ((mid - q.p).norm() > reach) continue;
            seen[key] = 1;
            cells.emplace_back(i, j);
          }
      }
      std::sort(cells.begin(), cells.end());
    }
    for (const auto& [i, j] : cells) {
      const double z00 = nodeZ(i, j), z10 = nodeZ(i + 1, j), z01 = nodeZ(i, j + 1);
      // The plane through three nodes, lowered so that the fourth corner is not above its node
      // either (a parallelogram cannot follow all four).
      const double excess = std::max(0.0, z10 + z01 - z00 - nodeZ(i + 1, j + 1));
      Quad g;
      g.origin = Vec3(i * cell, j * cell, z00 - excess);
      g.edge_u = Vec3(cell, 0, z10 - z00);
      g.edge_v = Vec3(0, cell, z01 - z00);
      g.texture = ground_tex;
      g.surface = ground_surface;
      worldMapping(g, 8.0 / n);
      g.albedo_gain = 1.1f;
      g.albedo_offset = 0.1f;
      scene.addQuad(g);
    }
  }

  // --- Far walls (sky) and a far ground, a few large quads.
  {
    const double m = 600.0;
    const double X0 = lo.x() - m, X1 = hi.x() + m, Y0 = lo.y() - m, Y1 = hi.y() + m;
    const double Z0 = lo.z() - kCamHeightM - 30.0, Z1 = hi.z() + 450.0;
    auto sky = [&](V2 a, V2 b) {
      Quad q = wallQuad(a, b, Z0, Z1);
      q.texture = tx.walls[1];
      q.uv0 = V2(rng.uniform(0, n), rng.uniform(0, n));
      q.du = V2(q.edge_u.norm() / (2000.0 / n), 0);
      q.dv = V2(0, -q.edge_v.norm() / (2000.0 / n));
      q.albedo_gain = 0.25f;
      q.albedo_offset = 0.75f;
      scene.addQuad(q);
    };
    sky({X1, Y0}, {X0, Y0});
    sky({X0, Y1}, {X1, Y1});
    sky({X0, Y0}, {X0, Y1});
    sky({X1, Y1}, {X1, Y0});
    Quad f = flatQuad(X0, X1, Y0, Y1, lo.z() - kCamHeightM - 3.0, true);
    f.texture = ground_tex;
    worldMapping(f, 16.0 / n);
    f.albedo_gain = 0.5f;
    scene.addQuad(f);
  }

  // --- Daylight: strong ambient, a far sun and a weaker far sky light.
  const Vec3 centre = 0.5 * (lo + hi);
  const double far = 20000.0, falloff = 1.0 + 0.25 * far * far;
  scene.addLight({centre + far * Vec3(0.45, 0.3, 0.84).normalized(), 0.45 * falloff});
  scene.addLight({centre + far * Vec3(-0.5, -0.6, 0.6).normalized(), 0.15 * falloff});
  scene.setAmbient(0.65);
  // Far lights only: the shading is nearly constant over each surface, 1 m cells are plenty
  // (10 cm cells over km-sized far walls would need gigabytes).
  scene.lightmap_cell_m = 1.0;
  scene.layout = "path";
  scene.free_lo = lo;
  scene.free_hi = hi;
  scene.height = tallest;
}

}  // namespace dsmloop::synth::detail
