#pragma once
// Error types. Bad input (files, calibration, timestamps, trajectories, options) throws InputError
// with a one-line message that names the file and the problem; the program prints it and exits 2.
#include <stdexcept>
#include <string>

namespace dsmloop {

class InputError : public std::runtime_error {
 public:
  explicit InputError(const std::string& what) : std::runtime_error(what) {}
  InputError(const std::string& file, const std::string& problem)
      : std::runtime_error(file + ": " + problem) {}
};

/// Exit codes of the command-line program.
enum ExitCode : int { kExitOk = 0, kExitFailure = 1, kExitBadInput = 2 };

}  // namespace dsmloop
