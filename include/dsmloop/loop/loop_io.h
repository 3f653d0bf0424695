#pragma once
// Loop-closure outputs: loops.csv (one row per verified candidate; tx ty tz: the query camera's
// centre in the match camera's frame as the loop's Sim(3) measures it, match map units) and the
// "loops" section of run.json. Format in docs/run.md ("loops.csv").
#include <nlohmann/json_fwd.hpp>
#include <string>
#include <vector>

#include "dsmloop/loop/loop_closer.h"

namespace dsmloop {

/// Writes loops.csv; throws InputError naming the file when it cannot be written.
void writeLoopsCsv(const std::string& path, const std::vector<LoopRecord>& records);
/// Reads the accepted rows of a loops.csv: (query t_ns, match t_ns). Throws InputError on a bad file.
std::vector<std::pair<int64_t, int64_t>> readAcceptedLoops(const std::string& path);
/// run.json's "loops" object: candidates, verified, accepted, rejected by reason, PGO count and
/// times, verification times (median, max), latency from keyframe to applied correction.
nlohmann::json loopStatsJson(const LoopStats& stats, bool enabled);

}  // namespace dsmloop
