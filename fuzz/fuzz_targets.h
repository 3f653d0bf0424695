#pragma once
// Fuzz entry points: one function per input parser, fed arbitrary bytes. Compiled into the libFuzzer
// binaries (fuzz_main.cpp, clang with -fsanitize=fuzzer,address,undefined; scripts/fuzz.sh) and into
// the normal test that replays the kept corpus (tests/fuzz/corpus_replay_test.cpp).
//
// Each function returns 0. Bad input must end in InputError (caught here); any other exception
// escapes (the fuzzer reports it as a crash, the replay test as a failure), and so do a crash,
// a sanitizer report, a hang, a huge allocation or a leak.
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

namespace dsmloop {
class Vocabulary;
}

namespace dsmloop::fuzz {

using TargetFn = int (*)(const uint8_t* data, size_t size);

struct Target {
  const char* name;     ///< fuzz/corpus/<name>/, binary fuzz_<name>
  TargetFn fn;
  const char* feeds;    ///< what the bytes are, for docs and messages
};

/// Calibration YAML (EuRoC sensor.yaml, Kalibr camchain, ROS/OpenCV camera_info) -> parse, check,
/// undistortion maps.
int calibYaml(const uint8_t* data, size_t size);
/// KITTI calib.txt -> P0/P1 -> calibration as the KITTI reader builds it, check.
int calibKitti(const uint8_t* data, size_t size);
/// DSO / TUM monoVO camera.txt -> parse, check, undistortion maps with the file's options.
int cameraTxt(const uint8_t* data, size_t size);
/// Trajectory text read as TUM, EuRoC CSV and KITTI (the given format and auto-detection).
int trajTum(const uint8_t* data, size_t size);
int trajEuroc(const uint8_t* data, size_t size);
int trajKitti(const uint8_t* data, size_t size);
/// Vocabulary file bytes (as given, and with the checksum recomputed so the structure checks are
/// reached) -> load, then a few descriptors through the tree.
int vocabulary(const uint8_t* data, size_t size);
/// Zip archive bytes (written to a temporary file) -> central directory, every entry read.
int zip(const uint8_t* data, size_t size);
/// Run configuration YAML -> RunConfig (unknown keys, types, ranges), and the written config
/// (--print-config, config.yaml) read back to the same options.
int config(const uint8_t* data, size_t size);
/// Image path: 1 byte of camera model + 8 bytes of distortion, then encoded image bytes (any
/// format: those frames are not read from must be refused) ->
/// decodeGreyImage -> undistortion into a pinhole camera (8-bit and float).
int image(const uint8_t* data, size_t size);

/// Map file bytes (as given, and with the header's length and checksum made right so that the
/// payload's checks are reached) -> parseMapFile, images decoded, the database loaded with
/// fuzzVocabulary().
int mapFile(const uint8_t* data, size_t size);

/// The small vocabulary the map_file target loads databases with (its seeds are made with it).
const Vocabulary& fuzzVocabulary();

/// All targets, in the order of docs/reliability.md.
const std::vector<Target>& targets();

}  // namespace dsmloop::fuzz
