// The hall: a furnished hall sized to a camera path, so that recorded trajectories (EuRoC's Vicon
// room and machine hall flights) run at their true size. Walls, floor and ceiling stand
// `margin_m` beyond the path's bounding box; shelves, cabinets and crates stand along the walls;
// pillars, crate stacks and tables stand inside wherever they keep `clearance_m` from every
// camera position, so the camera sees texture at several depths. Large surfaces are made of
// panels, each with its own texture offset, so that no two places of a wall look the same.
#include <algorithm>
#include <cmath>

#include "dsmloop/util/error.h"
#include "scene_parts.h"

namespace dsmloop::synth::detail {

namespace {

struct Box {
  Vec3 lo, hi;
};

/// Distance from p to the axis-aligned box (0 inside).
double boxDistance(const Vec3& p, const Box& b) {
  const Vec3 d = (b.lo - p).cwiseMax(p - b.hi).cwiseMax(Vec3::Zero());
  return d.norm();
}

bool overlaps(const Box& a, const Box& b, double gap) {
  for (int k = 0; k < 2; ++k)
    if (a.hi[k] + gap <= b.lo[k] || b.hi[k] + gap <= a.lo[k]) return false;
  return true;
}

/// The camera positions of the path, thinned to one every few centimetres (the distance tests
/// stay exact to that much, which the placement margin covers).
std::vector<Vec3> pathPoints(const std::vector<SE3>& path, double step_m) {
  std::vector<Vec3> pts;
  for (const SE3& T : path)
    if (pts.empty() || (T.translation() - pts.back()).norm() >= step_m) pts.push_back(T.translation());
  if ((path.back().translation() - pts.back()).norm() > 0) pts.push_back(path.back().translation());
  return pts;
}

double pathDistance(const std::vector<Vec3>& pts, const Box& b) {
  double d = std::numeric_limits<double>::infinity();
  for (const Vec3& p : pts) d = std::min(d, boxDistance(p, b));
  return d;
}

}  // namespace

void buildHall(Scene& scene, const SceneOptions& o, uint64_t seed, const std::vector<SE3>& path) {
  std::vector<double> aspect;
  const SceneTextures tx = makeTextures(scene, o, seed, &aspect);
  Rng rng(Rng::mix(seed, 31));
  const int n = o.texture_size;
  Vec3 lo = path.front().translation(), hi = lo;
  for (const SE3& T : path) {
    lo = lo.cwiseMin(T.translation());
    hi = hi.cwiseMax(T.translation());
  }
  const double m = o.margin_m;
  const double below = std::max(o.clearance_m + 0.3, std::min(m, 1.3));  // floor under the lowest camera
  const double above = std::max(o.clearance_m + 0.3, std::min(m, 1.8));  // ceiling over the highest
  const double X0 = lo.x() - m, X1 = hi.x() + m, Y0 = lo.y() - m, Y1 = hi.y() + m;
  const double Z0 = lo.z() - below, Z1 = hi.z() + above, H = Z1 - Z0;
  if ((X1 - X0) * (Y1 - Y0) > 1e5)
    throw InputError("scene hall: the path spans " + std::to_string(static_cast<int>(hi.x() - lo.x())) + " x " +
                     std::to_string(static_cast<int>(hi.y() - lo.y())) + " m; a hall is meant for rooms and halls");
  // Placement keeps a margin over the clearance: the thinned path is exact to 5 cm.
  const double keep = o.clearance_m + 0.15;
  const std::vector<Vec3> pts = pathPoints(path, 0.05);

  // Walls in panels of about 4 m, each with its own texture and offset, upright.
  const double panel = 4.0;
  auto wall = [&](Eigen::Vector2d a, Eigen::Vector2d b) {
    const double len = (b - a).norm();
    const int k = std::max(1, static_cast<int>(std::round(len / panel)));
    for (int i = 0; i < k; ++i) {
      Quad q = wallQuad(a + (b - a) * (static_cast<double>(i) / k), a + (b - a) * (static_cast<double>(i + 1) / k), Z0, Z1);
      q.texture = tx.walls[static_cast<size_t>(rng.integer(0, 2))];
      q.uv0 = Eigen::Vector2d(rng.uniform(0, n), rng.uniform(0, n));
      q.du = Eigen::Vector2d(q.edge_u.norm() / o.texel_m, 0);
      q.dv = Eigen::Vector2d(0, -q.edge_v.norm() / o.texel_m);
      q.albedo_gain = static_cast<float>(rng.uniform(0.8, 1.1));
      scene.addQuadSplit(q, kPieceM);
    }
  };
  wall({X1, Y0}, {X0, Y0});  // south, facing +y
  wall({X0, Y1}, {X1, Y1});  // north, facing -y
  wall({X0, Y0}, {X0, Y1});  // west, facing +x
  wall({X1, Y1}, {X1, Y0});  // east, facing -x
  // Floor and ceiling in 4 m panels (random offsets and quarter turns).
  const int px = std::max(1, static_cast<int>(std::round((X1 - X0) / panel)));
  const int py = std::max(1, static_cast<int>(std::round((Y1 - Y0) / panel)));
  for (int i = 0; i < px; ++i)
    for (int j = 0; j < py; ++j) {
      const double x0 = X0 + (X1 - X0) * i / px, x1 = X0 + (X1 - X0) * (i + 1) / px;
      const double y0 = Y0 + (Y1 - Y0) * j / py, y1 = Y0 + (Y1 - Y0) * (j + 1) / py;
      Quad f = flatQuad(x0, x1, y0, y1, Z0, true);
      f.texture = tx.floor;
      randomMapping(f, o.texel_m * 1.5, n, rng);
      scene.addQuadSplit(f, kPieceM);
      Quad c = flatQuad(x0, x1, y0, y1, Z1, false);
      c.texture = tx.ceiling;
      randomMapping(c, o.texel_m * 1.5, n, rng);
      scene.addQuadSplit(c, kPieceM);
    }

  std::vector<Box> placed;
  auto tryBox = [&](const Box& b, double gap) {
    if (b.lo.x() < X0 - 1e-9 || b.hi.x() > X1 + 1e-9 || b.lo.y() < Y0 - 1e-9 || b.hi.y() > Y1 + 1e-9) return false;
    for (const Box& p : placed)
      if (overlaps(b, p, gap)) return false;
    if (pathDistance(pts, b) < keep) return false;
    placed.push_back(b);
    return true;
  };
  auto texFor = [&]() {
    const int r = rng.integer(0, 3);
    return r == 3 ? tx.wood : tx.clutter[static_cast<size_t>(r)];
  };
  auto addBox = [&](const Box& b, int tex) {
    scene.addBox(b.lo, b.hi, tex, o.texel_m, rng.next(), true, static_cast<float>(rng.uniform(0.6, 1.0)),
                 static_cast<float>(rng.uniform(0.0, 0.1)));
  };

  // Along the walls: shelves, cabinets and stacked crates, with gaps between them.
  const double perimeter = 2 * ((X1 - X0) + (Y1 - Y0));
  const int along = static_cast<int>(perimeter / 2.2);
  for (int i = 0; i < along * 3 && static_cast<int>(placed.size()) < along; ++i) {
    const int side = rng.integer(0, 3);
    const double w = rng.uniform(0.6, 2.4), d = rng.uniform(0.35, 0.8), h = rng.uniform(0.5, std::min(3.2, H - 0.3));
    Box b;
    if (side < 2) {  // south / north wall
      const double x = rng.uniform(X0 + 0.02, X1 - w - 0.02);
      const double y = side == 0 ? Y0 + 0.02 : Y1 - 0.02 - d;
      b = {Vec3(x, y, Z0), Vec3(x + w, y + d, Z0 + h)};
    } else {  // west / east wall
      const double y = rng.uniform(Y0 + 0.02, Y1 - w - 0.02);
      const double x = side == 2 ? X0 + 0.02 : X1 - 0.02 - d;
      b = {Vec3(x, y, Z0), Vec3(x + d, y + w, Z0 + h)};
    }
    if (!tryBox(b, 0.3)) continue;
    addBox(b, texFor());
    // Sometimes a second crate on top.
    if (rng.chance(0.35) && h < H - 1.2) {
      const double s = rng.uniform(0.4, 0.8);
      const Vec3 c = 0.5 * (b.lo + b.hi);
      const Vec3 half(0.5 * s * (b.hi.x() - b.lo.x()), 0.5 * s * (b.hi.y() - b.lo.y()), 0);
      const Box top{Vec3(c.x() - half.x(), c.y() - half.y(), b.hi.z()),
                    Vec3(c.x() + half.x(), c.y() + half.y(), b.hi.z() + rng.uniform(0.25, 0.6))};
      if (pathDistance(pts, top) >= keep) addBox(top, texFor());
    }
  }
  // Inside: pillars, crate stacks and tables wherever they keep clear of the path.
  const int inside = std::max(4, static_cast<int>((X1 - X0) * (Y1 - Y0) / 10.0));
  int made = 0;
  for (int i = 0; i < inside * 8 && made < inside; ++i) {
    const int kind = rng.integer(0, 2);
    const Vec3 c(rng.uniform(X0 + 0.5, X1 - 0.5), rng.uniform(Y0 + 0.5, Y1 - 0.5), Z0);
    Box b;
    if (kind == 0) {  // pillar, floor to ceiling
      const double s = rng.uniform(0.25, 0.45);
      b = {Vec3(c.x() - s, c.y() - s, Z0), Vec3(c.x() + s, c.y() + s, Z1)};
    } else if (kind == 1) {  // crate stack
      const double sx = rng.uniform(0.3, 0.8), sy = rng.uniform(0.3, 0.8);
      b = {Vec3(c.x() - sx, c.y() - sy, Z0), Vec3(c.x() + sx, c.y() + sy, Z0 + rng.uniform(0.4, std::min(2.2, H - 0.5)))};
    } else {  // table
      const double sx = rng.uniform(0.4, 1.0), sy = rng.uniform(0.3, 0.6);
      b = {Vec3(c.x() - sx, c.y() - sy, Z0), Vec3(c.x() + sx, c.y() + sy, Z0 + rng.uniform(0.7, 0.9))};
    }
    if (!tryBox(b, 0.4)) continue;
    ++made;
    if (kind == 0) {
      addBox(b, tx.clutter[static_cast<size_t>(rng.integer(0, 2))]);
    } else if (kind == 1) {
      // Two or three crates of decreasing size.
      const int k = rng.integer(1, 3);
      double z = Z0, shrink = 1.0;
      const Vec3 mid = 0.5 * (b.lo + b.hi), half = 0.5 * (b.hi - b.lo);
      const double dz = (b.hi.z() - b.lo.z()) / k;
      for (int j = 0; j < k; ++j, z += dz, shrink *= rng.uniform(0.7, 0.95))
        addBox({Vec3(mid.x() - shrink * half.x(), mid.y() - shrink * half.y(), z),
                Vec3(mid.x() + shrink * half.x(), mid.y() + shrink * half.y(), z + dz)},
               texFor());
    } else {
      const double top = b.hi.z();
      addBox({Vec3(b.lo.x(), b.lo.y(), top - 0.05), b.hi}, tx.wood);  // table top
      const double l = 0.05;
      for (int cx = 0; cx < 2; ++cx)
        for (int cy = 0; cy < 2; ++cy) {
          const double x = cx ? b.hi.x() - l : b.lo.x(), y = cy ? b.hi.y() - l : b.lo.y();
          addBox({Vec3(x, y, Z0), Vec3(x + l, y + l, top - 0.05)}, tx.wood);
        }
      if (rng.chance(0.7)) {  // something on the table
        const Vec3 mid = 0.5 * (b.lo + b.hi);
        const double s = rng.uniform(0.1, 0.25);
        const Box thing{Vec3(mid.x() - s, mid.y() - s, top), Vec3(mid.x() + s, mid.y() + s, top + rng.uniform(0.1, 0.4))};
        if (pathDistance(pts, thing) >= keep) addBox(thing, texFor());
      }
    }
  }
  // Posters on the walls, about one every 3 m, at 1.3-2.3 m above the floor.
  auto posters = [&](Eigen::Vector2d a, Eigen::Vector2d b, const Vec3& normal) {
    const double len = (b - a).norm();
    const int k = std::max(1, static_cast<int>(len / 3.0));
    for (int i = 0; i < k; ++i) {
      const double s = (i + rng.uniform(0.25, 0.75)) / k;
      const Eigen::Vector2d p = a + s * (b - a);
      const double h = rng.uniform(0.5, 1.1);
      addPoster(scene, tx, aspect, rng, Vec3(p.x(), p.y(), Z0 + rng.uniform(1.3, std::max(1.4, std::min(2.3, H - 0.8)))),
                normal, h, n);
    }
  };
  posters({X0 + 0.6, Y0}, {X1 - 0.6, Y0}, Vec3::UnitY());
  posters({X0 + 0.6, Y1}, {X1 - 0.6, Y1}, -Vec3::UnitY());
  posters({X0, Y0 + 0.6}, {X0, Y1 - 0.6}, Vec3::UnitX());
  posters({X1, Y0 + 0.6}, {X1, Y1 - 0.6}, -Vec3::UnitX());
  // Lamps (luminous panels) and lights in a grid under the ceiling. Their intensity is set so
  // that the surfaces' mean shading is that of the room scene (about 1), whatever the hall's
  // size: measured with unit lights on a probe scene at the surfaces' centres, area-weighted.
  const double spacing = 4.0, ambient = 0.3, mean_shading = 0.8;
  const int lx = std::max(1, static_cast<int>(std::round((X1 - X0) / spacing)));
  const int ly = std::max(1, static_cast<int>(std::round((Y1 - Y0) / spacing)));
  std::vector<PointLight> lights;
  for (int i = 0; i < lx; ++i)
    for (int j = 0; j < ly; ++j) {
      const double x = X0 + (X1 - X0) * (i + 0.5) / lx, y = Y0 + (Y1 - Y0) * (j + 0.5) / ly;
      Quad lamp = flatQuad(x - 0.4, x + 0.4, y - 0.15, y + 0.15, Z1 - 0.01, false);
      lamp.texture = tx.lamp;
      lamp.albedo_gain = 0.f;
      lamp.albedo_offset = 2.5f;
      scene.addQuad(lamp);
      lights.push_back({Vec3(x, y, Z1 - 0.3), rng.uniform(0.8, 1.2)});
    }
  Scene probe;
  for (const PointLight& l : lights) probe.addLight(l);
  probe.setAmbient(0);
  double lit = 0, area = 0;
  for (const Quad& q : scene.quads()) {
    const double a = q.edge_u.cross(q.edge_v).norm();
    lit += a * probe.shadingAt(q.point(0.5, 0.5), q.normal());
    area += a;
  }
  const double gain = lit > 0 ? (mean_shading - ambient) * area / lit : 1.0;
  for (PointLight l : lights) {
    l.intensity *= gain;
    scene.addLight(l);
  }
  scene.setAmbient(ambient);
  scene.layout = "path";
  scene.free_lo = lo;
  scene.free_hi = hi;
  scene.height = H;
}

}  // namespace dsmloop::synth::detail
