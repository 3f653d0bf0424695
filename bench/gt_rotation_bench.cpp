// Does the ground truth's rotation agree with the images? A check for datasets with ground truth,
// independent of dsmloop's own tracking.
//
//   gt_rotation_bench DATASET [--from F] [--to T] [--steps 1,2,4] [--features N] [--est TRAJ]
//
// For every step s, the frame pairs (F, F+s), (F+s, F+2s), ... up to T: ORB features of both
// images (OpenCV, N per image), ratio-tested matches refined to sub-pixel, undistorted by the
// dataset's calibration, and the essential matrix by USAC MAGSAC++ (0.5 px) with recoverPose.
// Prints, per step, the summed rotation angle of the pairs from the features, from the ground
// truth and (with --est, a TUM trajectory of the same dataset) from the estimate, and their
// ratios. Rotation angles do not depend on the frame the poses are expressed in, so a camera-IMU
// calibration error in the ground truth does not show here; a rotation scale error does.
// Larger steps condition the essential matrix better (a single pair's rotation is noisy at the
// 0.1-degree level); their sums are the ones to read.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <optional>
#include <string>
#include <vector>

#include <opencv2/calib3d.hpp>
#include <opencv2/features2d.hpp>
#include <opencv2/imgproc.hpp>

#include "dsmloop/io/dataset.h"
#include "dsmloop/io/trajectory.h"
#include "dsmloop/util/error.h"
#include "bench_args.h"

using namespace dsmloop;
using dsmloop::bench::ArgReader;

namespace {
struct Args {
  std::string dataset, est;
  long from = 0, to = -1;
  std::vector<int> steps{1, 2, 4};
  int features = 3000;
};

constexpr const char* kUsage =
    "usage: gt_rotation_bench DATASET [--from F] [--to T] [--steps 1,2,4] [--features N] [--est TRAJ]";

Args parse(int argc, char** argv) {
  Args a;
  ArgReader r(argc, argv, kUsage);
  while (r.next()) {
    if (r.is("--from")) a.from = r.longValue(0);
    else if (r.is("--to")) a.to = r.longValue(-1);
    else if (r.is("--features")) a.features = r.intValue(100);
    else if (r.is("--est")) a.est = r.value();
    else if (r.is("--steps")) a.steps = r.intList(1);
    else r.positional(a.dataset);
  }
  if (a.dataset.empty()) r.usage();
  return a;
}

double angleDeg(const Mat3& R) { return std::acos(std::clamp((R.trace() - 1.0) / 2.0, -1.0, 1.0)) * 180.0 / M_PI; }

/// The pose of `traj` at timestamp t (within 1 ms), or of line `index` for a by-index trajectory.
std::optional<SE3> poseAt(const Trajectory& traj, int64_t t, size_t index) {
  if (traj.by_index) return index < traj.size() ? std::optional<SE3>(traj.T_world_cam[index]) : std::nullopt;
  const auto it = std::lower_bound(traj.t_ns.begin(), traj.t_ns.end(), t - 1000000);
  if (it == traj.t_ns.end() || std::llabs(*it - t) > 1000000) return std::nullopt;
  return traj.T_world_cam[static_cast<size_t>(it - traj.t_ns.begin())];
}

struct Features {
  std::vector<cv::KeyPoint> kps;
  cv::Mat desc;
  cv::Mat image;
};

/// Rotation angle (deg) between two images from ORB matches and the essential matrix; nullopt
/// when too few matches or no model.
std::optional<double> featureRotation(const Features& a, const Features& b, const CameraCalibration& calib, int* inliers) {
  if (a.desc.empty() || b.desc.empty()) return std::nullopt;
  cv::BFMatcher matcher(cv::NORM_HAMMING);
  std::vector<std::vector<cv::DMatch>> knn;
  matcher.knnMatch(a.desc, b.desc, knn, 2);
  std::vector<cv::Point2f> pa, pb;
  for (const auto& m : knn)
    if (m.size() == 2 && m[0].distance < 0.7f * m[1].distance) {
      pa.push_back(a.kps[static_cast<size_t>(m[0].queryIdx)].pt);
      pb.push_back(b.kps[static_cast<size_t>(m[0].trainIdx)].pt);
    }
  if (pa.size() < 30) return std::nullopt;
  const cv::TermCriteria term(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 20, 0.01);
  cv::cornerSubPix(a.image, pa, cv::Size(3, 3), cv::Size(-1, -1), term);
  cv::cornerSubPix(b.image, pb, cv::Size(3, 3), cv::Size(-1, -1), term);
  std::vector<cv::Point2d> na, nb;
  for (size_t i = 0; i < pa.size(); ++i) {
    const Vec3 ra = calib.unprojectDistorted(Vec2(pa[i].x, pa[i].y)), rb = calib.unprojectDistorted(Vec2(pb[i].x, pb[i].y));
    na.emplace_back(ra.x() / ra.z(), ra.y() / ra.z());
    nb.emplace_back(rb.x() / rb.z(), rb.y() / rb.z());
  }
  cv::setRNGSeed(1);
  cv::Mat mask;
  const cv::Mat E = cv::findEssentialMat(na, nb, cv::Mat::eye(3, 3, CV_64F), cv::USAC_MAGSAC, 0.9999, 0.5 / calib.fx, mask);
  if (E.rows != 3 || E.cols != 3) return std::nullopt;
  cv::Mat R, t;
  *inliers = cv::recoverPose(E, na, nb, cv::Mat::eye(3, 3, CV_64F), R, t, mask);
  if (*inliers < 20) return std::nullopt;
  Mat3 Re;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) Re(r, c) = R.at<double>(r, c);
  return angleDeg(Re);
}
}  // namespace

int main(int argc, char** argv) {
  const Args args = parse(argc, argv);
  try {
    const std::unique_ptr<Dataset> ds = openDataset(args.dataset);
    const Trajectory gt = readDatasetGroundTruth(args.dataset);
    if (gt.empty()) throw InputError(args.dataset + ": no ground truth");
    std::optional<Trajectory> est;
    if (!args.est.empty()) est = readTrajectory(args.est);
    const long last = args.to < 0 ? static_cast<long>(ds->size()) - 1 : std::min(args.to, static_cast<long>(ds->size()) - 1);
    if (args.from < 0 || args.from >= last) throw InputError("gt_rotation_bench: empty frame range");
    auto orb = cv::ORB::create(args.features);
    std::vector<std::optional<Features>> feats(static_cast<size_t>(last + 1));
    auto featuresOf = [&](long i) -> const Features& {
      auto& f = feats[static_cast<size_t>(i)];
      if (!f) {
        Features x;
        x.image = ds->loadImage(static_cast<size_t>(i));
        orb->detectAndCompute(x.image, cv::noArray(), x.kps, x.desc);
        f = std::move(x);
      }
      return *f;
    };
    std::printf("%s frames %ld-%ld\n", args.dataset.c_str(), args.from, last);
    for (int step : args.steps) {
      double sum_feat = 0, sum_gt = 0, sum_est = 0;
      int pairs = 0, failed = 0;
      std::vector<int> inl;
      for (long i = args.from; i + step <= last; i += step) {
        const long j = i + step;
        const auto Ga = poseAt(gt, ds->timestampNs(static_cast<size_t>(i)), ds->originalIndex(static_cast<size_t>(i)));
        const auto Gb = poseAt(gt, ds->timestampNs(static_cast<size_t>(j)), ds->originalIndex(static_cast<size_t>(j)));
        std::optional<SE3> Ea, Eb;
        if (est) {
          Ea = poseAt(*est, ds->timestampNs(static_cast<size_t>(i)), 0);
          Eb = poseAt(*est, ds->timestampNs(static_cast<size_t>(j)), 0);
        }
        if (!Ga || !Gb || (est && (!Ea || !Eb))) {
          ++failed;
          continue;
        }
        int n_in = 0;
        const auto r = featureRotation(featuresOf(i), featuresOf(j), ds->calibration(), &n_in);
        if (!r) {
          ++failed;
          continue;
        }
        ++pairs;
        inl.push_back(n_in);
        sum_feat += *r;
        sum_gt += angleDeg((Ga->inverse() * *Gb).rotation());
        if (est) sum_est += angleDeg((Ea->inverse() * *Eb).rotation());
      }
      if (pairs == 0) {
        std::printf("step %d: no pair with a model (%d skipped)\n", step, failed);
        continue;
      }
      std::nth_element(inl.begin(), inl.begin() + static_cast<long>(inl.size() / 2), inl.end());
      std::printf("step %d: %d pairs (%d skipped), median inliers %d; rotation sum features %.3f deg, ground truth %.3f deg, "
                  "features/gt %.4f",
                  step, pairs, failed, inl[inl.size() / 2], sum_feat, sum_gt, sum_feat / std::max(sum_gt, 1e-9));
      if (est) std::printf("; estimate %.3f deg, estimate/gt %.4f, estimate/features %.4f", sum_est, sum_est / std::max(sum_gt, 1e-9),
                           sum_est / std::max(sum_feat, 1e-9));
      std::printf("\n");
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "gt_rotation_bench: %s\n", e.what());
    return 1;
  }
  return 0;
}
