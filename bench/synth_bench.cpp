// Speed of the synthetic renderer: scene construction, rendering (irradiance + image formation)
// and rendering + PNG encoding, per scene, at the default EuRoC resolution (752x480).
//   build/bench/synth_bench [--frames N] [--threads T] [--scene NAME] [--realistic]
//                           [--trajectory FILE] [--config SYNTH_YAML] [--render N]
// --frames 0 builds the scene for the whole trajectory file; --render N then times N frames spread
// evenly over it (default: all frames).
// The hall and street scenes need --trajectory (a TUM / EuRoC / KITTI file); --config sets any
// other synth option (e.g. KITTI's camera), as `dsmloop synth --config` reads it.
#include <fmt/format.h>
#include <tbb/global_control.h>
#include <tbb/parallel_for.h>

#include <cstdio>
#include <ctime>
#include <cstring>
#include <string>
#include <vector>

#include <opencv2/imgcodecs.hpp>

#include "dsmloop/synth/synth.h"
#include "dsmloop/util/options_io.h"
#include "dsmloop/util/timer.h"

using namespace dsmloop;
using namespace dsmloop::synth;

int main(int argc, char** argv) {
  int frames = 200, threads = 2, render = 0;
  std::vector<std::string> scenes = {"room", "corridor", "aliasing"};
  bool realistic = false;
  std::string trajectory, config;
  for (int i = 1; i < argc; ++i) {
    if (!std::strcmp(argv[i], "--frames") && i + 1 < argc) frames = std::atoi(argv[++i]);
    else if (!std::strcmp(argv[i], "--threads") && i + 1 < argc) threads = std::atoi(argv[++i]);
    else if (!std::strcmp(argv[i], "--scene") && i + 1 < argc) scenes = {argv[++i]};
    else if (!std::strcmp(argv[i], "--trajectory") && i + 1 < argc) trajectory = argv[++i];
    else if (!std::strcmp(argv[i], "--config") && i + 1 < argc) config = argv[++i];
    else if (!std::strcmp(argv[i], "--render") && i + 1 < argc) render = std::atoi(argv[++i]);
    else if (!std::strcmp(argv[i], "--realistic")) realistic = true;
    else {
      std::fprintf(stderr,
                   "usage: synth_bench [--frames N] [--threads T] [--scene NAME] [--realistic] [--trajectory FILE] "
                   "[--config SYNTH_YAML] [--render N]\n");
      return 2;
    }
  }
  tbb::global_control limit(tbb::global_control::max_allowed_parallelism, static_cast<size_t>(threads));
  std::printf("threads %d, frames %d, %s camera\n", threads, frames, realistic ? "realistic" : "ideal");
  std::printf("%-9s %10s %14s %14s %14s %16s\n", "scene", "build [s]", "render [fps]", "frame [ms]",
              "cpu/frame [ms]", "render+png [fps]");
  for (const std::string& name : scenes) {
    SynthOptions o;
    if (!config.empty()) optionsFromJson(loadYamlFile(config), o);
    o.scene.name = name;
    o.trajectory.name = !trajectory.empty() ? trajectory : name == "room" ? "figure8" : "corridor_laps";
    o.frames = frames;
    if (realistic) {
      o.realism.auto_exposure = true;
      o.realism.vignetting = 0.35;
      o.realism.gamma = 1.8;
      o.realism.noise_sigma = 1.5;
      o.realism.motion_blur_samples = 5;
    }
    Timer tb;
    Synthesizer s(o);
    const double build_s = tb.elapsedMs() / 1000;
    std::printf("%s: %zu quads, %zu frames\n", name.c_str(), s.scene().quads().size(), s.size());
    std::vector<size_t> which;
    const size_t count = render > 0 ? std::min(s.size(), static_cast<size_t>(render)) : s.size();
    for (size_t i = 0; i < count; ++i) which.push_back(i * s.size() / count);
    const double nf = static_cast<double>(count);
    // Rendering only: frames one after the other (each parallel over its tiles).
    Timer tr;
    const std::clock_t c0 = std::clock();
    double checksum = 0;
    for (size_t k : which) checksum += cv::mean(s.renderFrame(k).image)[0];
    const double render_s = tr.elapsedMs() / 1000;
    const double cpu_ms = 1000.0 * static_cast<double>(std::clock() - c0) / CLOCKS_PER_SEC / nf;
    // Rendering + PNG encoding (in memory, as renderDataset does), frames in parallel chunks of 8.
    Timer tp;
    std::vector<size_t> bytes(count);
    for (size_t first = 0; first < count; first += 8) {
      const size_t last = std::min(count, first + 8);
      tbb::parallel_for(first, last, [&](size_t k) {
        std::vector<uint8_t> buf;
        cv::imencode(".png", s.renderFrame(which[k]).image, buf,
                     {cv::IMWRITE_PNG_COMPRESSION, 1, cv::IMWRITE_PNG_STRATEGY, cv::IMWRITE_PNG_STRATEGY_HUFFMAN_ONLY});
        bytes[k] = buf.size();
      });
    }
    const double png_s = tp.elapsedMs() / 1000;
    std::printf("%-9s %10.2f %14.1f %14.2f %14.2f %16.1f   (mean grey %.1f)\n", name.c_str(), build_s,
                nf / render_s, 1000 * render_s / nf, cpu_ms, nf / png_s, checksum / nf);
  }
  return 0;
}
