// Dataset opening: layout detection, frame selection (cuts, reverse), shared helpers.
#include "dsmloop/io/dataset.h"

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <fstream>
#include <sstream>

#include "dataset_internal.h"
#include "dsmloop/io/image_header.h"
#include "dsmloop/util/error.h"
#include "dsmloop/util/options.h"

namespace dsmloop {

void DatasetOptions::check() const {
  static const char* kFormats[] = {"auto", "euroc", "tumvo", "tumrgbd", "kitti", "folder", "video"};
  requireOption(std::find(std::begin(kFormats), std::end(kFormats), format) != std::end(kFormats), "dataset.format",
                "'" + format + "' is not one of auto, euroc, tumvo, tumrgbd, kitti, folder, video");
  requireOption(camera == 0 || camera == 1, "dataset.camera", "must be 0 or 1");
  requireOption(start >= 0, "dataset.start", "must be >= 0");
  requireOption(end == -1 || end > start, "dataset.end", "must be -1 (to the end) or greater than start");
  requireOption(max_frames == -1 || max_frames > 0, "dataset.max_frames", "must be -1 (no limit) or > 0");
  requireOption(std::isfinite(fps) && fps >= 0, "dataset.fps", "must be >= 0 (0 = 20 Hz)");
}

namespace detail {

std::string trim(const std::string& s) {
  const auto b = s.find_first_not_of(" \t\r\n");
  if (b == std::string::npos) return "";
  const auto e = s.find_last_not_of(" \t\r\n");
  return s.substr(b, e - b + 1);
}

std::vector<std::string> splitWs(const std::string& s) {
  std::istringstream is(s);
  std::vector<std::string> out;
  std::string t;
  while (is >> t) out.push_back(t);
  return out;
}

std::vector<std::string> splitComma(const std::string& s) {
  std::vector<std::string> out;
  std::string cur;
  for (char c : s) {
    if (c == ',') {
      out.push_back(trim(cur));
      cur.clear();
    } else {
      cur += c;
    }
  }
  out.push_back(trim(cur));
  return out;
}

bool parseInt64(const std::string& s, int64_t& v) {
  if (s.empty()) return false;
  size_t i = 0;
  bool neg = false;
  if (s[0] == '-' || s[0] == '+') neg = s[0] == '-', i = 1;
  if (i >= s.size()) return false;
  int64_t r = 0;
  for (; i < s.size(); ++i) {
    if (!std::isdigit(static_cast<unsigned char>(s[i]))) return false;
    if (r > (INT64_MAX - 9) / 10) return false;
    r = r * 10 + (s[i] - '0');
  }
  v = neg ? -r : r;
  return true;
}

bool parseSecondsNs(const std::string& s, int64_t& t_ns) {
  if (s.empty()) return false;
  if (s.find_first_of("eE") != std::string::npos) {
    char* end = nullptr;
    const long double v = std::strtold(s.c_str(), &end);
    if (end == s.c_str() || *end != '\0' || !std::isfinite(static_cast<double>(v)) || std::fabs(v) > 9.2e9) return false;
    t_ns = static_cast<int64_t>(std::llround(v * 1e9L));
    return true;
  }
  // Exact decimal: integer part and up to 9 fraction digits (more are rounded).
  size_t i = 0;
  bool neg = false;
  if (s[0] == '-' || s[0] == '+') neg = s[0] == '-', i = 1;
  const size_t dot = s.find('.', i);
  const std::string ip = s.substr(i, dot == std::string::npos ? std::string::npos : dot - i);
  std::string fp = dot == std::string::npos ? "" : s.substr(dot + 1);
  if (ip.empty() && fp.empty()) return false;
  for (char c : ip)
    if (!std::isdigit(static_cast<unsigned char>(c))) return false;
  for (char c : fp)
    if (!std::isdigit(static_cast<unsigned char>(c))) return false;
  if (ip.size() > 10) return false;
  int64_t sec = 0;
  for (char c : ip) sec = sec * 10 + (c - '0');
  int64_t frac = 0;
  bool round_up = false;
  if (fp.size() > 9) {
    round_up = fp[9] >= '5';
    fp.resize(9);
  }
  for (size_t k = 0; k < 9; ++k) frac = frac * 10 + (k < fp.size() ? fp[k] - '0' : 0);
  int64_t v = sec * 1000000000LL + frac + (round_up ? 1 : 0);
  t_ns = neg ? -v : v;
  return true;
}

std::vector<std::string> readLines(const std::string& path) {
  std::ifstream f(path);
  if (!f) throw InputError(path, std::filesystem::exists(path) ? "cannot read file" : "no such file");
  std::vector<std::string> lines;
  std::string l;
  while (std::getline(f, l)) {
    if (!l.empty() && l.back() == '\r') l.pop_back();
    lines.push_back(l);
  }
  if (f.bad()) throw InputError(path, "cannot read file");
  return lines;
}

void checkTimestamps(const std::vector<int64_t>& t_ns, const std::string& source) {
  if (t_ns.empty()) throw InputError(source, "no frames (no timestamps)");
  for (size_t i = 1; i < t_ns.size(); ++i) {
    if (t_ns[i] == t_ns[i - 1])
      throw InputError(source, "duplicated timestamp " + std::to_string(t_ns[i]) + " ns (frames " +
                                   std::to_string(i - 1) + " and " + std::to_string(i) + ")");
    if (t_ns[i] < t_ns[i - 1])
      throw InputError(source, "timestamps go backwards at frame " + std::to_string(i) + " (" +
                                   std::to_string(t_ns[i]) + " ns after " + std::to_string(t_ns[i - 1]) + " ns)");
  }
}

std::vector<size_t> selectFrames(size_t total, const DatasetOptions& o, const std::string& path) {
  o.check();
  const size_t start = static_cast<size_t>(o.start);
  const size_t end = o.end < 0 ? total : std::min(total, static_cast<size_t>(o.end));
  if (start >= end)
    throw InputError(path, "no frames selected (start " + std::to_string(o.start) + ", end " + std::to_string(o.end) +
                               ", the sequence has " + std::to_string(total) + " frames)");
  std::vector<size_t> idx;
  for (size_t i = start; i < end; ++i) idx.push_back(i);
  if (o.reverse) std::reverse(idx.begin(), idx.end());
  if (o.max_frames > 0 && idx.size() > static_cast<size_t>(o.max_frames)) idx.resize(o.max_frames);
  return idx;
}

bool isImageFile(const fs::path& p) {
  std::string ext = p.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return std::tolower(c); });
  static const char* kExt[] = {".png", ".jpg", ".jpeg", ".pgm", ".ppm", ".bmp", ".tif", ".tiff"};
  return std::find(std::begin(kExt), std::end(kExt), ext) != std::end(kExt);
}

std::vector<std::string> listImages(const fs::path& dir) {
  std::vector<std::string> out;
  std::error_code ec;
  for (fs::directory_iterator it(dir, ec), e; !ec && it != e; it.increment(ec)) {
    if (it->is_regular_file(ec) && isImageFile(it->path())) out.push_back(it->path().string());
  }
  if (ec) throw InputError(dir.string(), "cannot list folder: " + ec.message());
  std::sort(out.begin(), out.end());
  return out;
}

cv::Mat readGreyImage(const std::string& file, int width, int height) {
  std::error_code ec;
  if (!fs::is_regular_file(file, ec)) throw InputError(file, "image file is missing");
  std::ifstream f(file, std::ios::binary);
  if (!f) throw InputError(file, "cannot open image file");
  std::vector<uint8_t> bytes((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  if (f.bad()) throw InputError(file, "cannot read image file");
  return decodeGreyImage(bytes, file, width, height);
}

ListDataset::ListDataset(std::string format, std::string path, CameraCalibration calib,
                         std::vector<FrameEntry> frames, const DatasetOptions& options)
    : format_(std::move(format)), path_(std::move(path)), calib_(std::move(calib)), frames_(std::move(frames)) {
  order_ = selectFrames(frames_.size(), options, path_);
}

std::string ListDataset::frameName(size_t i) const {
  return fs::path(frames_.at(order_.at(i)).file).filename().string();
}

cv::Mat ListDataset::loadImage(size_t i) const {
  return readGreyImage(frames_.at(order_.at(i)).file, calib_.width, calib_.height);
}

CameraCalibration findCalibration(const DatasetOptions& options, const std::vector<fs::path>& candidates,
                                  const std::string& path, const std::string& what) {
  if (!options.calib.empty()) {
    if (!fs::exists(options.calib)) throw InputError(options.calib, "calibration file does not exist");
    return readCalibrationYaml(options.calib);
  }
  for (const auto& c : candidates)
    if (fs::is_regular_file(c)) return readCalibrationYaml(c.string());
  std::string names;
  for (const auto& c : candidates) names += (names.empty() ? "" : ", ") + c.filename().string();
  throw InputError(path, what + " needs a calibration: pass --calib FILE.yaml" +
                             (names.empty() ? std::string() : " (or put one of " + names + " beside it)"));
}

bool looksLikeVideo(const fs::path& p) {
  std::string ext = p.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return std::tolower(c); });
  static const char* kExt[] = {".mp4", ".avi", ".mov", ".mkv", ".webm", ".m4v", ".mpg", ".mpeg", ".wmv", ".mjpg", ".mjpeg"};
  return std::find(std::begin(kExt), std::end(kExt), ext) != std::end(kExt);
}

}  // namespace detail

cv::Mat decodeGreyImage(const std::vector<uint8_t>& bytes, const std::string& where, int width, int height) {
  if (bytes.empty()) throw InputError(where, "image file is empty");
  // The header first (image_header.h): a format frames are not read from, or a size other than
  // the calibration's, is refused before a decoder allocates what the header claims.
  ImageHeader header;
  std::string problem;
  if (!readImageHeader(bytes, header, problem)) throw InputError(where, "cannot decode image (" + problem + ")");
  if ((width > 0 || height > 0) && (header.width != width || header.height != height))
    throw InputError(where, "image is " + std::to_string(header.width) + "x" + std::to_string(header.height) +
                                ", the calibration says " + std::to_string(width) + "x" + std::to_string(height));
  // libjpeg decodes a truncated JPEG with only a warning, filling the rest with grey: refuse a
  // JPEG without its end-of-image marker (trailing padding allowed).
  if (header.format == "JPEG") {
    size_t n = bytes.size();
    while (n > 2 && (bytes[n - 1] == 0x00 || bytes[n - 1] == '\n' || bytes[n - 1] == '\r' || bytes[n - 1] == ' ')) --n;
    if (n < 4 || bytes[n - 2] != 0xFF || bytes[n - 1] != 0xD9)
      throw InputError(where, "cannot decode image (truncated JPEG: no end-of-image marker)");
  }
  cv::Mat img;
  try {
    img = cv::imdecode(bytes, cv::IMREAD_GRAYSCALE);
  } catch (const cv::Exception&) {
    throw InputError(where, "cannot decode image (corrupt?)");
  }
  if (img.empty()) throw InputError(where, "cannot decode image (corrupt or not an image)");
  // IMREAD_GRAYSCALE gives 8-bit grey for the usual formats (16-bit divided by 256), but some
  // decoders ignore it: Radiance HDR came back as 3 channels (found by fuzzing).
  if (img.channels() == 3 || img.channels() == 4) {
    cv::Mat g;
    cv::cvtColor(img, g, img.channels() == 3 ? cv::COLOR_BGR2GRAY : cv::COLOR_BGRA2GRAY);
    img = g;
  } else if (img.channels() != 1) {
    throw InputError(where, "image has " + std::to_string(img.channels()) + " channels (expected grey or colour)");
  }
  if (img.depth() == CV_16U) {
    cv::Mat g;
    img.convertTo(g, CV_8U, 1.0 / 256.0);
    img = g;
  } else if (img.depth() != CV_8U) {
    throw InputError(where, "image has floating-point or signed pixels (an HDR image?): convert it to 8 or 16 bits");
  }
  if ((width > 0 || height > 0) && (img.cols != width || img.rows != height))
    throw InputError(where, "image is " + std::to_string(img.cols) + "x" + std::to_string(img.rows) +
                                ", the calibration says " + std::to_string(width) + "x" + std::to_string(height));
  return img;
}

std::unique_ptr<Dataset> openDataset(const std::string& path_in, const DatasetOptions& options) {
  using namespace detail;
  options.check();
  std::string path = path_in;
  while (path.size() > 1 && path.back() == '/') path.pop_back();
  std::error_code ec;
  const fs::path p(path);
  if (path.empty()) throw InputError("dataset: no path given");
  if (!fs::exists(p, ec)) throw InputError(path, "no such file or directory");
  std::string fmt = options.format;
  if (fmt == "auto") {
    if (fs::is_regular_file(p, ec)) {
      if (!looksLikeVideo(p))
        throw InputError(path, "unknown input: a file that is not a video (expected a dataset folder or a video)");
      fmt = "video";
    } else if (fs::is_directory(p, ec)) {
      if (looksLikeEuroc(p)) fmt = "euroc";
      else if (looksLikeTumVo(p)) fmt = "tumvo";
      else if (looksLikeTumRgbd(p)) fmt = "tumrgbd";
      else if (looksLikeKitti(p)) fmt = "kitti";
      else if (!listImages(p).empty()) fmt = "folder";
      else
        throw InputError(path,
                         "unknown dataset layout (expected EuRoC mav0/, TUM monoVO images/+times.txt+camera.txt, "
                         "TUM RGB-D rgb.txt, KITTI image_0/+calib.txt+times.txt, or a folder of images)");
    } else {
      throw InputError(path, "not a file or directory");
    }
  }
  if (fmt == "video") {
    if (!fs::is_regular_file(p, ec)) throw InputError(path, "format video needs a video file");
    return openVideo(p, options);
  }
  if (!fs::is_directory(p, ec)) throw InputError(path, "format " + fmt + " needs a folder");
  {
    fs::directory_iterator it(p, ec);
    if (ec) throw InputError(path, "cannot read folder: " + ec.message());
  }
  if (fmt == "euroc") return openEuroc(p, options);
  if (fmt == "tumvo") return openTumVo(p, options);
  if (fmt == "tumrgbd") return openTumRgbd(p, options);
  if (fmt == "kitti") return openKitti(p, options);
  if (fmt == "folder") return openFolder(p, options);
  throw InputError(path, "unknown format '" + fmt + "'");
}

Trajectory readDatasetGroundTruth(const std::string& path, int camera) {
  DatasetOptions o;
  o.camera = camera;
  auto ds = openDataset(path, o);
  auto gt = ds->groundTruth();
  if (!gt || gt->empty()) throw InputError(path, "the dataset has no ground truth");
  return *gt;
}

}  // namespace dsmloop
