// Image headers of the frame formats (see image_header.h): only what gives the size.
#include "dsmloop/io/image_header.h"

#include <algorithm>
#include <cctype>
#include <cstdlib>
#include <initializer_list>

namespace dsmloop {

namespace {

constexpr int64_t kMaxSide = 1 << 20;  // beyond any camera; the calibration's limit is lower

struct Reader {
  const std::vector<uint8_t>& b;
  bool little = true;
  bool has(size_t at, size_t n) const { return at <= b.size() && n <= b.size() - at; }
  uint32_t u16(size_t at) const {
    return little ? b[at] | (b[at + 1] << 8) : (b[at] << 8) | b[at + 1];
  }
  uint32_t u32(size_t at) const {
    return little ? u16(at) | (u16(at + 2) << 16) : (u16(at) << 16) | u16(at + 2);
  }
};

bool starts(const std::vector<uint8_t>& b, std::initializer_list<uint8_t> sig) {
  return b.size() >= sig.size() && std::equal(sig.begin(), sig.end(), b.begin());
}

bool png(const Reader& r, ImageHeader& h, std::string& problem) {
  // Signature, then the IHDR chunk: length 13, "IHDR", width and height (big-endian).
  if (!r.has(8, 16) || r.u32(8) != 13 || !std::equal(r.b.begin() + 12, r.b.begin() + 16, "IHDR")) {
    problem = "corrupt PNG header (no IHDR chunk)";
    return false;
  }
  h.width = static_cast<int>(std::min<uint32_t>(r.u32(16), INT32_MAX));
  h.height = static_cast<int>(std::min<uint32_t>(r.u32(20), INT32_MAX));
  return true;
}

bool jpeg(const Reader& r, ImageHeader& h, std::string& problem) {
  size_t at = 2;
  while (r.has(at, 2)) {
    if (r.b[at] != 0xff) break;
    const uint8_t m = r.b[at + 1];
    if (m == 0xff) {  // fill byte
      ++at;
      continue;
    }
    if (m == 0x01 || (m >= 0xd0 && m <= 0xd7)) {  // markers without a length
      at += 2;
      continue;
    }
    if (!r.has(at + 2, 2)) break;
    const uint32_t len = r.u16(at + 2);
    if (len < 2) break;
    const bool sof = m >= 0xc0 && m <= 0xcf && m != 0xc4 && m != 0xc8 && m != 0xcc;
    if (sof) {
      if (len < 7 || !r.has(at + 4, 5)) break;
      h.height = static_cast<int>(r.u16(at + 5));
      h.width = static_cast<int>(r.u16(at + 7));
      return true;
    }
    if (m == 0xd9 || m == 0xda) break;  // end of image, or scan data before any frame header
    at += 2 + len;
  }
  problem = "corrupt JPEG header (no frame header)";
  return false;
}

bool pnm(const Reader& r, ImageHeader& h, std::string& problem) {
  // "P5", then width and height as decimal text, with whitespace and # comments between.
  size_t at = 2;
  int64_t v[2] = {0, 0};
  for (int64_t& out : v) {
    for (;;) {
      while (at < r.b.size() && std::isspace(r.b[at])) ++at;
      if (at < r.b.size() && r.b[at] == '#') {
        while (at < r.b.size() && r.b[at] != '\n' && r.b[at] != '\r') ++at;
        continue;
      }
      break;
    }
    size_t digits = 0;
    for (; at < r.b.size() && std::isdigit(r.b[at]); ++at, ++digits)
      if (out <= kMaxSide) out = out * 10 + (r.b[at] - '0');  // beyond: kept above the limit
    if (digits == 0) {
      problem = "corrupt PNM header (no image size)";
      return false;
    }
  }
  h.width = static_cast<int>(std::min(v[0], kMaxSide + 1));
  h.height = static_cast<int>(std::min(v[1], kMaxSide + 1));
  return true;
}

bool bmp(const Reader& r, ImageHeader& h, std::string& problem) {
  if (!r.has(14, 12)) {
    problem = "corrupt BMP header (truncated)";
    return false;
  }
  const uint32_t info = r.u32(14);
  if (info == 12) {  // BITMAPCOREHEADER: 16-bit sizes
    h.width = static_cast<int>(r.u16(18));
    h.height = static_cast<int>(r.u16(20));
    return true;
  }
  if (info < 40) {
    problem = "corrupt BMP header (unknown header size " + std::to_string(info) + ")";
    return false;
  }
  const int64_t w = static_cast<int32_t>(r.u32(18)), ht = static_cast<int32_t>(r.u32(22));  // negative: top-down
  h.width = static_cast<int>(std::min<int64_t>(w < 0 ? -w : w, kMaxSide + 1));
  h.height = static_cast<int>(std::min<int64_t>(ht < 0 ? -ht : ht, kMaxSide + 1));
  return true;
}

bool tiff(Reader& r, ImageHeader& h, std::string& problem) {
  r.little = r.b[0] == 'I';
  const size_t ifd = r.u32(4);
  if (!r.has(ifd, 2)) {
    problem = "corrupt TIFF header (no image directory)";
    return false;
  }
  const size_t n = r.u16(ifd);
  if (!r.has(ifd + 2, n * 12)) {
    problem = "corrupt TIFF header (truncated image directory)";
    return false;
  }
  int64_t width = -1, height = -1, rows_per_strip = -1, tile_w = -1, tile_h = -1;
  for (size_t i = 0; i < n; ++i) {
    const size_t e = ifd + 2 + 12 * i;
    const uint32_t tag = r.u16(e), type = r.u16(e + 2), count = r.u32(e + 4);
    if (count != 1 || (type != 3 && type != 4)) continue;  // one SHORT or LONG
    const int64_t value = type == 3 ? r.u16(e + 8) : r.u32(e + 8);
    switch (tag) {
      case 256: width = value; break;
      case 257: height = value; break;
      case 278: rows_per_strip = value; break;
      case 322: tile_w = value; break;
      case 323: tile_h = value; break;
      default: break;
    }
  }
  if (width < 0 || height < 0) {
    problem = "corrupt TIFF header (no image width or length)";
    return false;
  }
  h.width = static_cast<int>(std::min(width, kMaxSide + 1));
  h.height = static_cast<int>(std::min(height, kMaxSide + 1));
  // OpenCV 4.6 allocates a strip of width x rows-per-strip pixels as the header says (the fuzzed
  // file: 19778 x 18761 x 4 bytes for a 12-row image). More rows per strip than the image has is
  // refused, except the TIFF default 2^32 - 1 ("the whole image is one strip"); tiles are at most
  // the image rounded up to 16, as writers pad them.
  const bool bad_strips = rows_per_strip > height && rows_per_strip != 0xffffffffll;
  const bool bad_tiles = (tile_w >= 0 || tile_h >= 0) &&
                         (tile_w > ((width + 15) / 16) * 16 || tile_h > ((height + 15) / 16) * 16);
  if (bad_strips || bad_tiles) {
    problem = "corrupt TIFF header (strips or tiles larger than the image)";
    return false;
  }
  return true;
}

}  // namespace

bool readImageHeader(const std::vector<uint8_t>& bytes, ImageHeader& header, std::string& problem) {
  Reader r{bytes};
  r.little = false;
  header = {};
  bool ok = false;
  if (starts(bytes, {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'})) {
    header.format = "PNG";
    ok = png(r, header, problem);
  } else if (starts(bytes, {0xff, 0xd8, 0xff})) {
    header.format = "JPEG";
    ok = jpeg(r, header, problem);
  } else if (bytes.size() >= 3 && bytes[0] == 'P' && bytes[1] >= '1' && bytes[1] <= '6' && std::isspace(bytes[2])) {
    header.format = "PNM";
    ok = pnm(r, header, problem);
  } else if (starts(bytes, {'B', 'M'})) {
    header.format = "BMP";
    r.little = true;
    ok = bmp(r, header, problem);
  } else if (starts(bytes, {'I', 'I', 0x2a, 0x00}) || starts(bytes, {'M', 'M', 0x00, 0x2a})) {
    header.format = "TIFF";
    ok = bytes.size() >= 8 && tiff(r, header, problem);
    if (bytes.size() < 8) problem = "corrupt TIFF header (truncated)";
  } else {
    problem = "corrupt, or not a supported format: frames are read from PNG, JPEG, PNM, BMP or TIFF";
    return false;
  }
  if (ok && (header.width <= 0 || header.height <= 0)) {
    problem = "corrupt " + header.format + " header (image size " + std::to_string(header.width) + "x" +
              std::to_string(header.height) + ")";
    ok = false;
  }
  return ok;
}

}  // namespace dsmloop
