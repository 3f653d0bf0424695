#pragma once
// Options are plain structs with defaults, a visit() that names every field, and a check() that
// throws InputError on bad values:
//
//   struct TrackerOptions {
//     int levels = 5;
//     double huber_px = 9.0;
//     template <class V> void visit(V& v) { v("levels", levels); v("huber_px", huber_px); }
//     void check() const { requireOption(levels >= 1, "tracker.levels", "must be >= 1"); }
//   };
//
// Nested option structs are visited recursively. Reading and writing YAML/JSON lives in
// dsmloop/util/options_io.h (include it only in .cpp files: it pulls in nlohmann/json).
#include <string>

#include "dsmloop/util/error.h"

namespace dsmloop {

inline void requireOption(bool ok, const std::string& name, const std::string& problem) {
  if (!ok) throw InputError("option " + name + ": " + problem);
}

}  // namespace dsmloop
