#pragma once
// A minimal reader for .zip archives (TUM monoVO images.zip): lists the entries and reads one
// entry on demand (stored or deflate, via zlib). ZIP64 and encrypted archives are rejected.
#include <cstdint>
#include <string>
#include <unordered_map>
#include <vector>

namespace dsmloop {

class ZipReader {
 public:
  /// Reads the central directory. Throws InputError naming the file when it is not a usable zip.
  explicit ZipReader(std::string path);
  const std::string& path() const { return path_; }
  /// Entry names (files only, in archive order).
  const std::vector<std::string>& names() const { return names_; }
  bool contains(const std::string& name) const { return entries_.count(name) != 0; }
  /// The bytes of one entry. Thread-safe (opens the archive per call). Throws InputError
  /// ("archive:entry: problem") for a missing entry, a truncated archive or bad data.
  std::vector<uint8_t> read(const std::string& name) const;

 private:
  struct Entry {
    uint16_t method = 0;
    uint32_t crc = 0;
    uint64_t compressed = 0, uncompressed = 0, local_offset = 0;
  };
  std::string path_;
  std::vector<std::string> names_;
  std::unordered_map<std::string, Entry> entries_;
};

}  // namespace dsmloop
