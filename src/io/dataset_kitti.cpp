// KITTI odometry layout: image_0/ image_1/ (NNNNNN.png), calib.txt (P0..P3), times.txt (seconds),
// ground truth poses.txt beside them or ../../poses/<sequence>.txt (left camera, 3x4 per frame).
#include <opencv2/imgcodecs.hpp>

#include "dataset_internal.h"
#include "dsmloop/util/error.h"

namespace dsmloop::detail {

bool looksLikeKitti(const fs::path& p) {
  return fs::is_regular_file(p / "calib.txt") && fs::is_regular_file(p / "times.txt") &&
         (fs::is_directory(p / "image_0") || fs::is_directory(p / "image_1"));
}

namespace {
std::vector<double> readProjection(const fs::path& calib, const std::string& key) {
  std::string text;
  for (const auto& l : readLines(calib.string())) text += l + '\n';
  return parseKittiProjection(text, key, calib.string());
}
}  // namespace

std::unique_ptr<Dataset> openKitti(const fs::path& root, const DatasetOptions& options) {
  const std::string cam_name = "image_" + std::to_string(options.camera);
  const fs::path img_dir = root / cam_name;
  if (!fs::is_directory(img_dir)) throw InputError(root.string(), "KITTI dataset has no " + cam_name + "/ folder");
  const auto images = listImages(img_dir);
  if (images.empty()) throw InputError(img_dir.string(), "no images");

  const fs::path times = root / "times.txt";
  std::vector<int64_t> ts;
  const auto lines = readLines(times.string());
  for (size_t ln = 0; ln < lines.size(); ++ln) {
    const std::string l = trim(lines[ln]);
    if (l.empty()) continue;
    int64_t t = 0;
    if (!parseSecondsNs(l, t)) throw InputError(times.string(), "line " + std::to_string(ln + 1) + ": bad time '" + l + "'");
    ts.push_back(t);
  }
  checkTimestamps(ts, times.string());
  if (ts.size() != images.size())
    throw InputError(times.string(), std::to_string(ts.size()) + " timestamps but " + std::to_string(images.size()) +
                                         " images in " + cam_name + "/");

  CameraCalibration calib;
  double baseline = 0;
  if (!options.calib.empty()) {
    calib = findCalibration(options, {}, root.string(), "KITTI");
  } else {
    const fs::path calib_txt = root / "calib.txt";
    const auto P = readProjection(calib_txt, "P" + std::to_string(options.camera));
    calib.fx = P[0], calib.fy = P[5], calib.cx = P[2], calib.cy = P[6];
    calib.model = DistortionModel::None;  // KITTI images are rectified
    calib.rate_hz = 10;
    calib.source = calib_txt.string();
    // P_i = K [I | t_i] with t_i = (-fx b, 0, 0) for the right camera: camera i sits at +b on x.
    if (options.camera != 0 && P[0] > 0) baseline = -P[3] / P[0];
    calib.T_body_cam = SE3(Quat::Identity(), Vec3(baseline, 0, 0));  // body = left camera
    // Image size from the first image that decodes (a corrupt first frame is skipped later).
    cv::Mat first;
    for (size_t i = 0; i < images.size() && i < 10 && first.empty(); ++i) first = cv::imread(images[i], cv::IMREAD_GRAYSCALE);
    if (first.empty()) throw InputError(img_dir.string(), "cannot decode any of the first images (corrupt?)");
    calib.width = first.cols;
    calib.height = first.rows;
    calib.check();
  }

  std::vector<FrameEntry> frames(images.size());
  for (size_t i = 0; i < images.size(); ++i) frames[i] = {ts[i], images[i], std::nullopt};
  auto ds = std::make_unique<ListDataset>("kitti", root.string(), calib, std::move(frames), options);

  fs::path gt = root / "poses.txt";
  if (!fs::is_regular_file(gt)) {
    const std::string seq = fs::absolute(root).lexically_normal().filename().string();
    gt = fs::absolute(root).lexically_normal().parent_path().parent_path() / "poses" / (seq + ".txt");
  }
  if (fs::is_regular_file(gt)) {
    const std::string f = gt.string();
    const SE3 T_body_cam = calib.T_body_cam;
    ds->setGroundTruth(f, [f, ts, T_body_cam]() -> std::optional<Trajectory> {
      Trajectory t = readTrajectory(f, TrajectoryFormat::Kitti);
      for (auto& T : t.T_world_cam) T = T * T_body_cam;
      if (t.size() == ts.size()) {
        t.t_ns = ts;  // one pose per frame of times.txt: give them the frame times
        t.by_index = false;
      }
      return t;
    });
  }
  return ds;
}

}  // namespace dsmloop::detail
