#include "dsmloop/io/zip_reader.h"

#include <zlib.h>

#include <algorithm>
#include <fstream>

#include "dsmloop/util/error.h"

namespace dsmloop {

namespace {
uint16_t le16(const uint8_t* p) { return static_cast<uint16_t>(p[0] | (p[1] << 8)); }
uint32_t le32(const uint8_t* p) {
  return static_cast<uint32_t>(p[0]) | (static_cast<uint32_t>(p[1]) << 8) | (static_cast<uint32_t>(p[2]) << 16) |
         (static_cast<uint32_t>(p[3]) << 24);
}
}  // namespace

ZipReader::ZipReader(std::string path) : path_(std::move(path)) {
  std::ifstream f(path_, std::ios::binary);
  if (!f) throw InputError(path_, "cannot open archive");
  f.seekg(0, std::ios::end);
  const int64_t size = f.tellg();
  if (size < 22) throw InputError(path_, "not a zip archive (too short)");
  const int64_t tail = std::min<int64_t>(size, 65535 + 22);
  std::vector<uint8_t> buf(tail);
  f.seekg(size - tail);
  f.read(reinterpret_cast<char*>(buf.data()), tail);
  if (!f) throw InputError(path_, "cannot read archive");
  int64_t eocd = -1;
  for (int64_t i = tail - 22; i >= 0; --i)
    if (le32(&buf[i]) == 0x06054b50) {
      eocd = i;
      break;
    }
  if (eocd < 0) throw InputError(path_, "not a zip archive (no end of central directory)");
  const uint8_t* e = &buf[eocd];
  const uint16_t count = le16(e + 10);
  const uint32_t cd_size = le32(e + 12), cd_offset = le32(e + 16);
  if (cd_offset == 0xffffffffu || count == 0xffff) throw InputError(path_, "ZIP64 archives are not supported");
  if (static_cast<int64_t>(cd_offset) + cd_size > size) throw InputError(path_, "truncated zip archive");
  std::vector<uint8_t> cd(cd_size);
  f.seekg(cd_offset);
  f.read(reinterpret_cast<char*>(cd.data()), cd_size);
  if (!f) throw InputError(path_, "cannot read the zip central directory");
  size_t pos = 0;
  for (uint16_t k = 0; k < count; ++k) {
    if (pos + 46 > cd.size() || le32(&cd[pos]) != 0x02014b50) throw InputError(path_, "corrupt zip central directory");
    const uint8_t* c = &cd[pos];
    Entry en;
    const uint16_t flags = le16(c + 8);
    en.method = le16(c + 10);
    en.crc = le32(c + 16);
    en.compressed = le32(c + 20);
    en.uncompressed = le32(c + 24);
    const uint16_t nlen = le16(c + 28), xlen = le16(c + 30), clen = le16(c + 32);
    en.local_offset = le32(c + 42);
    if (pos + 46 + nlen > cd.size()) throw InputError(path_, "corrupt zip central directory");
    std::string name(reinterpret_cast<const char*>(c + 46), nlen);
    pos += 46 + nlen + xlen + clen;
    if (name.empty() || name.back() == '/') continue;  // folder
    if (flags & 1) throw InputError(path_, "encrypted zip entries are not supported (" + name + ")");
    names_.push_back(name);
    entries_[name] = en;
  }
}

std::vector<uint8_t> ZipReader::read(const std::string& name) const {
  const std::string where = path_ + ":" + name;
  auto it = entries_.find(name);
  if (it == entries_.end()) throw InputError(where, "no such entry in the archive");
  const Entry& en = it->second;
  std::ifstream f(path_, std::ios::binary);
  if (!f) throw InputError(path_, "cannot open archive");
  f.seekg(0, std::ios::end);
  const uint64_t archive_size = static_cast<uint64_t>(f.tellg());
  uint8_t lh[30];
  f.seekg(en.local_offset);
  f.read(reinterpret_cast<char*>(lh), 30);
  if (!f || le32(lh) != 0x04034b50) throw InputError(where, "corrupt zip entry header");
  const uint64_t data_offset = en.local_offset + 30 + le16(lh + 26) + le16(lh + 28);
  // Sizes come from the archive: check them before allocating (a few bytes can claim 4 GB).
  if (data_offset > archive_size || en.compressed > archive_size - data_offset)
    throw InputError(where, "truncated zip entry");
  if (en.method == 8 && en.uncompressed / 1032 > en.compressed)  // deflate expands at most 1032:1
    throw InputError(where, "corrupt zip entry (uncompressed size too large for its compressed size)");
  f.seekg(data_offset);
  std::vector<uint8_t> comp(en.compressed);
  f.read(reinterpret_cast<char*>(comp.data()), static_cast<std::streamsize>(comp.size()));
  if (!f) throw InputError(where, "truncated zip entry");
  std::vector<uint8_t> out;
  if (en.method == 0) {
    out = std::move(comp);
  } else if (en.method == 8) {
    out.resize(en.uncompressed);
    z_stream zs{};
    if (inflateInit2(&zs, -MAX_WBITS) != Z_OK) throw InputError(where, "zlib initialisation failed");
    zs.next_in = comp.data();
    zs.avail_in = static_cast<uInt>(comp.size());
    zs.next_out = out.data();
    zs.avail_out = static_cast<uInt>(out.size());
    const int rc = inflate(&zs, Z_FINISH);
    const uLong produced = zs.total_out;
    inflateEnd(&zs);
    if (rc != Z_STREAM_END || produced != en.uncompressed) throw InputError(where, "corrupt compressed data");
  } else {
    throw InputError(where, "unsupported zip compression method " + std::to_string(en.method));
  }
  if (out.size() != en.uncompressed) throw InputError(where, "entry has the wrong size");
  const uLong crc = crc32(0L, out.data(), static_cast<uInt>(out.size()));
  if (crc != en.crc) throw InputError(where, "CRC mismatch (corrupt entry)");
  return out;
}

}  // namespace dsmloop
