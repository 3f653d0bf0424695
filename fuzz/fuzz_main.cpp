// libFuzzer entry point of one target: compiled once per target with DSMLOOP_FUZZ_FN set to its
// function in fuzz_targets.h (CMakeLists.txt, DSMLOOP_FUZZ).
#include <cstddef>
#include <cstdint>

#include "fuzz_targets.h"

#ifndef DSMLOOP_FUZZ_FN
#error "DSMLOOP_FUZZ_FN must name the target function"
#endif

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  return dsmloop::fuzz::DSMLOOP_FUZZ_FN(data, size);
}
