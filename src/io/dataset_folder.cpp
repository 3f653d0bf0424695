// A plain folder of images (sorted by name) and a video file, both with a calibration YAML;
// timestamps from DatasetOptions::fps (folder: else the calibration's rate_hz, else 20 Hz;
// video: else the container's frame rate, else 20 Hz).
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include <cmath>
#include <map>
#include <mutex>

#include "dataset_internal.h"
#include "dsmloop/util/error.h"

namespace dsmloop::detail {

namespace {
int64_t frameTimeNs(size_t i, double fps) { return std::llround(static_cast<double>(i) * 1e9 / fps); }
}  // namespace

std::unique_ptr<Dataset> openFolder(const fs::path& root, const DatasetOptions& options) {
  if (options.camera != 0) throw InputError(root.string(), "an image folder has only camera 0");
  const CameraCalibration calib =
      findCalibration(options, {root / "calib.yaml", root / "camera.yaml"}, root.string(), "an image folder");
  const auto images = listImages(root);
  if (images.empty()) throw InputError(root.string(), "no images (png, jpg, pgm, ppm, bmp, tif) in the folder");
  const double fps = options.fps > 0 ? options.fps : calib.rate_hz > 0 ? calib.rate_hz : 20.0;
  std::vector<FrameEntry> frames(images.size());
  for (size_t i = 0; i < images.size(); ++i) frames[i] = {frameTimeNs(i, fps), images[i], std::nullopt};
  return std::make_unique<ListDataset>("folder", root.string(), calib, std::move(frames), options);
}

namespace {
class VideoDataset : public Dataset {
 public:
  VideoDataset(const fs::path& file, const DatasetOptions& options) : path_(file.string()) {
    if (options.camera != 0) throw InputError(path_, "a video has only camera 0");
    const fs::path dir = file.parent_path().empty() ? fs::path(".") : file.parent_path();
    calib_ = findCalibration(options, {fs::path(file).replace_extension(".yaml"), dir / "calib.yaml", dir / "camera.yaml"},
                             path_, "a video");
    if (!cap_.open(path_)) throw InputError(path_, "cannot open the video (unknown format or corrupt)");
    double fps = options.fps;
    if (fps <= 0) {
      const double f = cap_.get(cv::CAP_PROP_FPS);
      fps = std::isfinite(f) && f > 0 && f < 10000 ? f : 20.0;
    }
    // Count the frames by grabbing them (the container's frame count is not always exact).
    size_t n = 0;
    while (cap_.grab()) ++n;
    if (n == 0) throw InputError(path_, "the video has no frames");
    total_ = n;
    for (size_t i = 0; i < n; ++i) t_ns_.push_back(frameTimeNs(i, fps));
    order_ = selectFrames(n, options, path_);
    reopen();
  }
  size_t size() const override { return order_.size(); }
  int64_t timestampNs(size_t i) const override { return t_ns_.at(order_.at(i)); }
  std::string frameName(size_t i) const override { return "frame " + std::to_string(order_.at(i)); }
  size_t originalIndex(size_t i) const override { return order_.at(i); }
  cv::Mat loadImage(size_t i) const override {
    const size_t k = order_.at(i);
    std::lock_guard<std::mutex> lock(mutex_);
    const std::string where = path_ + ": frame " + std::to_string(k);
    if (auto it = cache_.find(k); it != cache_.end()) return it->second.clone();
    size_t first = k;
    if (k < next_) {
      // Going back (reverse play): start again (seeking is not frame-exact in all codecs) and keep
      // the kCache frames up to k, so that the next requests (k-1, k-2, ...) need no new pass.
      reopen();
      first = k + 1 >= kCache ? k + 1 - kCache : 0;
    }
    cache_.clear();
    while (next_ < first) {
      if (!cap_.grab()) throw InputError(where, "cannot read the video up to this frame");
      ++next_;
    }
    cv::Mat result;
    for (size_t j = first; j <= k; ++j) {
      cv::Mat frame;
      const bool ok = cap_.read(frame);
      ++next_;
      const std::string wj = path_ + ": frame " + std::to_string(j);
      if (!ok || frame.empty()) {
        if (j == k) throw InputError(wj, "cannot decode the frame");
        continue;  // not cached: reported when it is asked for
      }
      cv::Mat grey = toGrey(frame, wj);
      if (j == k) result = grey;
      if (first != k) cache_[j] = grey;
    }
    return first != k ? result.clone() : result;
  }
  const CameraCalibration& calibration() const override { return calib_; }
  std::string format() const override { return "video"; }
  std::string path() const override { return path_; }

 private:
  cv::Mat toGrey(const cv::Mat& frame, const std::string& where) const {
    cv::Mat grey;
    if (frame.channels() == 3)
      cv::cvtColor(frame, grey, cv::COLOR_BGR2GRAY);
    else if (frame.channels() == 4)
      cv::cvtColor(frame, grey, cv::COLOR_BGRA2GRAY);
    else
      grey = frame;
    if (grey.depth() != CV_8U) grey.convertTo(grey, CV_8U);
    if (grey.cols != calib_.width || grey.rows != calib_.height)
      throw InputError(where, "frame is " + std::to_string(grey.cols) + "x" + std::to_string(grey.rows) +
                                  ", the calibration says " + std::to_string(calib_.width) + "x" +
                                  std::to_string(calib_.height));
    return grey;
  }
  void reopen() const {
    cap_.release();
    if (!cap_.open(path_)) throw InputError(path_, "cannot reopen the video");
    next_ = 0;
  }
  std::string path_;
  CameraCalibration calib_;
  size_t total_ = 0;
  std::vector<int64_t> t_ns_;
  std::vector<size_t> order_;
  mutable std::mutex mutex_;
  mutable cv::VideoCapture cap_;
  mutable size_t next_ = 0;
  static constexpr size_t kCache = 32;          ///< frames kept when playing backwards
  mutable std::map<size_t, cv::Mat> cache_;
};
}  // namespace

std::unique_ptr<Dataset> openVideo(const fs::path& file, const DatasetOptions& options) {
  return std::make_unique<VideoDataset>(file, options);
}

}  // namespace dsmloop::detail
