// Hot rendering loops: compiled with -O3 (results are identical: no fast-math).
#pragma GCC optimize("O3")
#include "dsmloop/synth/renderer.h"

#include <tbb/parallel_for.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <limits>
#include <map>
#include <array>
#include <memory>
#include <type_traits>

#include "dsmloop/util/options.h"
#include "rng.h"

namespace dsmloop::synth {

void RealismOptions::check() const {
  requireOption(std::isfinite(exposure) && exposure > 0, "realism.exposure", "must be > 0");
  requireOption(std::isfinite(ae_target) && ae_target > 0.02 && ae_target < 0.98, "realism.ae_target",
                "must be in (0.02, 0.98)");
  requireOption(std::isfinite(ae_speed) && ae_speed > 0 && ae_speed <= 1, "realism.ae_speed", "must be in (0, 1]");
  requireOption(std::isfinite(vignetting) && vignetting >= 0 && vignetting < 1, "realism.vignetting",
                "must be in [0, 1)");
  requireOption(std::isfinite(gamma) && gamma >= 0.2 && gamma <= 5, "realism.gamma", "must be in [0.2, 5]");
  requireOption(std::isfinite(noise_sigma) && noise_sigma >= 0 && noise_sigma <= 50, "realism.noise_sigma",
                "must be in [0, 50]");
  requireOption(motion_blur_samples >= 1 && motion_blur_samples <= 64, "realism.motion_blur_samples",
                "must be in [1, 64]");
  requireOption(std::isfinite(exposure_time_s) && exposure_time_s >= 0 && exposure_time_s <= 1,
                "realism.exposure_time_s", "must be in [0, 1]");
}

namespace {
constexpr int kTile = 8;

/// A quad expressed in the camera frame for one pose (floats for speed). What the culling reads
/// comes first, together (the regions' and tiles' tests touch one or two cache lines of it).
struct CamQuad {
  // bounding sphere as seen from the camera: unit direction and angular radius
  float dir[3];
  float cos_ext, sin_ext, ext;
  float near;  // lower bound of the distance from the camera to any point of the quad
  int id;
  // Unit normals of the 4 planes through the camera and the quad's edges, pointing inwards: a
  // ray hits the quad only if it is on the inner side of all four.
  float edge[4][3];
  bool contains_camera;
  float n[3];    // unit normal
  float on;      // o . n  (negative when the camera is in front)
  float o[3];    // origin
  float a[3];    // dual vector: s = (p - o) . a
  float b[3];    // dual vector: r = (p - o) . b
  float texels_per_m;
  // material
  float uv0[2], du[2], dv[2];
  float gain, offset;
  const Texture* tex;
  Scene::LightMapView lm;
};

inline float dot3(const float* a, const float* b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }

struct Sample {
  float t;
  int quad;  // the hit quad's record (index into this frame's CamQuads), -1: none
  float s, r, denom;
};

/// What the ray test needs of a candidate quad, packed contiguously per tile in test order.
struct Candidate {
  float near;
  float n[3], on;
  float o[3], a[3], b[3];
  int quad;  // its record
};

/// The nearest hit among a tile's candidates, and its position in the list (-1: none). Of hits at
/// the same distance the first in the list wins. `hint` (a position, -1: none) is tried first:
/// the hit of a neighbouring ray, which is usually this ray's too, so that every candidate nearer
/// in the list order but farther along the ray fails on its distance alone (on a wall split into
/// pieces, all pieces share the plane: without the hint each had its in-quad test until the
/// right one). Candidates are sorted by `near` (a lower bound of their distance), so the loop
/// stops as soon as no remaining candidate can be nearer than the best hit, or as near and first.
inline Sample castRay(const float* d, const Candidate* cand, int ncand, int hint, int* hit_k) {
  Sample best{std::numeric_limits<float>::infinity(), -1, 0, 0, 0};
  int best_k = ncand;
  auto test = [&](int k) {
    const Candidate& q = cand[k];
    const float denom = dot3(d, q.n);
    if (denom >= 0.f) return;
    const float t = q.on / denom;
    if (!(t > 0.f) || t > best.t || (t == best.t && k > best_k)) return;
    const float p[3] = {t * d[0] - q.o[0], t * d[1] - q.o[1], t * d[2] - q.o[2]};
    const float s = dot3(p, q.a);
    if (s < 0.f || s > 1.f) return;
    const float r = dot3(p, q.b);
    if (r < 0.f || r > 1.f) return;
    best = Sample{t, q.quad, s, r, denom};
    best_k = k;
  };
  if (hint >= 0 && hint < ncand) test(hint);
  for (int k = 0; k < ncand; ++k) {
    if (cand[k].near > best.t) break;
    if (k != hint) test(k);
  }
  *hit_k = best.quad >= 0 ? best_k : -1;
  return best;
}

/// log2 with a quadratic mantissa fit (error < 0.005; only used to pick mip levels).
inline float fastLog2(float x) {
  const uint32_t bits = std::bit_cast<uint32_t>(x);
  const int e = static_cast<int>((bits >> 23) & 255u) - 127;
  const float f = std::bit_cast<float>((bits & 0x7FFFFFu) | 0x3F800000u) - 1.f;  // mantissa - 1, [0, 1)
  return static_cast<float>(e) + f * (1.3465557f - 0.3465557f * f);
}

inline float lightAt(const Scene::LightMapView& lm, float s, float r) {
  const float x = std::min(std::max(s, 0.f), 1.f) * static_cast<float>(lm.nu);
  const float y = std::min(std::max(r, 0.f), 1.f) * static_cast<float>(lm.nv);
  const int x0 = std::min(static_cast<int>(x), lm.nu - 1), y0 = std::min(static_cast<int>(y), lm.nv - 1);
  const float ax = x - static_cast<float>(x0), ay = y - static_cast<float>(y0);
  const float* r0 = lm.v + static_cast<size_t>(y0) * (lm.nu + 1);
  const float* r1 = r0 + (lm.nu + 1);
  const float a = r0[x0] + ax * (r0[x0 + 1] - r0[x0]);
  const float b = r1[x0] + ax * (r1[x0 + 1] - r1[x0]);
  return a + ay * (b - a);
}

inline float shade(const CamQuad* quads, const Sample& h, float pixel_angle) {
  if (h.quad < 0) return 0.f;
  const CamQuad& q = quads[h.quad];
  // Footprint of the pixel on the surface in texels: isotropic compromise between the minor
  // (t * angle) and major (t * angle / cos) axes of the footprint ellipse.
  const float cosi = std::max(-h.denom, 0.02f);
  const float fp = h.t * pixel_angle * q.texels_per_m / std::sqrt(cosi);
  const float lod = fp > 1.f ? fastLog2(fp) : 0.f;
  const float u = q.uv0[0] + h.s * q.du[0] + h.r * q.dv[0];
  const float v = q.uv0[1] + h.s * q.du[1] + h.r * q.dv[1];
  const float albedo = q.offset + q.gain * q.tex->sample(u, v, lod);
  return albedo * lightAt(q.lm, h.s, h.r);
}
}  // namespace

Renderer::Tile Renderer::makeRegion(int x0, int y0, int x1, int y1) const {
  Tile t;
  t.x0 = x0;
  t.y0 = y0;
  t.x1 = x1;
  t.y1 = y1;
  Vec3 axis = Vec3::Zero();
  for (int y = y0; y < y1; ++y)
    for (int x = x0; x < x1; ++x) {
      const float* r = camera_.ray(x, y);
      axis += Vec3(r[0], r[1], r[2]);
    }
  axis.normalize();
  double max_angle = 0, max_pa = 0;
  for (int y = y0; y < y1; ++y)
    for (int x = x0; x < x1; ++x) {
      const float* r = camera_.ray(x, y);
      const double c = std::clamp(axis.dot(Vec3(r[0], r[1], r[2])), -1.0, 1.0);
      max_angle = std::max(max_angle, std::acos(c));
      max_pa = std::max(max_pa, static_cast<double>(camera_.pixelAngle(x, y)));
    }
  // Margin: one pixel (sub-pixel rays of edge antialiasing) plus float rounding.
  t.half = static_cast<float>(max_angle + max_pa + 1e-4);
  t.cos_half = std::cos(t.half);
  t.sin_half = std::sin(t.half);
  for (int i = 0; i < 3; ++i) t.axis[i] = static_cast<float>(axis[i]);
  return t;
}

namespace {
/// Sizes (pixels) of the culling regions between the whole image and the tiles, coarse to fine.
constexpr int kLevels[] = {128, 32, 16};
/// Cell size of the quad clusters (m): KITTI 00's street (67k quads) has about 1,800 of them.
constexpr double kClusterM = 16.0;
}  // namespace

Renderer::Renderer(const Scene& scene, const SynthCamera& camera) : scene_(scene), camera_(camera) {
  if (!scene.finalized()) throw InputError("synth renderer: scene is not finalized");
  const int w = camera.width(), h = camera.height();
  // Region (i, j) of size `size` lies inside region (i * size / up, ...) of size `up`.
  auto grid = [&](int size, int up) {
    std::vector<Tile> regions;
    const int nx = (w + size - 1) / size, ny = (h + size - 1) / size, upx = up > 0 ? (w + up - 1) / up : 0;
    for (int j = 0; j < ny; ++j)
      for (int i = 0; i < nx; ++i) {
        Tile t = makeRegion(i * size, j * size, std::min(w, (i + 1) * size), std::min(h, (j + 1) * size));
        t.parent = up > 0 ? (j * size / up) * upx + (i * size / up) : -1;
        regions.push_back(t);
      }
    return regions;
  };
  const int whole = std::max(w, h);
  levels_.push_back(grid(whole, 0));  // one region: the whole image
  int up = whole;
  for (int size : kLevels) {
    levels_.push_back(grid(size, up));
    up = size;
  }
  tiles_ = grid(kTile, up);

  // Clusters: the quads' bounding spheres (as the per-frame set-up computes them) by grid cell.
  const auto& quads = scene.quads();
  std::map<std::array<int64_t, 3>, size_t> cell_of;
  std::vector<std::vector<std::pair<Vec3, double>>> spheres;
  for (size_t i = 0; i < quads.size(); ++i) {
    const Quad& q = quads[i];
    const Vec3 centre = q.origin + 0.5 * (q.edge_u + q.edge_v);
    const double radius = 0.5 * std::max((q.edge_u + q.edge_v).norm(), (q.edge_u - q.edge_v).norm()) * 1.0001 + 1e-6;
    std::array<int64_t, 3> key;
    for (int k = 0; k < 3; ++k) key[k] = static_cast<int64_t>(std::floor(centre[k] / kClusterM));
    const auto [it, fresh] = cell_of.emplace(key, clusters_.size());
    if (fresh) {
      clusters_.emplace_back();
      spheres.emplace_back();
    }
    clusters_[it->second].quads.push_back(static_cast<int>(i));
    spheres[it->second].emplace_back(centre, radius);
  }
  for (size_t c = 0; c < clusters_.size(); ++c) {
    Vec3 lo = spheres[c].front().first, hi = lo;
    for (const auto& [p, r] : spheres[c]) {
      lo = lo.cwiseMin(p);
      hi = hi.cwiseMax(p);
    }
    Cluster& cl = clusters_[c];
    cl.centre = 0.5 * (lo + hi);
    cl.radius = 0;
    for (const auto& [p, r] : spheres[c]) cl.radius = std::max(cl.radius, (p - cl.centre).norm() + r);
    cl.radius = cl.radius * 1.001 + 1e-3;  // every quad's sphere well inside
  }
  surface_.resize(quads.size() + 1);
  surface_[0] = -1;
  for (size_t i = 0; i < quads.size(); ++i) surface_[i + 1] = quads[i].surface;
}

void Renderer::renderIrradiance(const SE3& T_world_cam, cv::Mat& irradiance, cv::Mat* depth,
                                cv::Mat* quad_id, bool edge_antialiasing) const {
  const int w = camera_.width(), h = camera_.height();
  irradiance.create(h, w, CV_32F);
  cv::Mat ids(h, w, CV_32S);
  cv::Mat tmat(h, w, CV_32F);
  cv::Mat hit_k(h, w, CV_32S);  // the hit's position in its tile's candidate list (-1: none)
  const SE3 T_cam_world = T_world_cam.inverse();
  const Mat3 R = T_cam_world.rotation();
  const auto& quads = scene_.quads();
  // Conservative: a quad that any (sub-)pixel ray of the region can hit passes.
  auto mayHit = [](const Tile& region, const CamQuad& q) {
    if (q.contains_camera) return true;
    // angle(axis, dir) <= half + ext  <=>  cos(angle) >= cos(half + ext)  (when half + ext < pi)
    const float cos_sum = region.cos_half * q.cos_ext - region.sin_half * q.sin_ext;
    const bool wide = region.half + q.ext >= 3.14159f;
    if (!wide && dot3(region.axis, q.dir) < cos_sum) return false;
    // The region's cone lies entirely outside one of the quad's edge planes (with a margin).
    for (int e = 0; e < 4; ++e)
      if (dot3(region.axis, q.edge[e]) < -region.sin_half - 1e-4f) return false;
    return true;
  };
  // Quad i in the camera frame, in two steps: what the image's cone test needs (false: the quad
  // faces away or lies outside the image's cone), then the rest.
  const Tile& image = levels_.front().front();
  // `test_only`: only the answer is needed (the edge planes are computed only when the cone test
  // passes: the answer is the same).
  auto cullPart = [&](size_t i, CamQuad& c, bool test_only) {
    const Quad& q = quads[i];
    const Vec3 n = R * q.normal();
    const Vec3 o = T_cam_world * q.origin;
    if (!(o.dot(n) < 0)) return false;  // the camera is behind it: invisible
    const Vec3 eu = R * q.edge_u, ev = R * q.edge_v;
    const Vec3 centre = o + 0.5 * (eu + ev);
    const double radius = 0.5 * std::max((q.edge_u + q.edge_v).norm(), (q.edge_u - q.edge_v).norm()) * 1.0001 + 1e-6;
    const double dist = centre.norm();
    c.contains_camera = dist <= radius;
    // Lower bounds of the distance to any point of the quad: its bounding sphere's, and its
    // plane's (which keeps huge far quads, such as a sky, at the end of the lists).
    c.near = static_cast<float>(std::max({0.0, dist - radius, std::abs(o.dot(n))}));
    if (!c.contains_camera) {
      const Vec3 u = centre / dist;
      const double ext = std::asin(radius / dist);
      for (int k = 0; k < 3; ++k) c.dir[k] = static_cast<float>(u[k]);
      c.cos_ext = static_cast<float>(std::cos(ext));
      c.sin_ext = static_cast<float>(std::sin(ext));
      c.ext = static_cast<float>(ext);
      if (test_only) {
        const float cos_sum = image.cos_half * c.cos_ext - image.sin_half * c.sin_ext;
        if (image.half + c.ext < 3.14159f && dot3(image.axis, c.dir) < cos_sum) return false;
      }
    }
    const Vec3 p[4] = {o, o + eu, o + eu + ev, o + ev};
    for (int e = 0; e < 4; ++e) {
      Vec3 m = p[e].cross(p[(e + 1) % 4]);
      const double len = m.norm();
      m = len > 1e-12 ? Vec3(m / len) : Vec3::Zero();
      if (m.dot(centre) < 0) m = -m;
      for (int k = 0; k < 3; ++k) c.edge[e][k] = static_cast<float>(m[k]);
    }
    return mayHit(image, c);
  };
  auto restPart = [&](size_t i, CamQuad& c) {
    const Quad& q = quads[i];
    const Vec3 nw = q.edge_u.cross(q.edge_v);
    const double area = nw.norm();
    const Vec3 nnw = nw / area;
    const Vec3 n = R * nnw;
    const Vec3 o = T_cam_world * q.origin;
    const Vec3 a = R * (q.edge_v.cross(nnw) / area);
    const Vec3 b = R * (nnw.cross(q.edge_u) / area);
    for (int k = 0; k < 3; ++k) {
      c.n[k] = static_cast<float>(n[k]);
      c.o[k] = static_cast<float>(o[k]);
      c.a[k] = static_cast<float>(a[k]);
      c.b[k] = static_cast<float>(b[k]);
    }
    c.on = static_cast<float>(o.dot(n));
    for (int k = 0; k < 2; ++k) {
      c.uv0[k] = static_cast<float>(q.uv0[k]);
      c.du[k] = static_cast<float>(q.du[k]);
      c.dv[k] = static_cast<float>(q.dv[k]);
    }
    c.gain = q.albedo_gain;
    c.offset = q.albedo_offset;
    c.tex = &scene_.textures()[static_cast<size_t>(q.texture)];
    c.lm = scene_.lightMap(static_cast<int>(i));
    c.id = static_cast<int>(i);
    c.texels_per_m = static_cast<float>(std::sqrt(q.du.norm() / q.edge_u.norm() * q.dv.norm() / q.edge_v.norm()));
  };
  // Only the quads in view get a record (a scene of 67k quads has a few thousand in view), made
  // per cluster and gathered in cluster order; the tiles' lists are sorted with ties broken by
  // quad id, so the record order changes nothing. Clusters outside the image's cone are skipped
  // whole (with a margin of 1 mrad, far above the float rounding of the quads' own test: a quad
  // of a skipped cluster fails that test).
  const Vec3 image_axis(image.axis[0], image.axis[1], image.axis[2]);
  const double image_half = static_cast<double>(image.half) + 1e-3;
  static_assert(std::is_trivially_default_constructible_v<CamQuad>);
  std::vector<std::vector<CamQuad>> found(clusters_.size());
  tbb::parallel_for(size_t{0}, clusters_.size(), [&](size_t ci) {
    const Cluster& cl = clusters_[ci];
    const Vec3 centre = T_cam_world * cl.centre;
    const double dist = centre.norm();
    if (dist > cl.radius) {
      const double ext = std::asin(cl.radius / dist);
      const double angle = std::acos(std::clamp(image_axis.dot(centre) / dist, -1.0, 1.0));
      if (image_half + ext < M_PI && angle > image_half + ext) return;
    }
    CamQuad c;
    for (int i : cl.quads)
      if (cullPart(static_cast<size_t>(i), c, true)) {
        restPart(static_cast<size_t>(i), c);
        found[ci].push_back(c);
      }
  });
  std::vector<size_t> first(clusters_.size() + 1, 0);
  for (size_t ci = 0; ci < clusters_.size(); ++ci) first[ci + 1] = first[ci] + found[ci].size();
  const size_t n_view = first.back();
  const std::unique_ptr<CamQuad[]> cq(new CamQuad[std::max<size_t>(1, n_view)]);  // not zeroed
  tbb::parallel_for(size_t{0}, clusters_.size(), [&](size_t ci) {
    std::copy(found[ci].begin(), found[ci].end(), cq.get() + first[ci]);
  });
  std::vector<int> front(n_view);  // records of the quads in view
  for (size_t k = 0; k < front.size(); ++k) front[k] = static_cast<int>(k);

  const int ntiles = static_cast<int>(tiles_.size());
  std::vector<std::vector<Candidate>> packed(static_cast<size_t>(ntiles));
  const CamQuad* Q = cq.get();
  auto cull = [&](const Tile& region, const std::vector<int>& in, std::vector<int>& out) {
    out.reserve(in.size());
    for (int qi : in)
      if (mayHit(region, Q[qi])) out.push_back(qi);
  };
  std::vector<std::vector<int>> upper{front};  // the lists of the level above
  for (size_t l = 1; l < levels_.size(); ++l) {  // level 0, the whole image, is done
    const std::vector<Tile>& level = levels_[l];
    std::vector<std::vector<int>> lists(level.size());
    tbb::parallel_for(size_t{0}, level.size(), [&](size_t r) {
      const Tile& region = level[r];
      cull(region, upper[static_cast<size_t>(std::max(0, region.parent))], lists[r]);
    });
    upper = std::move(lists);
  }
  tbb::parallel_for(0, ntiles, [&](int ti) {
    const Tile& tile = tiles_[static_cast<size_t>(ti)];
    // The tile's candidates, nearest first (ties by quad id: deterministic), sorted by value.
    struct Key {
      float near;
      int id, rec;
    };
    thread_local std::vector<Key> keys;  // reused
    keys.clear();
    for (int qi : upper[static_cast<size_t>(tile.parent)])
      if (mayHit(tile, Q[qi])) keys.push_back({Q[qi].near, Q[qi].id, qi});
    std::sort(keys.begin(), keys.end(),
              [](const Key& a, const Key& b) { return a.near < b.near || (a.near == b.near && a.id < b.id); });
    std::vector<Candidate>& pc = packed[static_cast<size_t>(ti)];
    pc.reserve(keys.size());
    for (const Key& key : keys) {
      const CamQuad& q = Q[key.rec];
      Candidate c;  // every field set (a zeroed list cost a memset of ~9 MB a frame)
      c.near = q.near;
      c.on = q.on;
      for (int k = 0; k < 3; ++k) {
        c.n[k] = q.n[k];
        c.o[k] = q.o[k];
        c.a[k] = q.a[k];
        c.b[k] = q.b[k];
      }
      c.quad = key.rec;
      pc.push_back(c);
    }
    const Candidate* C = pc.data();
    const int nc = static_cast<int>(pc.size());
    int hint = -1;  // the last hit of the tile (the pixel to the left, or above at a row's start)
    for (int y = tile.y0; y < tile.y1; ++y) {
      float* irr = irradiance.ptr<float>(y);
      int* id = ids.ptr<int>(y);
      float* tt = tmat.ptr<float>(y);
      int* hk = hit_k.ptr<int>(y);
      for (int x = tile.x0; x < tile.x1; ++x) {
        const float* d = camera_.ray(x, y);
        const Sample s = castRay(d, C, nc, hint, &hk[x]);
        if (hk[x] >= 0) hint = hk[x];
        irr[x] = shade(Q, s, camera_.pixelAngle(x, y));
        id[x] = s.quad >= 0 ? Q[s.quad].id : -1;
        tt[x] = s.quad >= 0 ? s.t * d[2] : 0.f;
      }
    }
  });

  if (edge_antialiasing) {
    // Pixels whose 4-neighbours see another quad: average 4 rotated-grid sub-pixel rays.
    static const float kOff[4][2] = {{0.125f, 0.375f}, {0.375f, -0.125f}, {-0.125f, -0.375f}, {-0.375f, 0.125f}};
    // Pieces of one split surface meet without an edge: compare surfaces, not quads.
    const int* surf = surface_.data() + 1;  // surf[-1] = -1 (no hit)
    cv::Mat out = irradiance.clone();
    tbb::parallel_for(0, ntiles, [&](int ti) {
      const Tile& tile = tiles_[static_cast<size_t>(ti)];
      const Candidate* C = packed[static_cast<size_t>(ti)].data();
      const int nc = static_cast<int>(packed[static_cast<size_t>(ti)].size());
      for (int y = tile.y0; y < tile.y1; ++y) {
        const int* id = ids.ptr<int>(y);
        const int* hk = hit_k.ptr<int>(y);
        const int* up = ids.ptr<int>(std::max(0, y - 1));
        const int* dn = ids.ptr<int>(std::min(h - 1, y + 1));
        float* o = out.ptr<float>(y);
        for (int x = tile.x0; x < tile.x1; ++x) {
          const int c = surf[id[x]];
          if (surf[up[x]] == c && surf[dn[x]] == c && surf[id[std::max(0, x - 1)]] == c &&
              surf[id[std::min(w - 1, x + 1)]] == c)
            continue;
          float acc = 0.f;
          for (const auto& off : kOff) {
            // Sub-pixel ray by bilinear interpolation of the ray table (the distortion is smooth).
            const float fx = std::clamp(x + off[0], 0.f, static_cast<float>(w - 1));
            const float fy = std::clamp(y + off[1], 0.f, static_cast<float>(h - 1));
            const int x0 = std::min(static_cast<int>(fx), w - 2), y0 = std::min(static_cast<int>(fy), h - 2);
            const float ax = fx - x0, ay = fy - y0;
            const float* r00 = camera_.ray(x0, y0);
            const float* r10 = camera_.ray(x0 + 1, y0);
            const float* r01 = camera_.ray(x0, y0 + 1);
            const float* r11 = camera_.ray(x0 + 1, y0 + 1);
            float d[3];
            for (int k = 0; k < 3; ++k)
              d[k] = (1 - ay) * ((1 - ax) * r00[k] + ax * r10[k]) + ay * ((1 - ax) * r01[k] + ax * r11[k]);
            const float inv = 1.f / std::sqrt(dot3(d, d));
            for (float& e : d) e *= inv;
            int k_sub;
            const Sample s = castRay(d, C, nc, hk[x], &k_sub);
            acc += shade(Q, s, camera_.pixelAngle(x, y));
          }
          o[x] = 0.25f * acc;
        }
      }
    });
    irradiance = out;
  }
  if (depth) *depth = tmat;
  if (quad_id) *quad_id = ids;
}

cv::Mat Renderer::vignette(double strength) const {
  const int w = camera_.width(), h = camera_.height();
  cv::Mat v(h, w, CV_32F);
  const double cx = camera_.options().cx, cy = camera_.options().cy;
  const double rmax2 = std::max({cx * cx + cy * cy, (w - 1 - cx) * (w - 1 - cx) + cy * cy,
                                 cx * cx + (h - 1 - cy) * (h - 1 - cy),
                                 (w - 1 - cx) * (w - 1 - cx) + (h - 1 - cy) * (h - 1 - cy)});
  for (int y = 0; y < h; ++y) {
    float* p = v.ptr<float>(y);
    for (int x = 0; x < w; ++x) {
      const double r2 = ((x - cx) * (x - cx) + (y - cy) * (y - cy)) / rmax2;
      p[x] = static_cast<float>(1.0 - strength * (0.6 * r2 + 0.4 * r2 * r2));
    }
  }
  return v;
}

cv::Mat Renderer::formImage(const cv::Mat& irradiance, const RealismOptions& re, double exposure,
                            uint64_t noise_seed) const {
  const int w = irradiance.cols, h = irradiance.rows;
  cv::Mat img(h, w, CV_8U);
  cv::Mat vig;
  if (re.vignetting > 0) vig = vignette(re.vignetting);
  const bool linear = re.gamma == 1.0;
  const float inv_gamma = static_cast<float>(1.0 / re.gamma);
  tbb::parallel_for(0, h, [&](int y) {
    Rng rng(Rng::mix(noise_seed, static_cast<uint64_t>(y)));
    const float* e = irradiance.ptr<float>(y);
    const float* v = vig.empty() ? nullptr : vig.ptr<float>(y);
    uint8_t* out = img.ptr<uint8_t>(y);
    for (int x = 0; x < w; ++x) {
      float b = static_cast<float>(exposure) * e[x] * (v ? v[x] : 1.f);
      b = std::clamp(b, 0.f, 1.f);
      if (!linear) b = std::pow(b, inv_gamma);
      float g = 255.f * b;
      if (re.noise_sigma > 0) g += static_cast<float>(re.noise_sigma * rng.normal());
      out[x] = static_cast<uint8_t>(std::clamp(g, 0.f, 255.f) + 0.5f);  // round half up (g >= 0)
    }
  });
  return img;
}

RenderedFrame Renderer::render(const SE3& T_world_cam, const RealismOptions& re, double exposure,
                               uint64_t noise_seed, const std::vector<SE3>& blur_poses) const {
  RenderedFrame f;
  renderIrradiance(T_world_cam, f.irradiance, &f.depth, &f.quad_id, re.edge_antialiasing);
  if (!blur_poses.empty()) {
    cv::Mat acc(f.irradiance.size(), CV_32F, cv::Scalar(0));
    cv::Mat irr;
    for (const SE3& T : blur_poses) {
      renderIrradiance(T, irr, nullptr, nullptr, re.edge_antialiasing);
      acc += irr;
    }
    f.irradiance = acc / static_cast<double>(blur_poses.size());
  }
  f.exposure = exposure;
  f.image = formImage(f.irradiance, re, exposure, noise_seed);
  return f;
}

RenderedFrame Renderer::render(const SE3& T_world_cam) const {
  return render(T_world_cam, RealismOptions{}, 1.0, 0);
}

}  // namespace dsmloop::synth
