#include "dsmloop/bench/runs.h"

#include <fmt/format.h>
#include <signal.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "dsmloop/util/error.h"

namespace dsmloop::bench {
namespace fs = std::filesystem;

namespace {
nlohmann::json readJson(const fs::path& p, std::string* error) {
  std::ifstream f(p);
  if (!f) return nullptr;
  try {
    return nlohmann::json::parse(f);
  } catch (const nlohmann::json::exception& e) {
    if (error) *error = p.filename().string() + " unreadable: " + e.what();
    return nullptr;
  }
}

std::string lastLine(const fs::path& p) {
  std::ifstream f(p);
  std::string line, last;
  while (std::getline(f, line))
    if (line.find_first_not_of(" \t\r") != std::string::npos) last = line;
  if (last.size() > 160) last = last.substr(0, 157) + "...";
  return last;
}

bool killedFromOutside(const RunStatus& s) {
  // `dsmloop run` catches SIGINT/SIGTERM, writes what it has and exits 128 + signal.
  const bool stopped = s.exit_code == 128 + SIGTERM || s.exit_code == 128 + SIGINT;
  return !s.timed_out && (s.signal == SIGKILL || s.signal == SIGTERM || s.signal == SIGINT || s.signal == SIGHUP || stopped);
}
}  // namespace

std::string runSubdir(const RunKey& k) {
  return fmt::format("runs/{}/{}/{}-{}-{}", k.method, k.seq, k.camera, k.dir, k.run);
}

RunStatus readRunStatus(const std::string& run_dir) {
  RunStatus s;
  std::string err;
  const nlohmann::json j = readJson(fs::path(run_dir) / "status.json", &err);
  if (!j.is_object()) return s;
  s.present = true;
  s.started = j.value("started", false);
  s.exit_code = j.value("exit_code", -1);
  s.signal = j.value("signal", 0);
  s.timed_out = j.value("timed_out", false);
  s.interrupted = j.value("interrupted", false);
  s.timeout_s = j.value("timeout_s", 0.0);
  s.wall_s = j.value("wall_s", 0.0);
  s.error = j.value("error", std::string());
  return s;
}

void writeRunStatus(const std::string& run_dir, const ProcessResult& p, double timeout_s, bool interrupted,
                    const std::string& command) {
  nlohmann::json j = {{"started", p.started}, {"exit_code", p.exit_code},   {"signal", p.signal},
                      {"timed_out", p.timed_out}, {"interrupted", interrupted}, {"timeout_s", timeout_s},
                      {"wall_s", p.wall_s},     {"error", p.error},          {"command", command}};
  if (p.signal) j["signal_name"] = signalName(p.signal);
  const fs::path tmp = fs::path(run_dir) / "status.json.tmp";
  {
    std::ofstream f(tmp);
    f << j.dump(2) << "\n";
    if (!f) throw InputError(tmp.string(), "cannot write");
  }
  std::error_code ec;
  fs::rename(tmp, fs::path(run_dir) / "status.json", ec);
  if (ec) throw InputError(run_dir + "/status.json", "cannot write: " + ec.message());
}

RunOutputs readRunOutputs(const std::string& run_dir) {
  RunOutputs o;
  const fs::path d(run_dir);
  o.status = readRunStatus(run_dir);
  const nlohmann::json j = readJson(d / "run.json", &o.run_json_error);
  if (j.is_object()) {
    o.has_run_json = true;
    o.frames = j.value("frames", -1L);
    o.tracked = j.value("frames_tracked", -1L);
    o.keyframes = j.value("keyframes", -1L);
    o.lost = j.value("lost", -1L);
    o.initialised_at_end = j.value("initialised_at_end", false);
    o.init_failure = j.value("initialisation_failure", std::string());
    o.fps = j.value("fps", -1.0);
    if (j.contains("loops") && j["loops"].is_object()) o.loops = j["loops"].value("accepted", 0L);
  }
  std::error_code ec;
  o.has_trajectory = fs::is_regular_file(d / "trajectory.txt", ec) && fs::file_size(d / "trajectory.txt", ec) > 0;
  o.log_tail = lastLine(d / "log.txt");
  return o;
}

std::string failureReason(const RunOutputs& o) {
  const RunStatus& s = o.status;
  const std::string tail = o.log_tail.empty() ? "" : ": " + o.log_tail;
  if (!s.present) return "not run (no status.json)";
  if (!s.started) return "could not start: " + s.error;
  if (s.timed_out) return fmt::format("timed out after {:g} s", s.timeout_s);
  if (s.interrupted) return "interrupted" + std::string(s.signal ? " (" + signalName(s.signal) + ")" : "");
  if (s.signal) return "crashed: " + signalName(s.signal) + tail;
  if (s.exit_code != 0) return fmt::format("exit code {}{}", s.exit_code, tail);
  if (!o.has_run_json) return o.run_json_error.empty() ? "no run.json" : o.run_json_error;
  if (!o.initialised_at_end && o.tracked == 0)
    return "never initialised" + (o.init_failure.empty() ? std::string() : " (" + o.init_failure + ")");
  if (!o.initialised_at_end) return "map lost (initialised_at_end false)";
  if (!o.has_trajectory) return "no trajectory (trajectory.txt missing or empty)";
  if (o.frames > 0 && 2 * o.tracked < o.frames) return fmt::format("tracked only {} of {} frames (< 50 %)", o.tracked, o.frames);
  return "";
}

bool needsRun(const RunOutputs& o, double timeout_s, bool rerun_failed) {
  const RunStatus& s = o.status;
  if (!s.present || !s.started || s.interrupted || killedFromOutside(s)) return true;
  if (s.timed_out && (timeout_s <= 0 || timeout_s > s.timeout_s)) return true;
  return rerun_failed && !failureReason(o).empty();
}

}  // namespace dsmloop::bench
