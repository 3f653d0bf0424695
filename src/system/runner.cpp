#include "dsmloop/system/runner.h"
#include "dsmloop/util/atomic_file.h"

#include "dsmloop/loop/loop_io.h"
#include "dsmloop/system/map_file.h"

#include <spdlog/spdlog.h>

#include <oneapi/tbb/global_control.h>

#include <algorithm>
#include <chrono>
#include <optional>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <thread>

#include "dsmloop/eval/eval.h"
#include "dsmloop/eval/segments.h"
#include "dsmloop/io/frame_stream.h"
#include "dsmloop/io/trajectory.h"
#include "dsmloop/util/interrupt.h"
#include "dsmloop/util/options_io.h"
#include "dsmloop/util/progress.h"
#include "dsmloop/version.h"

namespace dsmloop {

namespace {
void writePly(const std::string& path, const Map& map, const PinholeCamera& cam) {
  AtomicFile file(path);
  std::ostream& out = file.stream();
  size_t n = 0;
  for (size_t i = 0; i < map.size(); ++i) n += map.keyframe(i).points.size();
  out << "ply\nformat ascii 1.0\nelement vertex " << n
      << "\nproperty float x\nproperty float y\nproperty float z\nproperty uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n";
  for (size_t i = 0; i < map.size(); ++i) {
    const Keyframe& k = map.keyframe(i);
    for (const MapPoint& p : k.points) {
      const Vec3 X = k.T_world_cam * (cam.unproject(Vec2(p.u, p.v)) / p.idepth);
      const int g = std::clamp(static_cast<int>(p.intensity[4]), 0, 255);
      out << static_cast<float>(X.x()) << ' ' << static_cast<float>(X.y()) << ' ' << static_cast<float>(X.z()) << ' '
          << g << ' ' << g << ' ' << g << '\n';
    }
  }
  file.commit();
}

/// The frames in play order as the evaluation reads them (eval/segments.h): time, whether posed,
/// and the map segment of the reference keyframe at the end of the run (segments joined by a
/// loop have one id; -1 without a pose).
std::vector<TrackedFrame> trackingLog(const System& system) {
  std::vector<TrackedFrame> log;
  for (const FrameRecord& r : system.frames()) {
    TrackedFrame f;
    f.t_ns = r.t_ns;
    f.posed = system.framePose(r).has_value();
    if (f.posed) f.segment = system.map().keyframe(static_cast<size_t>(r.ref_kf)).segment;
    log.push_back(f);
  }
  return log;
}

/// One line per processed frame in play order: how it was tracked (docs/run.md, "tracking.csv");
/// `log` (trackingLog) gives the segment column, empty for a frame without a pose.
void writeTrackingCsv(const std::string& path, const std::vector<FrameRecord>& frames, const std::vector<TrackedFrame>& log) {
  AtomicFile file(path);
  std::ostream& out = file.stream();
  out << "# frame,timestamp_s,tracked,keyframe,ref_keyframe,rmse,inlier_ratio,visible_ratio,flow_t_px,flow_rt_px,rel_gain_a,hypothesis,explained,"
         "segment\n";
  char buf[128];
  for (size_t i = 0; i < frames.size(); ++i) {
    const FrameRecord& r = frames[i];
    const std::string segment = log[i].posed ? std::to_string(log[i].segment) : std::string();
    std::snprintf(buf, sizeof buf, "%.9f", nsToSec(r.t_ns));
    out << r.index << ',' << buf << ',' << (r.tracked ? 1 : 0) << ',' << (r.keyframe ? 1 : 0) << ',' << r.ref_kf << ',';
    if (r.tracked && r.hypothesis) {
      std::snprintf(buf, sizeof buf, "%.3f,%.3f,%.3f,%.2f,%.2f,%.4f,", r.rmse, r.inlier_ratio, r.visible_ratio, r.flow_t, r.flow_rt, r.a);
      char tail[32];
      std::snprintf(tail, sizeof tail, ",%.3f,", r.explained);
      out << buf << toString(*r.hypothesis) << tail << segment << '\n';
    } else {
      // Frames of the initialisation (tracked from its two keyframes) and frames without a pose.
      out << ",,,,,," << (r.tracked ? "initialisation" : "none") << ",," << segment << '\n';
    }
  }
  file.commit();
}
}  // namespace

RunSummary runDataset(const std::string& path, const RunConfig& config, const std::string& out_dir, bool progress,
                      RunObserver* observer) {
  config.check();
  std::optional<tbb::global_control> thread_limit;
  if (config.threads > 0) thread_limit.emplace(tbb::global_control::max_allowed_parallelism, static_cast<size_t>(config.threads));
  std::unique_ptr<Dataset> ds = openDataset(path, config.dataset);
  if (ds->size() == 0) throw InputError(path, "the dataset has no frames (after --start/--end/--max-frames)");
  std::error_code ec;
  std::filesystem::create_directories(out_dir, ec);
  if (ec) throw InputError(out_dir, "cannot create the output folder: " + ec.message());
  writeFileAtomic(out_dir + "/config.yaml", std::string("# dsmloop ") + DSMLOOP_VERSION_STRING + " configuration used for " + path + "\n" +
                                                jsonToYaml(optionsToJson(config)));
  FrameStreamOptions fso;
  fso.queue_capacity = config.queue_capacity;
  fso.photometric = config.photometric;
  FrameStream stream(*ds, fso);
  const PinholeCamera cam = stream.camera();
  spdlog::info("{}: {} frames, format {}, camera {}x{} fx {:.1f}", path, ds->size(), ds->format(), cam.width, cam.height, cam.fx);
  if (!ds->photometric().empty()) {
    const PhotometricCalibration& pc = ds->photometric();
    const std::string parts = std::string(pc.inverse_response.empty() ? "" : "inverse response") +
                              (!pc.inverse_response.empty() && !pc.vignette.empty() ? " and " : "") +
                              (pc.vignette.empty() ? "" : "vignette");
    if (config.photometric)
      spdlog::info("photometric calibration: {} applied", parts);
    else
      spdlog::info("photometric calibration: {} present, not applied (photometric: false)", parts);
  }
  // A map to start from: its camera (the focal lengths as its BA refined them) is the one its
  // points are consistent with.
  std::optional<MapFile> loaded;
  PinholeCamera system_cam = cam;
  if (!config.load_map.empty()) {
    loaded = readMapFile(config.load_map);
    system_cam = loaded->camera;
    spdlog::info("map {}: {} keyframes, camera {}x{} fx {:.2f} (the dataset's fx {:.2f}){}", config.load_map, loaded->keyframes.size(),
                 system_cam.width, system_cam.height, system_cam.fx, cam.fx, config.localise_only ? ", localisation only" : "");
  }
  System system(system_cam, config.system);
  // Place recognition: the shipped vocabulary unless another file is named ("none": off).
  Vocabulary vocabulary;
  std::string vocab_path;
  if (config.system.vocabulary != "none") {
    vocab_path = config.system.vocabulary.empty() ? findDefaultVocabulary() : config.system.vocabulary;
    if (vocab_path.empty()) {
      spdlog::warn("no default vocabulary found (data/vocab/default.dsmvoc): place recognition is off; pass --vocab FILE");
    } else {
      vocabulary = Vocabulary::load(vocab_path);
      system.setVocabulary(&vocabulary);
    }
  }
  if (loaded) {
    if (!system.vocabulary())
      throw InputError(config.load_map, "a map can only be used with place recognition (no vocabulary: pass --vocab FILE)");
    system.loadMap(std::move(*loaded), config.localise_only, config.load_map);
    loaded.reset();
  }
  if (observer) observer->started(system, cam, path);
  Progress bar("frames", ds->size(), progress);
  const auto t0 = std::chrono::steady_clock::now();
  RunSummary sum;
  int64_t first_t = 0;
  bool have_first = false;
  size_t done = 0;
  // Resident memory against keyframes while the run goes on (run.json "memory.trace").
  struct MemorySample { size_t frames, keyframes; double rss_mib; };
  std::vector<MemorySample> memory_trace;
  constexpr size_t kMemoryTraceFrames = 50;
  while (auto f = stream.next()) {
    if (const int sig = interruptSignal()) {
      sum.interrupt_signal = sig;
      spdlog::warn("interrupted by {} after {} of {} frames: writing the results so far (again to stop at once)", interruptName(sig), done,
                   ds->size());
      break;
    }
    ++done;
    if (!have_first) { first_t = f->t_ns; have_first = true; }
    if (config.realtime) {
      // The frame "arrives" at its timestamp (relative to the first frame). If the system is
      // already past the next frame's arrival, this frame is dropped as a real camera would.
      const double arrive = std::abs(nsToSec(f->t_ns - first_t));
      const double now = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      if (now < arrive) std::this_thread::sleep_for(std::chrono::duration<double>(arrive - now));
      else if (now > arrive + 1.0 / std::max(1.0, ds->calibration().rate_hz > 0 ? ds->calibration().rate_hz : 20.0)) {
        ++sum.dropped;
        system.skipFrame(f->index, f->t_ns);
        continue;
      }
    }
    // 8-bit grey, or float irradiance with photometric calibration (tracked as it is).
    system.addFrame(f->index, f->t_ns, f->image, f->exposure_ms.value_or(0.0));
    size_t keyframes = 0;
    {
      // The mapping thread adds keyframes meanwhile (under the map's mutex).
      std::lock_guard<std::mutex> lock(system.map().mutex());
      keyframes = system.map().size();
    }
    bar.update(done, "kf " + std::to_string(keyframes));
    if (observer) observer->frameDone(system, done);
    if (done % kMemoryTraceFrames == 0) memory_trace.push_back({done, keyframes, currentMemoryMiB()});
  }
  system.finish();
  if (observer) observer->finished(system);
  bar.finish();
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  for (const SkippedFrame& s : stream.skipped()) {
    spdlog::warn("skipped {}: {}", s.name, s.reason);
    system.skipFrame(s.index, ds->timestampNs(s.index));
  }

  // Trajectory: every tracked frame, by its keyframe's final pose; in play order.
  Trajectory traj, kfs;
  for (const FrameRecord& r : system.frames())
    if (auto T = system.framePose(r)) traj.push_back(r.t_ns, *T);
  for (size_t i = 0; i < system.map().size(); ++i) kfs.push_back(system.map().keyframe(i).t_ns, system.map().keyframe(i).T_world_cam);
  // TUM files are sorted by time: a reversed run writes its poses in time order too.
  auto sortByTime = [](Trajectory& t) {
    std::vector<size_t> idx(t.size());
    for (size_t i = 0; i < idx.size(); ++i) idx[i] = i;
    std::sort(idx.begin(), idx.end(), [&](size_t a, size_t b) { return t.t_ns[a] < t.t_ns[b]; });
    Trajectory s;
    for (size_t i : idx) s.push_back(t.t_ns[i], t.T_world_cam[i]);
    t = s;
  };
  sortByTime(traj);
  sortByTime(kfs);
  if (!traj.empty()) writeTrajectory(out_dir + "/trajectory.txt", traj, TrajectoryFormat::Tum);
  else writeFileAtomic(out_dir + "/trajectory.txt", "");
  if (!kfs.empty()) writeTrajectory(out_dir + "/keyframes.txt", kfs, TrajectoryFormat::Tum);
  else writeFileAtomic(out_dir + "/keyframes.txt", "");
  // The map's points through the camera the map was built with (focal lengths as refined).
  const PinholeCamera used = system.camera();
  writePly(out_dir + "/map.ply", system.map(), used);
  const std::vector<TrackedFrame> log = trackingLog(system);
  writeTrackingCsv(out_dir + "/tracking.csv", system.frames(), log);
  const LoopCloser* loops = system.loopCloser();
  if (loops) writeLoopsCsv(out_dir + "/loops.csv", loops->records());

  sum.frames = ds->size();
  sum.frames_processed = done;
  sum.frames_tracked = traj.size();
  sum.keyframes = system.map().size();
  sum.points = system.map().numPoints();
  sum.lost = system.stats().lost;
  sum.relocalisations = system.stats().relocalisations;
  sum.initialised = system.initialised();
  sum.init_failure = system.stats().init_failure;
  if (!sum.initialised && sum.init_failure == InitFailure::None) sum.init_failure = InitFailure::TooFewFrames;
  sum.skipped = static_cast<int>(stream.skippedCount());
  sum.wall_s = wall;
  sum.fps = wall > 0 ? static_cast<double>(done) / wall : 0.0;
  sum.out_dir = out_dir;
  const System::Localisation& loc = system.localisation();
  sum.map_keyframes = loc.map_keyframes;
  if (loc.map_keyframes > 0) {
    sum.localised = loc.first_frames.has_value();
    sum.first_localised_frames = loc.first_frames.value_or(0);
    sum.first_localised_index = loc.first_frame_index;
    sum.first_localised_wall_s = loc.first_wall_s;
    if (sum.localised && sum.first_localised_frames > 0 && sum.first_localised_frames <= system.frames().size())
      sum.first_localised_seq_s = std::abs(nsToSec(system.frames()[sum.first_localised_frames - 1].t_ns - system.frames().front().t_ns));
    for (const FrameRecord& r : system.frames())
      if (r.tracked && r.ref_kf >= 0 && system.inMapFrame(system.map().keyframe(static_cast<size_t>(r.ref_kf)))) ++sum.frames_in_map_frame;
    if (sum.frames_in_map_frame < sum.frames_tracked)
      spdlog::warn("{} of {} tracked frames were never placed in the loaded map: their poses are in a frame of their own, not the map's "
                   "(run.json \"localisation\")",
                   sum.frames_tracked - sum.frames_in_map_frame, sum.frames_tracked);
  }
  sum.fx_given = cam.fx;
  sum.fx_refined = used.fx;

  nlohmann::json j;
  j["dsmloop_version"] = DSMLOOP_VERSION_STRING;
  j["dataset"] = path;
  {
    std::error_code ec;  // the folder as seen from anywhere (`dsmloop view` finds its ground truth)
    const std::filesystem::path abs = std::filesystem::absolute(path, ec);
    if (!ec) j["dataset_absolute"] = abs.lexically_normal().string();
  }
  j["format"] = ds->format();
  j["frames"] = sum.frames;
  j["frames_processed"] = sum.frames_processed;
  j["interrupted"] = sum.interrupt_signal != 0;
  if (sum.interrupt_signal) j["interrupt_signal"] = interruptName(sum.interrupt_signal);
  j["frames_tracked"] = sum.frames_tracked;
  j["frames_skipped"] = sum.skipped;
  j["frames_dropped"] = sum.dropped;
  j["keyframes"] = sum.keyframes;
  j["points"] = sum.points;
  j["lost"] = sum.lost;
  {
    // Map segments the posed frames are in at the end (a loss starts one; a loop between two joins
    // them): more than one means the trajectory is in several frames and scales
    // (`dsmloop eval --per-segment` scores each on its own).
    std::vector<int> segs;
    for (const TrackedFrame& f : log)
      if (f.posed) segs.push_back(f.segment);
    std::sort(segs.begin(), segs.end());
    j["segments"] = std::unique(segs.begin(), segs.end()) - segs.begin();
  }
  j["initialisations"] = system.stats().initialisations;
  j["initialisation_attempts"] = system.stats().init_attempts;
  j["initialised_at_end"] = sum.initialised;
  if (!sum.initialised) j["initialisation_failure"] = toString(sum.init_failure);
  j["relocalisations"] = sum.relocalisations;
  j["photometric_applied"] = config.photometric && !ds->photometric().empty();
  j["wall_s"] = sum.wall_s;
  j["fps"] = sum.fps;
  j["peak_memory_mib"] = peakMemoryMiB();
  // Focal self-calibration (ba.focal_prior): the focal lengths the map ended with.
  j["camera"] = {{"given", {{"fx", cam.fx}, {"fy", cam.fy}, {"cx", cam.cx}, {"cy", cam.cy}}},
                 {"refined", {{"fx", used.fx}, {"fy", used.fy}, {"cx", used.cx}, {"cy", used.cy},
                              {"width", used.width}, {"height", used.height}}},
                 {"focal_scale", sum.focalScale()},
                 {"self_calibration", config.system.ba.focal_prior > 0}};
  // Per-keyframe figures of the final map, in one pass.
  size_t dormant = 0, with_candidates = 0, corners = 0, corner_points = 0;
  Keyframe::Memory kf_mem, dormant_mem;
  for (size_t i = 0; i < system.map().size(); ++i) {
    const Keyframe& k = system.map().keyframe(i);
    dormant += k.dormant() ? 1 : 0;
    kf_mem += k.memory();
    if (k.dormant()) dormant_mem += k.memory();
    with_candidates += k.place_candidates.empty() ? 0 : 1;
    corners += k.corners.size();
    for (const MapPoint& p : k.points) corner_points += p.is_corner ? 1 : 0;
  }
  j["dormant_keyframes"] = dormant;  // keyframes whose pyramid and raw image are released at the end
  {
    // The window at the end and the newest keyframe's covisible keyframes: `dsmloop view` draws them.
    nlohmann::json w = nlohmann::json::array(), c = nlohmann::json::array();
    for (const int id : system.windowKeyframes()) w.push_back(system.map().keyframe(static_cast<size_t>(id)).t_ns);
    for (const int id : system.covisibleKeyframes()) c.push_back(system.map().keyframe(static_cast<size_t>(id)).t_ns);
    j["window_t_ns"] = w;
    j["covisible_t_ns"] = c;
  }
  {
    // What the keyframes of the final map hold, by part (MiB), and the resident memory during the run.
    auto parts = [](const Keyframe::Memory& m) {
      constexpr double MiB = 1024.0 * 1024.0;
      return nlohmann::json{{"pyramid", m.pyramid / MiB}, {"image", m.image / MiB}, {"compact_image", m.compact_image / MiB},
                            {"points", m.points / MiB}, {"candidates", m.candidates / MiB}, {"corners", m.corners / MiB},
                            {"other", m.other / MiB}, {"total", m.total() / MiB}};
    };
    nlohmann::json trace = {{"frames", nlohmann::json::array()}, {"keyframes", nlohmann::json::array()}, {"rss_mib", nlohmann::json::array()}};
    for (const MemorySample& m : memory_trace) {
      trace["frames"].push_back(m.frames);
      trace["keyframes"].push_back(m.keyframes);
      trace["rss_mib"].push_back(m.rss_mib);
    }
    const size_t nk = system.map().size();
    j["memory"] = {{"peak_mib", peakMemoryMiB()},
                   {"end_mib", currentMemoryMiB()},
                   {"keyframes_mib", parts(kf_mem)},
                   {"dormant_keyframes_mib", parts(dormant_mem)},
                   {"kib_per_keyframe", nk ? kf_mem.total() / 1024.0 / static_cast<double>(nk) : 0.0},
                   {"kib_per_dormant_keyframe", dormant ? dormant_mem.total() / 1024.0 / static_cast<double>(dormant) : 0.0},
                   {"trace", trace}};
  }
  nlohmann::json st = nlohmann::json::object();
  for (const auto& [name, s] : system.timings().snapshot())
    st[name] = {{"mean_ms", s.meanMs()}, {"max_ms", s.max_ms}, {"count", s.count}};
  j["stages"] = st;
  j["config"] = optionsToJson(config);
  j["place"] = {{"vocabulary", vocab_path.empty() ? std::string("none") : vocab_path},
                {"queries", system.stats().place_queries},
                {"keyframes_with_candidates", with_candidates}};
  {
    LoopStats ls;
    if (loops) ls = loops->stats();
    sum.loops_accepted = ls.accepted;
    j["loops"] = loopStatsJson(ls, loops != nullptr);
    if (config.system.loop.enabled && !loops) j["loops"]["disabled_reason"] = "no vocabulary";
  }
  j["corners"] = {{"enabled", config.system.corners}, {"detected", corners}, {"points_from_corners", corner_points},
                  {"share_of_points", sum.points ? static_cast<double>(corner_points) / static_cast<double>(sum.points) : 0.0}};
  if (sum.map_keyframes > 0) {
    nlohmann::json l = {{"map", config.load_map},
                        {"localise_only", loc.localise_only},
                        {"map_keyframes", sum.map_keyframes},
                        {"localised", sum.localised},
                        {"frames_in_map_frame", sum.frames_in_map_frame},
                        {"share_in_map_frame", sum.frames_tracked ? static_cast<double>(sum.frames_in_map_frame) / static_cast<double>(sum.frames_tracked) : 0.0}};
    if (sum.localised) {
      l["first_localised_frames"] = sum.first_localised_frames;
      l["first_localised_index"] = sum.first_localised_index;
      l["first_localised_wall_s"] = sum.first_localised_wall_s;
      l["first_localised_sequence_s"] = sum.first_localised_seq_s;
    }
    j["localisation"] = l;
  }
  if (auto gt = ds->groundTruth(); gt && traj.size() >= 3) {
    EvalOptions eo;  // evo_ape -as
    eo.align = true;
    eo.correct_scale = true;
    try {
      const EvalResult er = evaluate(*gt, traj, eo);
      sum.has_ape = true;
      sum.ape_rmse = er.ape.stats.rmse;
      sum.ape_n = er.ape.stats.count;
      j["ape_sim3"] = {{"rmse", er.ape.stats.rmse}, {"n", er.ape.stats.count}, {"scale", er.alignment.S_ref_est.scale()}};
    } catch (const std::exception& e) {
      spdlog::warn("evaluation against the dataset's ground truth failed: {}", e.what());
    }
    // Per segment and silent failures (eval/segments.h), on the same log as tracking.csv.
    if (traj.size() >= 10) try {
      const PerSegmentResult ps = evaluatePerSegment(*gt, traj, segmentsOfPoses(traj, log, eo.max_diff_s), eo);
      sum.ape_per_segment = ps.weighted_rmse;
      sum.segments_scored = static_cast<int>(std::count_if(ps.segments.begin(), ps.segments.end(), [](const SegmentScore& c) { return c.scored; }));
      j["ape_per_segment"] = perSegmentJson(ps);
      const SilentFailureResult sf = countSilentFailures(*gt, traj, log, eo);
      sum.silent_checked = sf.checked;
      sum.silent_failures = sf.failures.size();
      j["silent_failures"] = silentFailuresJson(sf);
    } catch (const std::exception& e) {
      spdlog::warn("per-segment evaluation against the dataset's ground truth failed: {}", e.what());
    }
  }
  writeFileAtomic(out_dir + "/run.json", j.dump(2) + "\n");
  return sum;
}

}  // namespace dsmloop
