#include "dsmloop/loop/direct_loop_refine.h"

#include <algorithm>
#include <cmath>

#include "dsmloop/image/pyramid.h"

namespace dsmloop {

namespace {

constexpr double kRadToDeg = 180.0 / M_PI;

double angleDeg(const Quat& a, const Quat& b) { return so3Log(a * b.conjugate()).norm() * kRadToDeg; }

double median(std::vector<double> v) {
  if (v.empty()) return 0;
  const auto mid = v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2);
  std::nth_element(v.begin(), mid, v.end());
  return *mid;
}

bool validSide(const DirectLoopSide& s) {
  return s.camera.fx > 0 && s.camera.fy > 0 && s.camera.width > 0 && s.camera.height > 0 && !s.image.empty() &&
         s.image.channels() == 1 && s.image.cols == s.camera.width && s.image.rows == s.camera.height && s.points.size() >= 10;
}

/// Index of a side's points by pixel: for a pixel, the point nearest to it within `radius`.
class PointGrid {
 public:
  PointGrid(const DirectLoopSide& s) : w_(s.camera.width), h_(s.camera.height), cell_(static_cast<size_t>(w_) * h_, -1), side_(s) {
    for (size_t i = 0; i < s.points.size(); ++i) {
      const int x = static_cast<int>(std::lround(s.points[i].u)), y = static_cast<int>(std::lround(s.points[i].v));
      if (x >= 0 && y >= 0 && x < w_ && y < h_ && s.points[i].idepth > 0) cell_[static_cast<size_t>(y) * w_ + x] = static_cast<int>(i);
    }
  }
  int nearest(const Vec2& px, double radius) const {
    const int r = static_cast<int>(std::ceil(radius));
    const int cx = static_cast<int>(std::lround(px.x())), cy = static_cast<int>(std::lround(px.y()));
    int best = -1;
    double best_d2 = radius * radius;
    for (int y = std::max(0, cy - r); y <= std::min(h_ - 1, cy + r); ++y)
      for (int x = std::max(0, cx - r); x <= std::min(w_ - 1, cx + r); ++x) {
        const int i = cell_[static_cast<size_t>(y) * w_ + x];
        if (i < 0) continue;
        const ReferencePoint& p = side_.points[static_cast<size_t>(i)];
        const double d2 = (Vec2(p.u, p.v) - px).squaredNorm();
        if (d2 <= best_d2) {
          best_d2 = d2;
          best = i;
        }
      }
    return best;
  }

 private:
  int w_, h_;
  std::vector<int> cell_;
  const DirectLoopSide& side_;
};

}  // namespace

void DirectLoopOptions::check() const {
  tracker.check();
  requireOption(min_explained >= 0 && min_explained <= 1, "loop.direct.min_explained", "must be in [0, 1]");
  requireOption(max_rotation_disagreement_deg > 0, "loop.direct.max_rotation_disagreement_deg", "must be > 0");
  requireOption(max_direction_disagreement_deg > 0, "loop.direct.max_direction_disagreement_deg", "must be > 0");
  requireOption(max_rotation_change_deg > 0, "loop.direct.max_rotation_change_deg", "must be > 0");
  requireOption(max_translation_change > 0, "loop.direct.max_translation_change", "must be > 0");
  requireOption(max_scale_change > 0 && max_scale_change < 1, "loop.direct.max_scale_change", "must be in (0, 1)");
  requireOption(min_baseline >= 0, "loop.direct.min_baseline", "must be >= 0");
  requireOption(scale_pair_px > 0 && scale_pair_px <= 8, "loop.direct.scale_pair_px", "must be in (0, 8]");
  requireOption(min_scale_pairs >= 5, "loop.direct.min_scale_pairs", "must be >= 5");
  requireOption(max_scale_spread > 0, "loop.direct.max_scale_spread", "must be > 0");
}

double medianPointDepth(const DirectLoopSide& side) {
  std::vector<double> z;
  for (const ReferencePoint& p : side.points)
    if (p.idepth > 0) z.push_back(1.0 / p.idepth);
  return z.empty() ? 1.0 : std::max(1e-9, median(z));
}

DirectLoopResult refineLoopDirect(const DirectLoopSide& query, const DirectLoopSide& match, const Sim3& S_init,
                                  const DirectLoopOptions& options) {
  options.check();
  DirectLoopResult out;
  out.S_match_query = S_init;
  if (!validSide(query) || !validSide(match) || !(S_init.scale() > 0) || !std::isfinite(S_init.scale()) ||
      !S_init.translation().allFinite()) {
    out.reason = "bad_input";
    return out;
  }
  const ImagePyramid pyr_q(query.image, options.tracker.levels), pyr_m(match.image, options.tracker.levels);
  const double s0 = S_init.scale();
  const SE3 T_m_q_init(S_init.quat(), S_init.translation());  // query camera in the match frame, match units

  // Match points into the query image: the loop's pose in match units.
  Tracker to_query(match.camera, options.tracker);
  to_query.setReference(&pyr_m, match.points);
  const TrackResult a = to_query.track(pyr_q, T_m_q_init.inverse(), 0.0, 0.0);
  out.explained_query = explainedShare(a);
  if (!a.ok || out.explained_query < options.min_explained) {
    out.reason = "lost_match_to_query";
    return out;
  }
  // Query points into the match image: the same pose in query units.
  Tracker to_match(query.camera, options.tracker);
  to_match.setReference(&pyr_q, query.points);
  const TrackResult b = to_match.track(pyr_m, SE3(S_init.quat(), S_init.translation() / s0), 0.0, 0.0);
  out.explained_match = explainedShare(b);
  if (!b.ok || out.explained_match < options.min_explained) {
    out.reason = "lost_query_to_match";
    return out;
  }
  const SE3 T_m_q_a = a.T_cur_ref.inverse();  // match units
  const SE3& T_m_q_b = b.T_cur_ref;           // query units
  const double depth_m = medianPointDepth(match);
  if (angleDeg(T_m_q_a.quat(), T_m_q_b.quat()) > options.max_rotation_disagreement_deg) {
    out.reason = "disagree";
    return out;
  }
  if (T_m_q_a.translation().norm() >= options.min_baseline * depth_m && T_m_q_b.translation().norm() > 0) {
    const double c = T_m_q_a.translation().normalized().dot(T_m_q_b.translation().normalized());
    if (std::acos(std::clamp(c, -1.0, 1.0)) * kRadToDeg > options.max_direction_disagreement_deg) {
      out.reason = "disagree";
      return out;
    }
  }
  // Scale: a query point moved into the match frame by the query -> match pose (query units) lands
  // on a match point; depth(match) / depth(moved query point) is the scale, match units per query unit.
  const PointGrid grid(match);
  std::vector<double> ratios;
  for (const ReferencePoint& p : query.points) {
    if (p.idepth <= 0) continue;
    const Vec3 X = T_m_q_b * (query.camera.unproject(Vec2(p.u, p.v)) / p.idepth);
    if (X.z() <= 1e-9) continue;
    const Vec2 px = match.camera.project(X);
    if (!match.camera.inImage(px, 1)) continue;
    const int j = grid.nearest(px, options.scale_pair_px);
    if (j < 0) continue;
    ratios.push_back((1.0 / match.points[static_cast<size_t>(j)].idepth) / X.z());
  }
  out.scale_pairs = static_cast<int>(ratios.size());
  if (out.scale_pairs < options.min_scale_pairs) {
    out.reason = "scale";
    return out;
  }
  const double s = median(ratios);
  std::vector<double> dev;
  for (double r : ratios) dev.push_back(std::abs(r - s));
  out.scale_spread = s > 0 ? median(dev) / s : 0.0;
  if (!(s > 0) || out.scale_spread > options.max_scale_spread) {
    out.reason = "scale";
    return out;
  }
  const Sim3 S(T_m_q_a.quat(), T_m_q_a.translation(), s);
  if (angleDeg(S.quat(), S_init.quat()) > options.max_rotation_change_deg ||
      (S.translation() - S_init.translation()).norm() > options.max_translation_change * depth_m ||
      std::abs(s / s0 - 1.0) > options.max_scale_change) {
    out.reason = "moved";
    return out;
  }
  out.ok = true;
  out.S_match_query = S;
  return out;
}

}  // namespace dsmloop
