#pragma once
// Command-line reading for the benches: options with values, flags and positional arguments,
// numbers checked whole ("--frames 2x" is a usage error, not 2). Any error prints the bench's
// usage line and exits with 2.
//
//   ArgReader r(argc, argv, "usage: my_bench DATASET [--frames N] [--reverse]");
//   while (r.next()) {
//     if (r.is("--frames")) a.frames = r.intValue(1);
//     else if (r.is("--reverse")) a.reverse = true;
//     else r.positional(a.dataset);
//   }
#include <cerrno>
#include <climits>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

namespace dsmloop::bench {

class ArgReader {
 public:
  /// `first` is the index of the first argument to read (2 when argv[1] is a mode word).
  ArgReader(int argc, char** argv, std::string usage, int first = 1)
      : argc_(argc), argv_(argv), usage_(std::move(usage)), i_(first - 1) {}

  /// Moves to the next argument; false at the end.
  bool next() {
    if (++i_ >= argc_) return false;
    cur_ = argv_[i_];
    return true;
  }
  bool is(const char* name) const { return cur_ == name; }
  const std::string& current() const { return cur_; }

  /// The value after the current option.
  std::string value() {
    if (i_ + 1 >= argc_) usage();
    return argv_[++i_];
  }
  long longValue(long min = LONG_MIN) {
    const std::string s = value();
    char* end = nullptr;
    errno = 0;
    const long v = std::strtol(s.c_str(), &end, 10);
    if (s.empty() || *end != '\0' || errno != 0 || v < min) usage();
    return v;
  }
  int intValue(int min = INT_MIN) {
    const long v = longValue(min);
    if (v > INT_MAX) usage();
    return static_cast<int>(v);
  }
  double doubleValue() {
    const std::string s = value();
    char* end = nullptr;
    const double v = std::strtod(s.c_str(), &end);
    if (s.empty() || *end != '\0') usage();
    return v;
  }
  /// A comma-separated list of integers, each at least `min` ("1,2,4").
  std::vector<int> intList(int min = INT_MIN) {
    const std::string s = value();
    std::vector<int> out;
    size_t pos = 0;
    while (pos <= s.size()) {
      const size_t comma = std::min(s.find(',', pos), s.size());
      const std::string tok = s.substr(pos, comma - pos);
      char* end = nullptr;
      const long v = std::strtol(tok.c_str(), &end, 10);
      if (tok.empty() || *end != '\0' || v < min || v > INT_MAX) usage();
      out.push_back(static_cast<int>(v));
      pos = comma + 1;
    }
    return out;
  }
  /// The current argument as the one positional argument `slot` (unknown options and a second
  /// positional argument are usage errors).
  void positional(std::string& slot) {
    if (cur_.empty() || cur_[0] == '-' || !slot.empty()) usage();
    slot = cur_;
  }
  [[noreturn]] void usage() const {
    std::fprintf(stderr, "%s\n", usage_.c_str());
    std::exit(2);
  }

 private:
  int argc_;
  char** argv_;
  std::string usage_;
  int i_;
  std::string cur_;
};

}  // namespace dsmloop::bench
