#pragma once
// The format and size of an encoded image, read from its header before any decoder runs.
//
// OpenCV decodes whatever format the bytes' signature names and allocates what the header says:
// a fuzzed 208-byte TIFF (19778 pixels wide, 18761 rows per strip) made it allocate 1.5 GB, a
// 547-byte OpenEXR header 1.9 GB. The frame readers read the header first, refuse formats that
// camera frames do not come in, and compare the size with the calibration's before decoding.
#include <cstdint>
#include <string>
#include <vector>

namespace dsmloop {

struct ImageHeader {
  std::string format;  ///< "PNG", "JPEG", "PNM", "BMP" or "TIFF"
  int width = 0, height = 0;
};

/// Reads the header of PNG, JPEG, PNM (P1-P6), BMP or TIFF bytes. Returns false with `problem`
/// set (one phrase, for an error message) for another format, a truncated or inconsistent header,
/// or (TIFF) strips or tiles far beyond the image, which the decoder would allocate.
bool readImageHeader(const std::vector<uint8_t>& bytes, ImageHeader& header, std::string& problem);

}  // namespace dsmloop
