// Input throughput: frames per second of decoding alone, undistortion alone, and the prefetching
// FrameStream (decode + undistort in its background thread) on real datasets.
//   build/bench/io_bench [DATASET ...]   (default, run from the project root: the desk, kitti00 and
//   EuRoC micro sequences in ../shared/data)
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include "dsmloop/io/dataset.h"
#include "dsmloop/io/frame_stream.h"
#include "dsmloop/util/error.h"

using namespace dsmloop;
using Clock = std::chrono::steady_clock;

namespace {
double seconds(Clock::time_point a, Clock::time_point b) { return std::chrono::duration<double>(b - a).count(); }

void benchDataset(const std::string& path) {
  auto ds = openDataset(path);
  const size_t n = ds->size();
  const Undistorter und(ds->calibration(), ds->undistortOptions());
  std::printf("%s (%s, %zu frames, %dx%d -> %dx%d%s)\n", path.c_str(), ds->format().c_str(), n,
              ds->calibration().width, ds->calibration().height, und.output().width, und.output().height,
              und.isIdentity() ? ", no undistortion" : "");

  // 1. Decoding only (first pass also warms the file cache; the second is timed).
  std::vector<cv::Mat> images;
  for (size_t i = 0; i < n; ++i) ds->loadImage(i);
  auto t0 = Clock::now();
  for (size_t i = 0; i < n; ++i) images.push_back(ds->loadImage(i));
  auto t1 = Clock::now();
  const double decode = n / seconds(t0, t1);

  // 2. Undistortion only (8-bit), on the decoded images.
  t0 = Clock::now();
  size_t checksum = 0;
  for (const auto& im : images) checksum += und.undistort(im).at<uint8_t>(im.rows / 2, im.cols / 2);
  t1 = Clock::now();
  const double undist = n / seconds(t0, t1);
  images.clear();

  // 3. The prefetching stream, consumer doing nothing: decode + undistort end to end.
  t0 = Clock::now();
  size_t got = 0;
  {
    FrameStream s(*ds);
    while (auto f = s.next()) {
      ++got;
      checksum += f->image.at<uint8_t>(0, 0);
    }
  }
  t1 = Clock::now();
  const double stream = got / seconds(t0, t1);

  // 4. The same stream delivering CV_32F.
  FrameStreamOptions fo;
  fo.to_float = true;
  t0 = Clock::now();
  {
    FrameStream s(*ds, fo);
    while (auto f = s.next()) checksum += static_cast<size_t>(f->image.at<float>(0, 0));
  }
  t1 = Clock::now();
  const double stream_f = got / seconds(t0, t1);
  std::printf("  decode %.1f fps | undistort %.1f fps | stream (8-bit) %.1f fps | stream (float) %.1f fps  [%zu]\n",
              decode, undist, stream, stream_f, checksum % 10);
}
}  // namespace

int main(int argc, char** argv) {
  std::vector<std::string> paths;
  for (int i = 1; i < argc; ++i) paths.push_back(argv[i]);
  if (paths.empty()) {
    const std::string shared = "../shared/data";  // relative to the project root
    for (const char* name : {"desk_checkerboard", "kitti00_0-199", "euroc_V1_01_micro"})
      if (std::filesystem::exists(shared + "/" + name)) paths.push_back(shared + "/" + name);
    if (paths.empty()) {
      std::fprintf(stderr, "io_bench: no dataset given and none found in %s\n", shared.c_str());
      return 2;
    }
  }
  try {
    for (const auto& p : paths) benchDataset(p);
  } catch (const InputError& e) {
    std::fprintf(stderr, "io_bench: error: %s\n", e.what());
    return 2;
  }
  return 0;
}
