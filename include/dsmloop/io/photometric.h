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

}  // namespace dsmloop
