#include "dsmloop/util/timer.h"

#include <fstream>
#include <sstream>

namespace dsmloop {

namespace {
double statusFieldMiB(const char* field) {
  std::ifstream in("/proc/self/status");
  std::string line;
  const std::string key(field);
  while (std::getline(in, line)) {
    if (line.rfind(key, 0) == 0) {
      std::istringstream is(line.substr(key.size()));
      double kb = 0;
      is >> kb;
      return kb / 1024.0;
    }
  }
  return 0.0;
}
}  // namespace

double peakMemoryMiB() { return statusFieldMiB("VmHWM:"); }
double currentMemoryMiB() { return statusFieldMiB("VmRSS:"); }

}  // namespace dsmloop
