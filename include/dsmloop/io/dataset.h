#pragma once
// Dataset readers. openDataset() picks the reader from the folder layout (or --format):
// euroc (mav0/camN/data.csv + sensor.yaml), tumvo (images/ or images.zip, times.txt, camera.txt,
// optional pcalib.txt, vignette.png), tumrgbd (rgb.txt), kitti (image_0/image_1, calib.txt,
// times.txt), folder (image folder + calibration YAML), video (a video file + calibration YAML).
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "dsmloop/io/camera.h"
#include "dsmloop/io/trajectory.h"

namespace dsmloop {

struct DatasetOptions {
  std::string format = "auto";  ///< auto|euroc|tumvo|tumrgbd|kitti|folder|video
  int camera = 0;               ///< 0 left, 1 right (where the dataset has two)
  bool reverse = false;         ///< play the sequence backwards (timestamps keep their values)
  int start = 0;                ///< first frame index of the original order
  int end = -1;                 ///< one past the last frame index; -1 = to the end
  int max_frames = -1;          ///< -1 = no limit (applied after start/end and reverse)
  std::string calib;            ///< calibration YAML for folder/video inputs (or to override)
  double fps = 0;               ///< frame rate for inputs without timestamps (folder); 0 = 20 Hz

  template <class V>
  void visit(V& v) {
    v("format", format); v("camera", camera); v("reverse", reverse); v("start", start);
    v("end", end); v("max_frames", max_frames); v("calib", calib); v("fps", fps);
  }
  void check() const;
};

/// Photometric calibration as TUM monoVO defines it: inverse response G^-1 (256 values) and
/// vignette V(x) in [0, 1]; irradiance = G^-1(I) / (V(x) * exposure).
struct PhotometricCalibration {
  std::vector<float> inverse_response;  ///< empty: linear
  cv::Mat vignette;                     ///< CV_32F, input size; empty: none
  bool empty() const { return inverse_response.empty() && vignette.empty(); }
};

class Dataset {
 public:
  virtual ~Dataset() = default;
  /// Number of frames after cutting and reversing.
  virtual size_t size() const = 0;
  /// Timestamp of frame i (in play order) in nanoseconds.
  virtual int64_t timestampNs(size_t i) const = 0;
  /// A name for frame i for messages (file name or "frame N").
  virtual std::string frameName(size_t i) const = 0;
  /// Loads frame i as an 8-bit grey image of the calibration's size, distorted as recorded.
  /// Throws InputError naming the file when it is missing or corrupt (the caller may skip it).
  virtual cv::Mat loadImage(size_t i) const = 0;
  /// Exposure time of frame i in milliseconds, when the dataset records it.
  virtual std::optional<double> exposureMs(size_t i) const { return std::nullopt; }
  virtual const CameraCalibration& calibration() const = 0;
  virtual const PhotometricCalibration& photometric() const;
  /// Ground truth camera-to-world poses for the selected camera, when the dataset has it
  /// (EuRoC: T_world_body * T_body_cam).
  virtual std::optional<Trajectory> groundTruth() const { return std::nullopt; }
  virtual std::string format() const = 0;
  virtual std::string path() const = 0;
  /// Undistortion the dataset asks for (TUM monoVO camera.txt: output size, crop/full); default {}.
  virtual UndistortOptions undistortOptions() const { return {}; }
  /// File the ground truth comes from ("" when there is none).
  virtual std::string groundTruthSource() const { return ""; }
  /// Index of play-order frame i in the dataset's original order (before cuts and reversing).
  virtual size_t originalIndex(size_t i) const { return i; }

 private:
  PhotometricCalibration no_photometric_;
};

/// Detects the layout of `path` (unless options.format says) and opens it.
/// Throws InputError with one clear line for a missing folder, an unknown layout, missing or bad
/// calibration, and empty, duplicated or decreasing timestamps.
std::unique_ptr<Dataset> openDataset(const std::string& path, const DatasetOptions& options = {});

/// Decodes an encoded image (PNG, JPEG, PNM, BMP or TIFF; other formats are refused) as 8-bit grey,
/// colour converted, 16-bit divided by 256, as the datasets read their frames. Throws InputError
/// naming `where` when it is empty, truncated, corrupt, of another format, or not `width` x `height`
/// (0 x 0: any size).
cv::Mat decodeGreyImage(const std::vector<uint8_t>& bytes, const std::string& where, int width, int height);

/// Reads only the ground truth of a dataset folder (for `eval --gt DATASET`), expressed for
/// `camera`. Throws InputError when the folder has none.
Trajectory readDatasetGroundTruth(const std::string& path, int camera = 0);

}  // namespace dsmloop
