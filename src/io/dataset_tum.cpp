// TUM monoVO (images/ or images.zip, times.txt, camera.txt, pcalib.txt, vignette.png) and
// TUM RGB-D (rgb.txt, groundtruth.txt) layouts.
#include "dataset_internal.h"
#include "dsmloop/io/photometric.h"
#include "dsmloop/io/zip_reader.h"
#include "dsmloop/util/error.h"

#include <opencv2/imgcodecs.hpp>

namespace dsmloop::detail {

bool looksLikeTumVo(const fs::path& p) {
  return fs::is_regular_file(p / "times.txt") && fs::is_regular_file(p / "camera.txt") &&
         (fs::is_directory(p / "images") || fs::is_regular_file(p / "images.zip"));
}

bool looksLikeTumRgbd(const fs::path& p) { return fs::is_regular_file(p / "rgb.txt"); }

namespace {
/// TUM monoVO frames packed in images.zip (read from the archive on demand).
class ZipDataset : public ListDataset {
 public:
  ZipDataset(std::string path, CameraCalibration calib, std::vector<FrameEntry> frames,
             const DatasetOptions& options, std::shared_ptr<ZipReader> zip)
      : ListDataset("tumvo", std::move(path), std::move(calib), std::move(frames), options), zip_(std::move(zip)) {}

  cv::Mat loadImage(size_t i) const override {
    const std::string& name = frames_.at(order_.at(i)).file;
    const std::string where = zip_->path() + ":" + name;
    return decodeGreyImage(zip_->read(name), where, calib_.width, calib_.height);  // read() throws naming the entry
  }

 private:
  std::shared_ptr<ZipReader> zip_;
};
}  // namespace

std::unique_ptr<Dataset> openTumVo(const fs::path& root, const DatasetOptions& options) {
  if (options.camera != 0) throw InputError(root.string(), "TUM monoVO has only camera 0");
  const fs::path times = root / "times.txt";
  const fs::path camera = root / "camera.txt";
  DsoCameraFile cam;
  if (!options.calib.empty()) {
    cam.calib = findCalibration(options, {}, root.string(), "TUM monoVO");
  } else {
    if (!fs::is_regular_file(camera)) throw InputError(camera.string(), "calibration file is missing");
    cam = readDsoCameraTxt(camera.string());
  }

  std::vector<std::string> names;
  std::shared_ptr<ZipReader> zip;
  if (fs::is_directory(root / "images")) {
    for (const auto& f : listImages(root / "images")) names.push_back(f);
  } else if (fs::is_regular_file(root / "images.zip")) {
    zip = std::make_shared<ZipReader>((root / "images.zip").string());
    for (const auto& n : zip->names())
      if (isImageFile(n)) names.push_back(n);
    std::sort(names.begin(), names.end());
  } else {
    throw InputError(root.string(), "TUM monoVO dataset has neither images/ nor images.zip");
  }

  // times.txt: "id t_seconds [exposure_ms]" per frame, in the order of the sorted image names.
  std::vector<FrameEntry> frames;
  std::vector<int64_t> ts;
  const auto lines = readLines(times.string());
  for (size_t ln = 0; ln < lines.size(); ++ln) {
    const auto cols = splitWs(lines[ln]);
    if (cols.empty() || cols[0][0] == '#') continue;
    if (cols.size() < 2)
      throw InputError(times.string(), "line " + std::to_string(ln + 1) + ": expected 'id time [exposure_ms]'");
    FrameEntry e;
    if (!parseSecondsNs(cols[1], e.t_ns))
      throw InputError(times.string(), "line " + std::to_string(ln + 1) + ": bad time '" + cols[1] + "'");
    if (cols.size() >= 3) {
      char* end = nullptr;
      const double x = std::strtod(cols[2].c_str(), &end);
      if (end == cols[2].c_str() || *end != '\0' || !std::isfinite(x) || x < 0)
        throw InputError(times.string(), "line " + std::to_string(ln + 1) + ": bad exposure '" + cols[2] + "'");
      if (x > 0) e.exposure_ms = x;
    }
    ts.push_back(e.t_ns);
    frames.push_back(e);
  }
  checkTimestamps(ts, times.string());
  if (frames.size() != names.size())
    throw InputError(times.string(), std::to_string(frames.size()) + " timestamps but " + std::to_string(names.size()) +
                                         " images in " + (zip ? "images.zip" : "images/"));
  for (size_t i = 0; i < frames.size(); ++i) frames[i].file = names[i];

  std::unique_ptr<ListDataset> ds;
  if (zip)
    ds = std::make_unique<ZipDataset>(root.string(), cam.calib, std::move(frames), options, zip);
  else
    ds = std::make_unique<ListDataset>("tumvo", root.string(), cam.calib, std::move(frames), options);
  ds->setUndistortOptions(cam.undistort);
  const fs::path pcalib = root / "pcalib.txt", vignette = root / "vignette.png";
  if (fs::exists(pcalib) || fs::exists(vignette))
    ds->setPhotometric(readPhotometricCalibration(fs::exists(pcalib) ? pcalib.string() : "",
                                                  fs::exists(vignette) ? vignette.string() : "", cam.calib.width,
                                                  cam.calib.height));
  return ds;
}

namespace {
// Published TUM RGB-D intrinsics of the Freiburg RGB cameras (used when no calibration is given).
std::optional<CameraCalibration> freiburgCalibration(const std::string& name) {
  CameraCalibration c;
  c.width = 640, c.height = 480, c.rate_hz = 30;
  if (name.find("freiburg1") != std::string::npos) {
    c.fx = 517.3, c.fy = 516.5, c.cx = 318.6, c.cy = 255.3;
    c.model = DistortionModel::RadTan;
    c.distortion = {0.2624, -0.9531, -0.0054, 0.0026, 1.1633};
  } else if (name.find("freiburg2") != std::string::npos) {
    c.fx = 520.9, c.fy = 521.0, c.cx = 325.1, c.cy = 249.7;
    c.model = DistortionModel::RadTan;
    c.distortion = {0.2312, -0.7849, -0.0033, -0.0001, 0.9172};
  } else if (name.find("freiburg3") != std::string::npos) {
    c.fx = 535.4, c.fy = 539.2, c.cx = 320.1, c.cy = 247.6;
  } else {
    return std::nullopt;
  }
  c.source = "built-in TUM RGB-D calibration for " + name;
  return c;
}
}  // namespace

std::unique_ptr<Dataset> openTumRgbd(const fs::path& root, const DatasetOptions& options) {
  if (options.camera != 0) throw InputError(root.string(), "TUM RGB-D has only camera 0 (rgb)");
  CameraCalibration calib;
  const fs::path yaml1 = root / "calib.yaml", yaml2 = root / "camera.yaml";
  if (!options.calib.empty() || fs::is_regular_file(yaml1) || fs::is_regular_file(yaml2)) {
    calib = findCalibration(options, {yaml1, yaml2}, root.string(), "TUM RGB-D");
  } else if (auto fr = freiburgCalibration(fs::absolute(root).filename().string())) {
    calib = *fr;
  } else {
    calib = findCalibration(options, {yaml1, yaml2}, root.string(), "TUM RGB-D");
  }
  const fs::path rgb = root / "rgb.txt";
  std::vector<FrameEntry> frames;
  std::vector<int64_t> ts;
  const auto lines = readLines(rgb.string());
  for (size_t ln = 0; ln < lines.size(); ++ln) {
    const auto cols = splitWs(lines[ln]);
    if (cols.empty() || cols[0][0] == '#') continue;
    if (cols.size() < 2) throw InputError(rgb.string(), "line " + std::to_string(ln + 1) + ": expected 'time filename'");
    FrameEntry e;
    if (!parseSecondsNs(cols[0], e.t_ns))
      throw InputError(rgb.string(), "line " + std::to_string(ln + 1) + ": bad time '" + cols[0] + "'");
    e.file = (root / cols[1]).string();
    ts.push_back(e.t_ns);
    frames.push_back(e);
  }
  checkTimestamps(ts, rgb.string());
  auto ds = std::make_unique<ListDataset>("tumrgbd", root.string(), calib, std::move(frames), options);
  const fs::path gt = root / "groundtruth.txt";
  if (fs::is_regular_file(gt)) {
    const std::string f = gt.string();
    ds->setGroundTruth(f, [f]() -> std::optional<Trajectory> { return readTrajectory(f, TrajectoryFormat::Tum); });
  }
  return ds;
}

}  // namespace dsmloop::detail
