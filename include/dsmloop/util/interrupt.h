#pragma once
// Ctrl-C (SIGINT) and SIGTERM during a long job. While an InterruptScope lives, the first such
// signal only sets a flag that the job polls (it stops early and writes what it has); the
// signal's default action is restored at the same time, so a second one ends the process at once.
namespace dsmloop {

class InterruptScope {
 public:
  InterruptScope();   ///< installs the handlers and clears the flag
  ~InterruptScope();  ///< restores the previous handlers
  InterruptScope(const InterruptScope&) = delete;
  InterruptScope& operator=(const InterruptScope&) = delete;
};

/// The first SIGINT/SIGTERM received inside an InterruptScope, or 0.
int interruptSignal();

/// "SIGINT" or "SIGTERM" (or "signal N") for the signal returned by interruptSignal().
const char* interruptName(int sig);

}  // namespace dsmloop
