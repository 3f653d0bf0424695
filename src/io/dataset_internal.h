#pragma once
// Shared pieces of the dataset readers (private to src/io).
#include <filesystem>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "dsmloop/io/dataset.h"

namespace dsmloop::detail {

namespace fs = std::filesystem;

struct FrameEntry {
  int64_t t_ns = 0;
  std::string file;  ///< image path (or a name for video frames)
  std::optional<double> exposure_ms;
};

/// Play-order indices into the original frame list: [start, end) cut, then reversed, then
/// max_frames. Throws InputError naming `path` when the selection is empty.
std::vector<size_t> selectFrames(size_t total, const DatasetOptions& options, const std::string& path);

/// Throws InputError(source, ...) when empty, duplicated or decreasing.
void checkTimestamps(const std::vector<int64_t>& t_ns, const std::string& source);

/// Parses decimal seconds ("1403715273.262142976", "1.037359e-01") into nanoseconds.
/// Returns false when the text is not a finite number.
bool parseSecondsNs(const std::string& s, int64_t& t_ns);
bool parseInt64(const std::string& s, int64_t& v);
std::string trim(const std::string& s);
std::vector<std::string> splitWs(const std::string& s);
std::vector<std::string> splitComma(const std::string& s);

/// Reads a file's lines; throws InputError when it cannot be opened.
std::vector<std::string> readLines(const std::string& path);

/// Reads an image as 8-bit grey (colour converted), checks its size. Throws InputError naming it.
/// (decodeGreyImage, dataset.h, does the same for encoded bytes.)
cv::Mat readGreyImage(const std::string& file, int width, int height);

/// Image files of a folder (png, jpg, jpeg, pgm, ppm, bmp, tif, tiff), sorted by name.
std::vector<std::string> listImages(const fs::path& dir);
bool isImageFile(const fs::path& p);

/// A dataset whose frames are image files.
class ListDataset : public Dataset {
 public:
  ListDataset(std::string format, std::string path, CameraCalibration calib, std::vector<FrameEntry> frames,
              const DatasetOptions& options);
  size_t size() const override { return order_.size(); }
  int64_t timestampNs(size_t i) const override { return frames_.at(order_.at(i)).t_ns; }
  std::string frameName(size_t i) const override;
  cv::Mat loadImage(size_t i) const override;
  std::optional<double> exposureMs(size_t i) const override { return frames_.at(order_.at(i)).exposure_ms; }
  const CameraCalibration& calibration() const override { return calib_; }
  const PhotometricCalibration& photometric() const override { return photometric_; }
  std::optional<Trajectory> groundTruth() const override { return gt_loader_ ? gt_loader_() : std::nullopt; }
  UndistortOptions undistortOptions() const override { return undistort_; }
  std::string format() const override { return format_; }
  std::string path() const override { return path_; }
  std::string groundTruthSource() const override { return gt_source_; }
  size_t originalIndex(size_t i) const override { return order_.at(i); }

  void setGroundTruth(std::string source, std::function<std::optional<Trajectory>()> loader) {
    gt_source_ = std::move(source);
    gt_loader_ = std::move(loader);
  }
  void setPhotometric(PhotometricCalibration p) { photometric_ = std::move(p); }
  void setUndistortOptions(const UndistortOptions& u) { undistort_ = u; }

 protected:
  std::string format_, path_;
  CameraCalibration calib_;
  std::vector<FrameEntry> frames_;
  std::vector<size_t> order_;
  PhotometricCalibration photometric_;
  UndistortOptions undistort_;
  std::string gt_source_;
  std::function<std::optional<Trajectory>()> gt_loader_;
};

/// Calibration for inputs without their own: options.calib, else the first of `candidates` that exists.
CameraCalibration findCalibration(const DatasetOptions& options, const std::vector<fs::path>& candidates,
                                  const std::string& path, const std::string& what);

std::unique_ptr<Dataset> openEuroc(const fs::path& root, const DatasetOptions& options);
std::unique_ptr<Dataset> openTumVo(const fs::path& root, const DatasetOptions& options);
std::unique_ptr<Dataset> openTumRgbd(const fs::path& root, const DatasetOptions& options);
std::unique_ptr<Dataset> openKitti(const fs::path& root, const DatasetOptions& options);
std::unique_ptr<Dataset> openFolder(const fs::path& root, const DatasetOptions& options);
std::unique_ptr<Dataset> openVideo(const fs::path& file, const DatasetOptions& options);

bool looksLikeEuroc(const fs::path& p);
bool looksLikeTumVo(const fs::path& p);
bool looksLikeTumRgbd(const fs::path& p);
bool looksLikeKitti(const fs::path& p);
bool looksLikeVideo(const fs::path& p);

}  // namespace dsmloop::detail
