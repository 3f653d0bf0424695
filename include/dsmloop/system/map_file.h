#pragma once
// Map files (`dsmloop run --save-map FILE`, docs/run.md "Map files"): the whole map of a run in
// one binary file, versioned and checksummed, read back exactly.
//
// Layout (little-endian): "DSMLMAP\n", uint32 version (1), uint32 pattern size (kPatternSize),
// uint64 payload bytes, uint64 FNV-1a 64 of the payload, then the payload: the camera the map is
// in (the refined one), the vocabulary's fingerprint (0: no database), every keyframe (id, frame
// index, timestamp, T_world_cam, affine light, exposure, fixed, segment, the image as stored
// (lossless PNG for 8-bit images, raw float otherwise), the points with every field, the corners
// with their ORB descriptors, the place candidates), the keyframe database's BoW vectors and the
// accepted loop edges. Candidate points and image pyramids are not saved (a loaded keyframe is
// dormant: its pyramid is rebuilt from the image when it is used).
#include <cstdint>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "dsmloop/io/camera.h"
#include "dsmloop/mapping/map.h"
#include "dsmloop/place/database.h"
#include "dsmloop/place/vocabulary.h"

namespace dsmloop {

inline constexpr uint32_t kMapFileVersion = 1;

class System;

struct MapFile {
  PinholeCamera camera;
  uint64_t vocabulary_fingerprint = 0;
  std::vector<std::unique_ptr<Keyframe>> keyframes;
  std::vector<std::pair<int64_t, BowVector>> database;  ///< keyframe id, its BoW vector
  std::vector<std::pair<int, int>> loops;               ///< accepted loop edges (keyframe ids)
};

/// Identifies a vocabulary (its branching, depth, word weights and node descriptors): a map's
/// BoW vectors only mean something with the vocabulary they were made with.
uint64_t vocabularyFingerprint(const Vocabulary& vocabulary);

/// Writes the map (under a temporary name, renamed when complete). `database` may be null.
/// Throws InputError naming the file when it cannot be written.
void writeMapFile(const std::string& path, const Map& map, const PinholeCamera& camera, const KeyframeDatabase* database,
                  uint64_t vocabulary_fingerprint, const std::vector<std::pair<int, int>>& loops);

/// Writes a finished System's map (after System::finish()): its keyframes, the refined camera, the
/// database and fingerprint when it has a vocabulary, the accepted loops (a loaded map's too).
void writeMapFile(const std::string& path, const System& system);

/// Reads a map file. Throws InputError naming the file for anything else than a whole map file of
/// this version: not a map file, another version, truncated, checksum mismatch, numbers out of
/// range.
MapFile readMapFile(const std::string& path);
/// The same on a file's bytes; `source` names it in the errors. Every keyframe image is decoded
/// once here (a few ms each), so that a map that loads never fails later on its pixels.
MapFile parseMapFile(const std::vector<char>& bytes, const std::string& source);

/// Fills `database` with the map's BoW vectors. Throws InputError (naming `source`) when the map
/// was made with another vocabulary, or names words the vocabulary does not have.
void loadMapDatabase(const MapFile& map, const Vocabulary& vocabulary, KeyframeDatabase& database, const std::string& source);

}  // namespace dsmloop
