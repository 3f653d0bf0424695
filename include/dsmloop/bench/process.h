#pragma once
// Child processes for the benchmark harness: run a command with a timeout (its process group is
// killed when the time is up), capture a command's output, quote words for a shell line.
#include <csignal>
#include <functional>
#include <string>
#include <vector>

namespace dsmloop::bench {

struct ProcessSpec {
  std::vector<std::string> argv;  ///< argv[0] is the program (searched in PATH)
  std::string output_path;        ///< stdout and stderr go to this file ("" : inherited)
  double timeout_s = 0;           ///< > 0: SIGTERM to the process group after this, SIGKILL 5 s later
  bool own_group = false;         ///< start the child in its own process group (needed for the timeout kill)
  std::function<void()> poll;     ///< called about every poll_s while the child runs
  double poll_s = 1.0;
  const volatile std::sig_atomic_t* stop = nullptr;  ///< when it becomes non-zero: SIGTERM to the child
};

struct ProcessResult {
  bool started = false;
  int exit_code = -1;  ///< when it exited normally
  int signal = 0;      ///< when a signal ended it
  bool timed_out = false;
  double wall_s = 0;
  std::string error;  ///< why it could not start
};

/// Runs the child to its end. Never throws for the child's failures; see ProcessResult.
ProcessResult runProcess(const ProcessSpec& spec);

/// Runs argv and returns its stdout and stderr together ("" when it cannot start).
std::string captureOutput(const std::vector<std::string>& argv, double timeout_s = 60);

/// One word for a POSIX shell line: kept as is when safe, else in single quotes.
std::string shellQuote(const std::string& word);
std::string shellLine(const std::vector<std::string>& argv);

/// "SIGSEGV" for 11, "signal 42" for unnamed ones.
std::string signalName(int sig);

/// The path of the running program (/proc/self/exe).
std::string selfExecutable();

}  // namespace dsmloop::bench
