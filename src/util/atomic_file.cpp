#include "dsmloop/util/atomic_file.h"

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>

#include "dsmloop/util/error.h"

namespace dsmloop {

namespace {
std::string reason(const char* what) {
  const int e = errno;
  return e ? std::string(what) + ": " + std::strerror(e) : std::string(what);
}

/// Why writing to `file` failed: a stream does not keep the errno of the write that failed, so
/// one more byte is appended the POSIX way, which fails again for the same reason (no space
/// left, file too large, I/O error).
std::string writeFailure(const std::string& file) {
  errno = 0;
  FILE* f = std::fopen(file.c_str(), "ab");
  if (!f) return reason("write failed");
  const bool ok = std::fputc('\n', f) != EOF && std::fflush(f) == 0;
  const int e = errno;
  std::fclose(f);
  errno = ok ? 0 : e;
  return reason("write failed");
}
}  // namespace

AtomicFile::AtomicFile(std::string path, bool binary) : path_(std::move(path)), tmp_(path_ + ".partial") {
  errno = 0;
  out_.open(tmp_, std::ios::out | std::ios::trunc | (binary ? std::ios::binary : std::ios::openmode{}));
  if (!out_) throw InputError(path_, reason("cannot write"));
}

AtomicFile::~AtomicFile() {
  if (committed_) return;
  out_.close();
  std::error_code ec;
  std::filesystem::remove(tmp_, ec);
}

void AtomicFile::commit() {
  if (committed_) return;
  out_.flush();
  if (!out_) throw InputError(path_, writeFailure(tmp_));
  out_.close();
  if (out_.fail()) throw InputError(path_, writeFailure(tmp_));
  errno = 0;
  if (std::rename(tmp_.c_str(), path_.c_str()) != 0) throw InputError(path_, reason("cannot rename the finished file into place"));
  committed_ = true;
}

void writeFileAtomic(const std::string& path, const std::string& content, bool binary) {
  AtomicFile f(path, binary);
  f.stream() << content;
  f.commit();
}

}  // namespace dsmloop
