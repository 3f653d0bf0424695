#pragma once
// Photometric calibration as TUM monoVO / DSO define it: pcalib.txt holds the inverse response
// G^-1 (256 increasing values on one line, rescaled to [0, 255]), vignette.png the vignette V(x)
// (8 or 16 bit, rescaled so that its maximum is 1). Irradiance = G^-1(I) / V(x); the exposure time
// is kept per frame and left to the tracker's affine brightness model.
#include <string>

#include <opencv2/core.hpp>

#include "dsmloop/io/dataset.h"

namespace dsmloop {

/// Reads pcalib.txt (may be "" for a linear response) and vignette.png (may be "" for none) for
/// an input image of width x height. Throws InputError naming the file on any problem.
PhotometricCalibration readPhotometricCalibration(const std::string& pcalib_path,
                                                  const std::string& vignette_path, int width, int height);

/// Applies the calibration to an 8-bit grey image of the input size: CV_32F, G^-1(I) / V(x).
/// With an empty calibration it is the plain conversion to float (values 0..255).
cv::Mat applyPhotometric(const PhotometricCalibration& calib, const cv::Mat& grey8);

/// Steps per grey level of the grid the irradiance is rounded to before tracking: 1/4 grey
/// level, a rounding error of 0.07 grey levels (RMS), 20x below a camera's noise, and as fine as
/// the 8-bit input down to grey level 20 under a gamma-1.8 response (G^-1 packs the darkest
/// levels closest). On that grid a float image is an exact 16-bit image, which CompactImage
/// keeps losslessly as a 16-bit PNG (2x the 8-bit PNG on a noisy image; 1/8 would be 2.6x, the
/// raw floats 8.7x).
constexpr int kIrradianceSteps = 4;

/// A CV_32F irradiance image in grid steps: CV_16U, rounded to the nearest step, clamped to
/// [0, 65535].
cv::Mat irradianceToSteps(const cv::Mat& irradiance);
/// Grid steps (CV_16U) back to irradiance (CV_32F, exactly k / kIrradianceSteps).
cv::Mat stepsToIrradiance(const cv::Mat& steps);
/// Rounds a CV_32F image to the grid of kIrradianceSteps steps, clamped to [0, 65535 / steps].
cv::Mat quantiseIrradiance(const cv::Mat& irradiance);

}  // namespace dsmloop
