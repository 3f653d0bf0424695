#pragma once
// A prefetching frame stream: a background thread loads, (photometrically corrects and)
// undistorts the next frames of a Dataset into a bounded queue, so that decoding overlaps with
// tracking and memory does not grow with the sequence length.
//
// Image type: with photometric calibration (dataset.photometric() not empty, and
// options.photometric) the image is CV_32F irradiance G^-1(I) / V(x); otherwise CV_8U grey,
// or CV_32F (0..255) when options.to_float is set. Always undistorted into camera().
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <exception>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include <opencv2/core.hpp>

#include "dsmloop/io/camera.h"
#include "dsmloop/io/dataset.h"

namespace dsmloop {

struct FrameStreamOptions {
  int queue_capacity = 8;     ///< frames decoded ahead (bounded: the producer waits when full)
  bool photometric = true;    ///< apply the dataset's photometric calibration when it has one
  bool to_float = false;      ///< without photometric calibration, deliver CV_32F (0..255) anyway
  bool return_corrupt = false;  ///< deliver corrupt frames (flagged, empty image) instead of skipping them
  /// A frame whose pixels all lie within this many grey levels (fully dark, saturated, a blank
  /// from a dropped camera frame) has nothing to track: it is named and skipped like a corrupt
  /// one. -1: off.
  int blank_max_range = 2;
  UndistortOptions undistort;   ///< output camera; {} = the dataset's own request

  template <class V>
  void visit(V& v) {
    v("queue_capacity", queue_capacity); v("photometric", photometric); v("to_float", to_float);
    v("return_corrupt", return_corrupt); v("blank_max_range", blank_max_range); v("undistort", undistort);
  }
  void check() const;
};

struct StreamFrame {
  size_t index = 0;             ///< play-order index in the dataset
  int64_t t_ns = 0;
  std::string name;             ///< dataset.frameName(index)
  cv::Mat image;                ///< undistorted (empty when corrupt)
  std::optional<double> exposure_ms;
  bool corrupt = false;         ///< only delivered with return_corrupt
  std::string error;            ///< why it is corrupt
};

struct SkippedFrame {
  size_t index = 0;
  std::string name;
  std::string reason;  ///< the InputError message (names the file)
};

class FrameStream {
 public:
  /// Starts the producer thread. The dataset must outlive the stream.
  explicit FrameStream(const Dataset& dataset, const FrameStreamOptions& options = {});
  ~FrameStream();
  FrameStream(const FrameStream&) = delete;
  FrameStream& operator=(const FrameStream&) = delete;

  /// The next frame in play order; std::nullopt at the end. Corrupt frames are skipped (logged
  /// with a warning, counted) unless return_corrupt. Rethrows unexpected producer errors.
  std::optional<StreamFrame> next();
  /// Stops the producer (next() then returns nullopt). Called by the destructor.
  void stop();

  const PinholeCamera& camera() const { return undistorter_.output(); }
  const Undistorter& undistorter() const { return undistorter_; }
  size_t size() const { return dataset_.size(); }
  /// Corrupt frames met so far by next() (skipped or delivered flagged).
  size_t skippedCount() const;
  std::vector<SkippedFrame> skipped() const;
  /// Largest number of frames that were waiting in the queue at once (<= queue_capacity).
  size_t maxQueued() const;

 private:
  void produce();
  StreamFrame prepare(size_t i) const;

  const Dataset& dataset_;
  FrameStreamOptions options_;
  Undistorter undistorter_;
  bool use_photometric_ = false;

  mutable std::mutex mutex_;
  std::condition_variable cv_;
  std::deque<StreamFrame> queue_;
  bool stop_ = false;
  bool done_ = false;
  std::exception_ptr error_;
  size_t max_queued_ = 0;
  std::vector<SkippedFrame> skipped_;
  std::thread thread_;
};

}  // namespace dsmloop
