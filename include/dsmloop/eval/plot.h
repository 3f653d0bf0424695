#pragma once
// Figures of an evaluation (`dsmloop eval --plot`): the data both the SVG and the PNG figures are
// drawn from, and the PNG figure (OpenCV): a top view of the aligned estimate over the reference,
// x/y/z over time and the APE over time, with axis ticks, labels and a legend.
#include <string>
#include <utility>
#include <vector>

#include "dsmloop/eval/eval.h"

namespace dsmloop {

/// Plot axes (0 = x, 1 = y, 2 = z) for a plane name: "xy", "xz", "yz", or "auto": the two axes along
/// which the reference (then the estimate) extends most, in x < y < z order. Throws InputError.
std::pair<int, int> plotAxes(const std::string& plane, const Trajectory& ref, const Trajectory& est);

/// What the figures show, taken from an EvalResult (associated poses, aligned estimate).
struct PlotData {
  int ax = 0, ay = 1;              ///< the top view's axes
  std::vector<double> t_s;         ///< time of each associated pose, seconds from the first
  std::vector<Vec3> ref, est;      ///< reference and aligned estimate positions, same length
  std::vector<double> ape;         ///< APE of each pose (empty if it was not computed)
  std::string ape_unit;            ///< "m", "deg", ...
  std::vector<std::string> title;  ///< lines: metric, alignment
  double scale = 1;                ///< alignment scale
  ErrorStats ape_stats;
  bool by_index = false;           ///< KITTI: the time axis is the pose index
  /// Loop edges to draw on the top view (`eval --loops`): aligned estimate positions of the two
  /// keyframes of each accepted loop.
  std::vector<std::pair<Vec3, Vec3>> loops;
};
/// plane as for plotAxes. Throws InputError for a bad plane name.
PlotData preparePlot(const EvalResult& r, const std::string& plane);
/// Adds loop edges given by the timestamps of their two keyframes (loops.csv's accepted rows):
/// each end is the aligned estimate's pose nearest in time (within max_dt_s; an edge with an end
/// farther away is skipped). Returns the number of edges added.
size_t addLoopEdges(PlotData& d, const EvalResult& r, const std::vector<std::pair<int64_t, int64_t>>& loops_t_ns,
                    double max_dt_s = 0.05);

/// Writes the PNG figure (or any format cv::imwrite knows from the extension). Throws InputError
/// naming the file when it cannot be written.
void writePlotPng(const std::string& path, const PlotData& data);

}  // namespace dsmloop
