#pragma once
// The System run directly over a dataset folder, as the system tests drive it: the frames
// decoded without photometric calibration and handed over one by one, finish() at the end.
#include <functional>
#include <string>

#include "dsmloop/io/dataset.h"
#include "dsmloop/io/frame_stream.h"
#include "dsmloop/system/system.h"

namespace dsmloop::test {

/// Hands `f` to the System (its exposure, when the dataset has one).
inline void addFrame(System& system, const StreamFrame& f) {
  system.addFrame(f.index, f.t_ns, f.image, f.exposure_ms.value_or(0.0));
}

/// Opens `dataset`, builds a System on its camera with `options`, calls `setup(system, camera)`,
/// gives every frame to `feed(system, frame)`, calls finish() and then `done(system)`.
inline void runSystemOver(const std::string& dataset, const SystemOptions& options,
                          const std::function<void(System&, const PinholeCamera&)>& setup,
                          const std::function<void(System&, const StreamFrame&)>& feed,
                          const std::function<void(System&)>& done) {
  auto ds = openDataset(dataset);
  FrameStreamOptions fso;
  fso.photometric = false;
  FrameStream stream(*ds, fso);
  const PinholeCamera cam = stream.camera();
  System system(cam, options);
  setup(system, cam);
  while (auto f = stream.next()) feed(system, *f);
  system.finish();
  done(system);
}

}  // namespace dsmloop::test
