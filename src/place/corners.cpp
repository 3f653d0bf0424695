#include "dsmloop/place/corners.h"

#include <algorithm>
#include <cmath>
#include <cstring>

#include <opencv2/features2d.hpp>

#include "dsmloop/util/error.h"

namespace dsmloop {

namespace {

void requireGrey8(const cv::Mat& grey, const char* what) {
  if (grey.empty()) throw InputError(std::string(what) + ": empty image");
  if (grey.type() != CV_8UC1)
    throw InputError(std::string(what) + ": expected a grey 8-bit image (CV_8UC1), got type " +
                     std::to_string(grey.type()));
}

/// Shi-Tomasi: smallest eigenvalue of the structure tensor over a 7x7 window (central
/// differences), divided by the window size: grey levels^2 per pixel. Harris: det - 0.04 tr^2 of
/// the same tensor (grey levels^4). (x, y) must be at least 4 px from the border.
float cornerScore(const cv::Mat& img, int x, int y, bool harris) {
  double gxx = 0, gxy = 0, gyy = 0;
  for (int v = -3; v <= 3; ++v) {
    const uint8_t* rm = img.ptr<uint8_t>(y + v - 1);
    const uint8_t* r0 = img.ptr<uint8_t>(y + v);
    const uint8_t* rp = img.ptr<uint8_t>(y + v + 1);
    for (int u = -3; u <= 3; ++u) {
      const int c = x + u;
      const double gx = 0.5 * (static_cast<double>(r0[c + 1]) - r0[c - 1]);
      const double gy = 0.5 * (static_cast<double>(rp[c]) - rm[c]);
      gxx += gx * gx;
      gxy += gx * gy;
      gyy += gy * gy;
    }
  }
  const double n = 49.0;
  gxx /= n; gxy /= n; gyy /= n;
  const double det = gxx * gyy - gxy * gxy;
  if (harris) return static_cast<float>(det - 0.04 * (gxx + gyy) * (gxx + gyy));
  const double tr = 0.5 * (gxx + gyy);
  const double disc = std::sqrt(std::max(0.0, tr * tr - det));
  return static_cast<float>(tr - disc);
}

/// Orientation by the intensity centroid over a disc of radius 15 (as ORB defines it), degrees in
/// [0, 360). (x, y) must be at least 15 px from the border.
float intensityCentroidAngle(const cv::Mat& img, int x, int y) {
  constexpr int R = 15;
  int64_t m01 = 0, m10 = 0;
  for (int v = -R; v <= R; ++v) {
    const int umax = static_cast<int>(std::floor(std::sqrt(static_cast<double>(R * R - v * v)) + 0.5));
    const uint8_t* row = img.ptr<uint8_t>(y + v);
    for (int u = -umax; u <= umax; ++u) {
      const int val = row[x + u];
      m10 += static_cast<int64_t>(u) * val;
      m01 += static_cast<int64_t>(v) * val;
    }
  }
  double a = std::atan2(static_cast<double>(m01), static_cast<double>(m10)) * 180.0 / M_PI;
  if (a < 0) a += 360.0;
  if (a >= 360.0) a -= 360.0;
  return static_cast<float>(a);
}

}  // namespace

OrbDescriptor descriptorFromMat(const cv::Mat& descriptors, int row) {
  if (descriptors.type() != CV_8UC1 || descriptors.cols != 32 || row < 0 || row >= descriptors.rows)
    throw InputError("descriptorFromMat: expected an N x 32 CV_8U matrix and a valid row");
  OrbDescriptor d;
  std::memcpy(d.data(), descriptors.ptr<uint8_t>(row), 32);
  return d;
}

cv::Mat descriptorsToMat(const std::vector<OrbDescriptor>& descriptors) {
  cv::Mat m(static_cast<int>(descriptors.size()), 32, CV_8UC1);
  for (size_t i = 0; i < descriptors.size(); ++i)
    std::memcpy(m.ptr<uint8_t>(static_cast<int>(i)), descriptors[i].data(), 32);
  return m;
}

void CornerOptions::check() const {
  requireOption(cell_px >= 4, "corners.cell_px", "must be >= 4");
  requireOption(fast_threshold >= 1 && fast_threshold <= 254, "corners.fast_threshold",
                "must be in [1, 254]");
  requireOption(score == "shi_tomasi" || score == "harris", "corners.score",
                "must be shi_tomasi or harris");
  requireOption(std::isfinite(min_score) && min_score >= 0, "corners.min_score", "must be >= 0");
  requireOption(max_cell_share >= 0 && max_cell_share <= 1, "corners.max_cell_share",
                "must be in [0, 1]");
  requireOption(border_px >= 16 && border_px <= 200, "corners.border_px", "must be in [16, 200]");
  requireOption(std::isfinite(min_distance_px) && min_distance_px >= 0 && min_distance_px <= cell_px,
                "corners.min_distance_px", "must be in [0, cell_px]");
}

void OrbFeatureOptions::check() const {
  requireOption(num_features >= 1, "orb.num_features", "must be >= 1");
  requireOption(scale_factor > 1.0 && scale_factor <= 2.0, "orb.scale_factor", "must be in (1, 2]");
  requireOption(levels >= 1 && levels <= 16, "orb.levels", "must be in [1, 16]");
  requireOption(fast_threshold >= 1 && fast_threshold <= 254, "orb.fast_threshold",
                "must be in [1, 254]");
}

std::vector<OrbDescriptor> CornerSet::descriptors() const {
  std::vector<OrbDescriptor> d;
  d.reserve(corners.size());
  for (const Corner& c : corners) d.push_back(c.descriptor);
  return d;
}

CornerSet extractCorners(const cv::Mat& grey, const CornerOptions& options) {
  options.check();
  requireGrey8(grey, "extractCorners");
  CornerSet set;
  set.cells_x = (grey.cols + options.cell_px - 1) / options.cell_px;
  set.cells_y = (grey.rows + options.cell_px - 1) / options.cell_px;
  set.cell_corner.assign(static_cast<size_t>(set.numCells()), -1);
  const int b = options.border_px;
  if (grey.cols <= 2 * b || grey.rows <= 2 * b) return set;

  // No FAST non-maximum suppression: on clean (rendered) images a corner's FAST scores form a
  // plateau that OpenCV's strict suppression removes entirely. The per-cell choice below is the
  // suppression; corners of neighbouring cells closer than min_distance_px are thinned after it.
  std::vector<cv::KeyPoint> fast;
  cv::FAST(grey, fast, options.fast_threshold, false);

  // Best candidate per cell. FAST returns its corners in raster order, so ties keep the first.
  const bool harris = options.score == "harris";
  std::vector<int> best(static_cast<size_t>(set.numCells()), -1);
  std::vector<float> best_score(static_cast<size_t>(set.numCells()), 0.f);
  for (size_t i = 0; i < fast.size(); ++i) {
    const int x = cvRound(fast[i].pt.x), y = cvRound(fast[i].pt.y);
    if (x < b || y < b || x >= grey.cols - b || y >= grey.rows - b) continue;
    const float s = cornerScore(grey, x, y, harris);
    if (!(s >= options.min_score)) continue;
    const size_t cell = static_cast<size_t>((y / options.cell_px) * set.cells_x + x / options.cell_px);
    if (best[cell] < 0 || s > best_score[cell]) {
      best[cell] = static_cast<int>(i);
      best_score[cell] = s;
    }
  }
  std::vector<int> cells;
  for (int c = 0; c < set.numCells(); ++c)
    if (best[static_cast<size_t>(c)] >= 0) cells.push_back(c);
  // Best first; drop a corner closer than min_distance_px to a better one in a neighbouring cell,
  // then keep at most max_cell_share of the cells.
  std::stable_sort(cells.begin(), cells.end(), [&](int a, int c) {
    return best_score[static_cast<size_t>(a)] > best_score[static_cast<size_t>(c)];
  });
  {
    std::vector<char> kept(static_cast<size_t>(set.numCells()), 0);
    std::vector<int> thinned;
    const float min_d2 = static_cast<float>(options.min_distance_px * options.min_distance_px);
    for (int c : cells) {
      const cv::Point2f p = fast[static_cast<size_t>(best[static_cast<size_t>(c)])].pt;
      const int cx = c % set.cells_x, cy = c / set.cells_x;
      bool ok = true;
      for (int ny = std::max(0, cy - 1); ok && ny <= std::min(set.cells_y - 1, cy + 1); ++ny)
        for (int nx = std::max(0, cx - 1); ok && nx <= std::min(set.cells_x - 1, cx + 1); ++nx) {
          const size_t nc = static_cast<size_t>(ny * set.cells_x + nx);
          if (!kept[nc]) continue;
          const cv::Point2f d = fast[static_cast<size_t>(best[nc])].pt - p;
          if (d.x * d.x + d.y * d.y < min_d2) ok = false;
        }
      if (ok) { kept[static_cast<size_t>(c)] = 1; thinned.push_back(c); }
    }
    cells.swap(thinned);
  }
  const size_t max_cells =
      static_cast<size_t>(std::floor(options.max_cell_share * set.numCells() + 1e-9));
  if (cells.size() > max_cells) cells.resize(max_cells);
  std::sort(cells.begin(), cells.end());
  if (cells.empty()) return set;

  std::vector<cv::KeyPoint> kps;
  kps.reserve(cells.size());
  for (size_t j = 0; j < cells.size(); ++j) {
    cv::KeyPoint kp = fast[static_cast<size_t>(best[static_cast<size_t>(cells[j])])];
    const int x = cvRound(kp.pt.x), y = cvRound(kp.pt.y);
    kp.angle = intensityCentroidAngle(grey, x, y);
    kp.octave = 0;
    kp.size = 31;
    kp.response = best_score[static_cast<size_t>(cells[j])];
    kp.class_id = static_cast<int>(j);
    kps.push_back(kp);
  }
  // One pyramid level; edgeThreshold = border so that ORB keeps every keypoint we pass (it drops
  // those closer than edgeThreshold to the border; the class_id mapping below copes if it does).
  cv::Ptr<cv::ORB> orb = cv::ORB::create(static_cast<int>(kps.size()), 1.2f, 1, b, 0, 2,
                                         cv::ORB::HARRIS_SCORE, 31, options.fast_threshold);
  cv::Mat desc;
  orb->compute(grey, kps, desc);
  set.corners.reserve(kps.size());
  for (size_t r = 0; r < kps.size(); ++r) {
    const cv::KeyPoint& kp = kps[r];
    if (kp.class_id < 0 || kp.class_id >= static_cast<int>(cells.size())) continue;
    Corner c;
    c.px = kp.pt;
    c.cell = cells[static_cast<size_t>(kp.class_id)];
    c.score = best_score[static_cast<size_t>(c.cell)];
    c.angle_deg = kp.angle;
    c.octave = 0;
    c.size = kp.size;
    c.descriptor = descriptorFromMat(desc, static_cast<int>(r));
    set.corners.push_back(c);
  }
  std::sort(set.corners.begin(), set.corners.end(),
            [](const Corner& a, const Corner& c) { return a.cell < c.cell; });
  for (size_t i = 0; i < set.corners.size(); ++i)
    set.cell_corner[static_cast<size_t>(set.corners[i].cell)] = static_cast<int>(i);
  return set;
}

std::vector<Corner> extractOrbFeatures(const cv::Mat& grey, const OrbFeatureOptions& options) {
  options.check();
  requireGrey8(grey, "extractOrbFeatures");
  cv::Ptr<cv::ORB> orb =
      cv::ORB::create(options.num_features, static_cast<float>(options.scale_factor), options.levels,
                      31, 0, 2, cv::ORB::HARRIS_SCORE, 31, options.fast_threshold);
  std::vector<cv::KeyPoint> kps;
  cv::Mat desc;
  orb->detectAndCompute(grey, cv::noArray(), kps, desc);
  std::vector<Corner> out;
  out.reserve(kps.size());
  for (size_t i = 0; i < kps.size(); ++i) {
    Corner c;
    c.px = kps[i].pt;
    c.score = kps[i].response;
    c.angle_deg = kps[i].angle;
    c.octave = kps[i].octave;
    c.size = kps[i].size;
    c.descriptor = descriptorFromMat(desc, static_cast<int>(i));
    out.push_back(c);
  }
  return out;
}

}  // namespace dsmloop
