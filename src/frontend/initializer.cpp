#include "dsmloop/frontend/initializer.h"

#include <algorithm>
#include <cmath>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/video/tracking.hpp>

namespace dsmloop {

const char* toString(InitFailure f) {
  switch (f) {
    case InitFailure::None: return "";
    case InitFailure::TooFewCorners: return "too few corners to track";
    case InitFailure::LostTracks: return "lost the initialisation tracks";
    case InitFailure::NotEnoughParallax: return "not enough parallax";
    case InitFailure::EssentialFailed: return "essential matrix failed";
    case InitFailure::TooFewInliers: return "too few essential-matrix inliers";
    case InitFailure::TooFewTriangulated: return "too few triangulated points";
    case InitFailure::SmallAngles: return "triangulation angles too small";
    case InitFailure::FirstMapTooSmall: return "the first map had too few points";
    case InitFailure::TrackingLost: return "tracking was lost";
    case InitFailure::TooFewFrames: return "too few frames";
  }
  return "unknown";
}

Initializer::Initializer(const PinholeCamera& cam, const InitializerOptions& options) : cam_(cam), options_(options) {
  options_.check();
}

void Initializer::reset(const cv::Mat& image, bool retry) {
  retry_ = retry;
  first_ = image.clone();
  prev_ = first_;
  frames_ = 0;
  pts_first_.clear();
  const double min_dist = std::max(5.0, image.cols / 60.0);
  cv::goodFeaturesToTrack(first_, pts_first_, options_.max_corners, 0.005, min_dist, cv::noArray(), 5);
  pts_prev_ = pts_first_;
}

InitResult Initializer::addFrame(const cv::Mat& image) {
  InitResult res;
  ++frames_;
  if (pts_prev_.size() < static_cast<size_t>(options_.min_tracks)) {
    res.failure = InitFailure::TooFewCorners;
    return res;
  }
  std::vector<cv::Point2f> next;
  std::vector<uchar> status;
  std::vector<float> err;
  cv::calcOpticalFlowPyrLK(prev_, image, pts_prev_, next, status, err, cv::Size(21, 21), 3,
                           cv::TermCriteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 30, 0.01));
  // Backward check for robustness.
  std::vector<cv::Point2f> back;
  std::vector<uchar> status_b;
  cv::calcOpticalFlowPyrLK(image, prev_, next, back, status_b, err, cv::Size(21, 21), 3,
                           cv::TermCriteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 30, 0.01));
  std::vector<cv::Point2f> f2, p2;
  for (size_t i = 0; i < next.size(); ++i) {
    if (!status[i] || !status_b[i]) continue;
    const cv::Point2f d = back[i] - pts_prev_[i];
    if (d.x * d.x + d.y * d.y > 1.0f) continue;
    if (next[i].x < 0 || next[i].y < 0 || next[i].x > image.cols - 1 || next[i].y > image.rows - 1) continue;
    f2.push_back(pts_first_[i]);
    p2.push_back(next[i]);
  }
  pts_first_.swap(f2);
  pts_prev_.swap(p2);
  prev_ = image.clone();
  if (pts_prev_.size() < static_cast<size_t>(options_.min_tracks)) {
    res.failure = InitFailure::LostTracks;
    return res;
  }
  std::vector<double> flow;
  for (size_t i = 0; i < pts_prev_.size(); ++i) flow.push_back(cv::norm(pts_prev_[i] - pts_first_[i]));
  std::nth_element(flow.begin(), flow.begin() + static_cast<long>(flow.size() / 2), flow.end());
  const double med_flow = flow[flow.size() / 2];
  const double min_flow = options_.min_parallax_px * cam_.width / 752.0;
  if (med_flow < min_flow) {
    res.failure = InitFailure::NotEnoughParallax;
    return res;
  }
  // Essential matrix on normalised coordinates.
  std::vector<cv::Point2f> n1, n2;
  for (size_t i = 0; i < pts_prev_.size(); ++i) {
    n1.emplace_back(static_cast<float>((pts_first_[i].x - cam_.cx) / cam_.fx), static_cast<float>((pts_first_[i].y - cam_.cy) / cam_.fy));
    n2.emplace_back(static_cast<float>((pts_prev_[i].x - cam_.cx) / cam_.fx), static_cast<float>((pts_prev_[i].y - cam_.cy) / cam_.fy));
  }
  cv::Mat mask;
  const double thr = options_.essential_px / cam_.fx;
  cv::Mat E = cv::findEssentialMat(n1, n2, cv::Mat::eye(3, 3, CV_64F), cv::RANSAC, 0.999, thr, mask);
  if (E.empty() || E.rows != 3) {
    res.failure = InitFailure::EssentialFailed;
    return res;
  }
  cv::Mat R, t, tri;
  const int inl = cv::recoverPose(E, n1, n2, cv::Mat::eye(3, 3, CV_64F), R, t, 50.0, mask, tri);
  res.inliers = inl;
  const double min_ratio = retry_ ? std::min(options_.min_inlier_ratio, options_.retry_min_inlier_ratio) : options_.min_inlier_ratio;
  if (inl < options_.min_tracks || inl < min_ratio * static_cast<double>(n1.size())) {
    res.failure = InitFailure::TooFewInliers;
    return res;
  }
  Mat3 Re;
  Vec3 te;
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) Re(r, c) = R.at<double>(r, c);
    te[r] = t.at<double>(r);
  }
  // Depths of inliers in the first frame and their triangulation angles.
  std::vector<double> depths, angles;
  for (int i = 0; i < tri.cols; ++i) {
    if (!mask.at<uchar>(i)) continue;
    const double w = tri.at<double>(3, i);
    if (std::abs(w) < 1e-12) continue;
    const Vec3 X(tri.at<double>(0, i) / w, tri.at<double>(1, i) / w, tri.at<double>(2, i) / w);
    if (X.z() <= 0) continue;
    const Vec3 c2 = -Re.transpose() * te;  // second camera centre in the first frame
    const double ang = std::acos(std::clamp(X.normalized().dot((X - c2).normalized()), -1.0, 1.0));
    const Vec3 X2 = Re * X + te;
    if (X2.z() <= 0) continue;
    depths.push_back(X.z());
    angles.push_back(ang);
  }
  if (depths.size() < static_cast<size_t>(options_.min_tracks)) {
    res.failure = InitFailure::TooFewTriangulated;
    return res;
  }
  std::vector<double> a = angles;
  std::nth_element(a.begin(), a.begin() + static_cast<long>(a.size() / 2), a.end());
  if (a[a.size() / 2] * 180.0 / M_PI < options_.min_angle_deg) {
    res.failure = InitFailure::SmallAngles;
    return res;
  }
  std::vector<double> d = depths;
  std::sort(d.begin(), d.end());
  const double med = d[d.size() / 2];
  res.ok = true;
  res.median_depth = 1.0;
  res.min_depth = d[d.size() / 20] / med;
  res.max_depth = d[d.size() - 1 - d.size() / 20] / med;
  res.T_cur_first = SE3(Re, te / med);
  return res;
}

}  // namespace dsmloop
