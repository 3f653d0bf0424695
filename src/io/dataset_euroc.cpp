// EuRoC / ASL layout: [root/]mav0/camN/{data.csv,data/,sensor.yaml},
// mav0/state_groundtruth_estimate0/data.csv (body poses; camera = T_world_body * T_body_cam).
#include "dataset_internal.h"
#include "dsmloop/io/photometric.h"
#include "dsmloop/util/error.h"

namespace dsmloop::detail {

namespace {
fs::path eurocMav0(const fs::path& p) {
  if (fs::is_directory(p / "mav0")) return p / "mav0";
  return p;  // the mav0 folder itself
}
}  // namespace

bool looksLikeEuroc(const fs::path& p) {
  const fs::path m = eurocMav0(p);
  return fs::is_regular_file(m / "cam0" / "data.csv") || fs::is_regular_file(m / "cam1" / "data.csv");
}

std::unique_ptr<Dataset> openEuroc(const fs::path& root, const DatasetOptions& options) {
  const fs::path mav0 = eurocMav0(root);
  const fs::path cam = mav0 / ("cam" + std::to_string(options.camera));
  if (!fs::is_directory(cam)) throw InputError(root.string(), "EuRoC dataset has no " + cam.filename().string() + " folder");
  const fs::path csv = cam / "data.csv";
  if (!fs::is_regular_file(csv)) throw InputError(csv.string(), "no such file");
  if (!fs::is_directory(cam / "data")) throw InputError((cam / "data").string(), "image folder is missing");

  CameraCalibration calib;
  if (!options.calib.empty()) {
    calib = findCalibration(options, {}, root.string(), "EuRoC");
  } else {
    const fs::path yaml = cam / "sensor.yaml";
    if (!fs::is_regular_file(yaml)) throw InputError(yaml.string(), "calibration file is missing");
    calib = readCalibrationYaml(yaml.string());
  }

  std::vector<FrameEntry> frames;
  std::vector<int64_t> ts;
  const auto lines = readLines(csv.string());
  for (size_t ln = 0; ln < lines.size(); ++ln) {
    const std::string l = trim(lines[ln]);
    if (l.empty() || l[0] == '#') continue;
    const auto cols = splitComma(l);
    if (cols.size() < 2)
      throw InputError(csv.string(), "line " + std::to_string(ln + 1) + ": expected 'timestamp_ns,filename'");
    FrameEntry e;
    if (!parseInt64(cols[0], e.t_ns))
      throw InputError(csv.string(), "line " + std::to_string(ln + 1) + ": bad timestamp '" + cols[0] + "'");
    if (cols[1].empty()) throw InputError(csv.string(), "line " + std::to_string(ln + 1) + ": empty file name");
    e.file = (cam / "data" / cols[1]).string();
    ts.push_back(e.t_ns);
    frames.push_back(std::move(e));
  }
  checkTimestamps(ts, csv.string());
  auto ds = std::make_unique<ListDataset>("euroc", root.string(), calib, std::move(frames), options);
  // Photometric calibration in TUM monoVO's files, when the camera folder has them (dsmloop synth
  // writes them for its realistic sequences; EuRoC itself has none).
  const fs::path pcalib = cam / "pcalib.txt", vignette = cam / "vignette.png";
  if (fs::exists(pcalib) || fs::exists(vignette))
    ds->setPhotometric(readPhotometricCalibration(fs::exists(pcalib) ? pcalib.string() : "",
                                                  fs::exists(vignette) ? vignette.string() : "", calib.width, calib.height));

  const fs::path gt_csv = mav0 / "state_groundtruth_estimate0" / "data.csv";
  const fs::path gt_tum = mav0.parent_path() / "groundtruth_tum.txt";
  fs::path gt_file;
  TrajectoryFormat gt_format = TrajectoryFormat::Euroc;
  if (fs::is_regular_file(gt_csv)) {
    gt_file = gt_csv;
  } else if (fs::is_regular_file(gt_tum)) {
    gt_file = gt_tum;
    gt_format = TrajectoryFormat::Tum;
  }
  if (!gt_file.empty()) {
    const SE3 T_body_cam = calib.T_body_cam;
    const std::string f = gt_file.string();
    ds->setGroundTruth(f, [f, gt_format, T_body_cam]() -> std::optional<Trajectory> {
      Trajectory t = readTrajectory(f, gt_format);
      for (auto& T : t.T_world_cam) T = T * T_body_cam;  // T_world_body -> T_world_cam
      return t;
    });
  }
  return ds;
}

}  // namespace dsmloop::detail
