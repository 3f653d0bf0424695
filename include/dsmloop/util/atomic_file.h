#pragma once
// Output files written so that a crash, a kill or a full disk never leaves a file that looks
// complete: the data goes to PATH.partial and is renamed to PATH only after it was all written
// and flushed. Every failure (a folder that cannot be written, no space left) throws InputError
// naming the file and the system's reason.
#include <fstream>
#include <ostream>
#include <string>

namespace dsmloop {

class AtomicFile {
 public:
  explicit AtomicFile(std::string path, bool binary = false);
  AtomicFile(const AtomicFile&) = delete;
  AtomicFile& operator=(const AtomicFile&) = delete;
  /// Removes the temporary file when commit() was not reached (an exception on the way).
  ~AtomicFile();

  std::ostream& stream() { return out_; }
  /// Flushes, checks that every byte was written, closes and renames onto the final name.
  void commit();
  const std::string& path() const { return path_; }

 private:
  std::string path_, tmp_;
  std::ofstream out_;
  bool committed_ = false;
};

/// Writes `content` to `path` through an AtomicFile.
void writeFileAtomic(const std::string& path, const std::string& content, bool binary = false);

}  // namespace dsmloop
