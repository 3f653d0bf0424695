#include "dsmloop/io/photometric.h"

#include <opencv2/imgcodecs.hpp>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "dsmloop/util/error.h"

namespace dsmloop {

const PhotometricCalibration& Dataset::photometric() const { return no_photometric_; }

namespace {
constexpr float kMinVignette = 1e-3f;  // vignette values are clamped to this before dividing
}

PhotometricCalibration readPhotometricCalibration(const std::string& pcalib_path,
                                                  const std::string& vignette_path, int width, int height) {
  PhotometricCalibration pc;
  if (!pcalib_path.empty()) {
    std::ifstream f(pcalib_path);
    if (!f) throw InputError(pcalib_path, "cannot open file");
    std::string line;
    std::getline(f, line);
    std::istringstream is(line);
    std::vector<double> g;
    std::string tok;
    while (is >> tok) {
      char* end = nullptr;
      const double v = std::strtod(tok.c_str(), &end);
      if (end == tok.c_str() || *end != '\0' || !std::isfinite(v))
        throw InputError(pcalib_path, "not a number: '" + tok + "'");
      g.push_back(v);
    }
    if (g.size() != 256)
      throw InputError(pcalib_path, "expected 256 inverse response values on the first line, got " + std::to_string(g.size()));
    for (size_t i = 1; i < g.size(); ++i)
      if (!(g[i] > g[i - 1]))
        throw InputError(pcalib_path, "inverse response must strictly increase (value " + std::to_string(i) + ")");
    const double lo = g.front(), hi = g.back();
    pc.inverse_response.resize(256);
    for (size_t i = 0; i < 256; ++i) pc.inverse_response[i] = static_cast<float>(255.0 * (g[i] - lo) / (hi - lo));
  }
  if (!vignette_path.empty()) {
    if (!std::filesystem::exists(vignette_path)) throw InputError(vignette_path, "no such file");
    const cv::Mat v = cv::imread(vignette_path, cv::IMREAD_ANYDEPTH | cv::IMREAD_GRAYSCALE);
    if (v.empty()) throw InputError(vignette_path, "cannot read the vignette image (corrupt or not an image)");
    if (v.cols != width || v.rows != height)
      throw InputError(vignette_path, "vignette is " + std::to_string(v.cols) + "x" + std::to_string(v.rows) +
                                          ", images are " + std::to_string(width) + "x" + std::to_string(height));
    if (v.depth() != CV_8U && v.depth() != CV_16U) throw InputError(vignette_path, "vignette must be 8 or 16 bit");
    cv::Mat vf;
    v.convertTo(vf, CV_32F);
    double mx = 0;
    cv::minMaxLoc(vf, nullptr, &mx);
    if (mx <= 0) throw InputError(vignette_path, "vignette is all zero");
    vf *= 1.0 / mx;
    cv::max(vf, kMinVignette, vf);
    pc.vignette = vf;
  }
  return pc;
}

cv::Mat applyPhotometric(const PhotometricCalibration& calib, const cv::Mat& grey8) {
  if (grey8.empty() || grey8.type() != CV_8UC1) throw InputError("photometric calibration: expected an 8-bit grey image");
  cv::Mat out(grey8.rows, grey8.cols, CV_32F);
  float lut[256];
  for (int i = 0; i < 256; ++i) lut[i] = calib.inverse_response.empty() ? static_cast<float>(i) : calib.inverse_response[i];
  const bool vig = !calib.vignette.empty();
  if (vig && (calib.vignette.rows != grey8.rows || calib.vignette.cols != grey8.cols))
    throw InputError("photometric calibration: vignette size differs from the image size");
  for (int y = 0; y < grey8.rows; ++y) {
    const uint8_t* src = grey8.ptr<uint8_t>(y);
    float* dst = out.ptr<float>(y);
    const float* v = vig ? calib.vignette.ptr<float>(y) : nullptr;
    for (int x = 0; x < grey8.cols; ++x) dst[x] = vig ? lut[src[x]] / v[x] : lut[src[x]];
  }
  return out;
}

cv::Mat irradianceToSteps(const cv::Mat& irradiance) {
  CV_Assert(irradiance.type() == CV_32FC1);
  cv::Mat steps;
  irradiance.convertTo(steps, CV_16U, kIrradianceSteps);  // rounds to nearest, saturates at 0 and 65535
  return steps;
}

cv::Mat stepsToIrradiance(const cv::Mat& steps) {
  CV_Assert(steps.type() == CV_16UC1);
  cv::Mat out;
  steps.convertTo(out, CV_32F, 1.0 / kIrradianceSteps);  // exact: k / 4 for k < 2^24
  return out;
}

cv::Mat quantiseIrradiance(const cv::Mat& irradiance) { return stepsToIrradiance(irradianceToSteps(irradiance)); }

}  // namespace dsmloop
