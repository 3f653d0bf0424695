#pragma once
// One benchmark run on disk: its folder, the status.json its wrapper writes last, what
// `dsmloop run` left there, and the rules that call it failed or due for another try.
#include <string>

#include "dsmloop/bench/process.h"

namespace dsmloop::bench {

struct RunKey {
  std::string method, seq, camera, dir;  ///< camera left|right, dir fwd|bwd
  int run = 1;                           ///< 1..N (also the seed)
};
/// "runs/<method>/<seq>/<camera>-<dir>-<run>" (relative to the bench output folder).
std::string runSubdir(const RunKey& k);

/// status.json: how the run's process ended (written by `dsmloop bench exec` after the process).
struct RunStatus {
  bool present = false;
  bool started = false;
  int exit_code = -1;
  int signal = 0;
  bool timed_out = false;
  bool interrupted = false;  ///< the wrapper was told to stop (Ctrl-C, SIGTERM of the job)
  double timeout_s = 0;
  double wall_s = 0;
  std::string error;  ///< why the process could not start
};
RunStatus readRunStatus(const std::string& run_dir);
/// Writes status.json atomically (a temporary file renamed). Throws InputError on I/O failure.
void writeRunStatus(const std::string& run_dir, const ProcessResult& p, double timeout_s, bool interrupted,
                    const std::string& command);

/// What a finished run left in its folder (run.json fields, trajectory.txt).
struct RunOutputs {
  RunStatus status;
  bool has_run_json = false;
  std::string run_json_error;  ///< run.json present but unreadable
  long frames = -1, tracked = -1, keyframes = -1, lost = -1, loops = 0;
  bool initialised_at_end = false;
  std::string init_failure;  ///< run.json initialisation_failure ("" when absent)
  double fps = -1;
  bool has_trajectory = false;  ///< trajectory.txt exists and is not empty
  std::string log_tail;         ///< last non-empty line of log.txt
};
RunOutputs readRunOutputs(const std::string& run_dir);

/// The failure rules, in this order ("" : the run succeeded):
///   no status.json ("not run"), could not start, timed out, ended by a signal, non-zero exit
///   code, no or unreadable run.json, no map at the end (initialised_at_end false: "never
///   initialised" when no frame was tracked, else "map lost"), no or empty
///   trajectory.txt, fewer than half of the frames tracked.
std::string failureReason(const RunOutputs& o);

/// The resume rule: whether a run must be (re)started. Yes when it has no status.json, could not
/// start, was interrupted or killed from outside (SIGKILL/SIGTERM/SIGINT/SIGHUP without a timeout:
/// OOM killer, Ctrl-C, preemption), or timed out under a shorter limit than timeout_s (0 = none);
/// with rerun_failed also when it failed for any other reason. Otherwise its result stands.
bool needsRun(const RunOutputs& o, double timeout_s, bool rerun_failed);

}  // namespace dsmloop::bench
