// The evaluation figure drawn with OpenCV: top view, x/y/z over time, APE over time.
#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>

#include "dsmloop/eval/plot.h"

#include <optional>
#include "dsmloop/util/error.h"

namespace dsmloop {

std::pair<int, int> plotAxes(const std::string& plane, const Trajectory& ref, const Trajectory& est) {
  if (plane == "xy") return {0, 1};
  if (plane == "xz") return {0, 2};
  if (plane == "yz") return {1, 2};
  if (plane != "auto") throw InputError("--plot-plane '" + plane + "': expected auto, xy, xz or yz");
  const Trajectory& t = ref.empty() ? est : ref;
  if (t.empty()) return {0, 1};
  Vec3 lo = t.T_world_cam[0].translation(), hi = lo;
  for (const SE3& T : t.T_world_cam) lo = lo.cwiseMin(T.translation()), hi = hi.cwiseMax(T.translation());
  const Vec3 ext = hi - lo;
  int drop = 0;  // the axis of least extent is left out (ties: the later axis is kept)
  for (int k = 1; k < 3; ++k)
    if (ext[k] < ext[drop]) drop = k;
  if (drop == 0) return {1, 2};
  if (drop == 1) return {0, 2};
  return {0, 1};
}

PlotData preparePlot(const EvalResult& r, const std::string& plane) {
  PlotData d;
  std::tie(d.ax, d.ay) = plotAxes(plane, r.ref_matched, r.est_aligned);
  const size_t n = std::min(r.ref_matched.size(), r.est_aligned.size());
  d.by_index = r.est_aligned.by_index || r.ref_matched.by_index;
  for (size_t i = 0; i < n; ++i) {
    d.ref.push_back(r.ref_matched.T_world_cam[i].translation());
    d.est.push_back(r.est_aligned.T_world_cam[i].translation());
    d.t_s.push_back(d.by_index ? static_cast<double>(i)
                               : 1e-9 * static_cast<double>(r.est_aligned.t_ns[i] - r.est_aligned.t_ns[0]));
  }
  if (r.ape.errors.size() == n) d.ape = r.ape.errors;
  d.ape_unit = r.ape.unit;
  d.ape_stats = r.ape.stats;
  d.scale = r.alignment.S_ref_est.scale();
  std::istringstream title(r.ape.title);
  for (std::string line; std::getline(title, line);)
    if (!line.empty()) d.title.push_back(line);
  return d;
}

namespace {

const cv::Scalar kBlack(0, 0, 0), kGrid(225, 225, 225), kRef(160, 160, 160), kEst(210, 100, 0), kErr(30, 30, 210), kLoop(40, 170, 40);
const int kFont = cv::FONT_HERSHEY_SIMPLEX;

/// A "nice" tick step (1, 2 or 5 times a power of ten) giving about `target` intervals over span.
double niceStep(double span, int target) {
  if (!(span > 0) || !std::isfinite(span)) return 1;
  const double raw = span / target, p = std::pow(10.0, std::floor(std::log10(raw))), f = raw / p;
  return (f < 1.5 ? 1 : f < 3.5 ? 2 : f < 7.5 ? 5 : 10) * p;
}

std::string tickLabel(double v, double step) {
  const int decimals = std::max(0, static_cast<int>(-std::floor(std::log10(step) + 1e-9)));
  if (std::abs(v) < step * 1e-6) v = 0;
  return fmt::format("{:.{}f}", v, decimals);
}

void text(cv::Mat& img, const std::string& s, cv::Point at, double size = 0.45, const cv::Scalar& c = kBlack,
          int thick = 1) {
  cv::putText(img, s, at, kFont, size, c, thick, cv::LINE_AA);
}
int textWidth(const std::string& s, double size = 0.45, int thick = 1) {
  int base = 0;
  return cv::getTextSize(s, kFont, size, thick, &base).width;
}

/// A plotting area in pixels with data ranges; draws grid, ticks, labels and the frame.
struct Axes {
  cv::Rect box;
  double x0 = 0, x1 = 1, y0 = 0, y1 = 1;
  cv::Point2d px(double x, double y) const {
    return {box.x + (x - x0) / (x1 - x0) * box.width, box.y + box.height - (y - y0) / (y1 - y0) * box.height};
  }
  void draw(cv::Mat& img, const std::string& xlabel, const std::string& ylabel, const std::string& title) const {
    cv::rectangle(img, box, cv::Scalar(255, 255, 255), cv::FILLED);
    const double sx = niceStep(x1 - x0, 6), sy = niceStep(y1 - y0, 4);
    for (double v = std::ceil(x0 / sx) * sx; v <= x1 + 1e-9 * sx; v += sx) {
      const int x = static_cast<int>(std::lround(px(v, y0).x));
      cv::line(img, {x, box.y}, {x, box.y + box.height}, kGrid, 1);
      cv::line(img, {x, box.y + box.height}, {x, box.y + box.height + 5}, kBlack, 1);
      const std::string l = tickLabel(v, sx);
      text(img, l, {x - textWidth(l, 0.4) / 2, box.y + box.height + 20}, 0.4);
    }
    for (double v = std::ceil(y0 / sy) * sy; v <= y1 + 1e-9 * sy; v += sy) {
      const int y = static_cast<int>(std::lround(px(x0, v).y));
      cv::line(img, {box.x, y}, {box.x + box.width, y}, kGrid, 1);
      cv::line(img, {box.x - 5, y}, {box.x, y}, kBlack, 1);
      const std::string l = tickLabel(v, sy);
      text(img, l, {box.x - 8 - textWidth(l, 0.4), y + 5}, 0.4);
    }
    cv::rectangle(img, box, kBlack, 1);
    text(img, xlabel, {box.x + box.width - textWidth(xlabel), box.y + box.height + 38});
    text(img, ylabel, {box.x + 4, box.y - 6});
    if (!title.empty()) text(img, title, {box.x + (box.width - textWidth(title, 0.5)) / 2, box.y - 6}, 0.5);
  }
  void polyline(cv::Mat& img, const std::vector<double>& xs, const std::vector<double>& ys, const cv::Scalar& c,
                int thick = 1) const {
    // 3 bits of sub-pixel precision; clipped to the box
    std::vector<cv::Point> pts;
    pts.reserve(xs.size());
    for (size_t i = 0; i < xs.size(); ++i) {
      const cv::Point2d p = px(xs[i], ys[i]);
      pts.emplace_back(static_cast<int>(std::lround(p.x * 8)), static_cast<int>(std::lround(p.y * 8)));
    }
    cv::Mat roi = img(box);
    for (cv::Point& p : pts) p -= cv::Point(box.x * 8, box.y * 8);
    if (pts.size() == 1) cv::circle(roi, pts[0], 2 * 8, c, cv::FILLED, cv::LINE_AA, 3);
    else cv::polylines(roi, pts, false, c, thick, cv::LINE_AA, 3);
  }
};

/// Range with a 5 % margin (and a minimum span so that a constant signal is drawn in the middle).
std::pair<double, double> range(std::initializer_list<const std::vector<double>*> vs) {
  double lo = 1e300, hi = -1e300;
  for (const auto* v : vs)
    for (double x : *v)
      if (std::isfinite(x)) lo = std::min(lo, x), hi = std::max(hi, x);
  if (lo > hi) return {0, 1};
  double span = hi - lo;
  if (span < 1e-9 * std::max(1.0, std::abs(hi))) span = std::max(1e-3, 0.1 * std::abs(hi));
  const double mid = 0.5 * (lo + hi);
  if (hi - lo < span) lo = mid - 0.5 * span, hi = mid + 0.5 * span;
  return {lo - 0.05 * span, hi + 0.05 * span};
}

void legendEntry(cv::Mat& img, cv::Point at, const cv::Scalar& c, const std::string& label) {
  cv::line(img, at + cv::Point(0, -5), at + cv::Point(28, -5), c, 2, cv::LINE_AA);
  text(img, label, at + cv::Point(36, 0));
}

}  // namespace

size_t addLoopEdges(PlotData& d, const EvalResult& r, const std::vector<std::pair<int64_t, int64_t>>& loops_t_ns,
                    double max_dt_s) {
  const std::vector<int64_t>& ts = r.est_aligned.t_ns;
  auto nearest = [&](int64_t t) -> std::optional<Vec3> {
    if (ts.empty()) return std::nullopt;
    auto it = std::lower_bound(ts.begin(), ts.end(), t);
    size_t i = static_cast<size_t>(it - ts.begin());
    if (i == ts.size() || (i > 0 && std::llabs(ts[i - 1] - t) < std::llabs(ts[i] - t))) --i;
    if (std::llabs(ts[i] - t) * 1e-9 > max_dt_s) return std::nullopt;
    return r.est_aligned.T_world_cam[i].translation();
  };
  size_t n = 0;
  for (const auto& [tq, tm] : loops_t_ns) {
    const auto a = nearest(tq), b = nearest(tm);
    if (!a || !b) continue;
    d.loops.push_back({*a, *b});
    ++n;
  }
  return n;
}

void writePlotPng(const std::string& path, const PlotData& d) {
  const int W = 1500, H = 1020;
  cv::Mat img(H, W, CV_8UC3, cv::Scalar(248, 248, 248));
  const char* names = "xyz";
  const size_t n = d.ref.size();
  std::array<std::vector<double>, 3> ref_c, est_c;
  for (int k = 0; k < 3; ++k)
    for (size_t i = 0; i < n; ++i) ref_c[k].push_back(d.ref[i][k]), est_c[k].push_back(d.est[i][k]);

  // title
  std::string head = d.title.empty() ? "APE" : d.title[0];
  for (size_t i = 1; i < d.title.size(); ++i) head += "  " + d.title[i];
  text(img, head, {20, 30}, 0.6, kBlack, 1);

  // top view, equal scale on both axes
  Axes top;
  top.box = cv::Rect(90, 80, 620, 620);
  {
    auto [xa, xb] = range({&ref_c[d.ax], &est_c[d.ax]});
    auto [ya, yb] = range({&ref_c[d.ay], &est_c[d.ay]});
    const double span = std::max(xb - xa, yb - ya), cx = 0.5 * (xa + xb), cy = 0.5 * (ya + yb);
    top.x0 = cx - 0.5 * span, top.x1 = cx + 0.5 * span, top.y0 = cy - 0.5 * span, top.y1 = cy + 0.5 * span;
  }
  const std::string ux = std::string(1, names[d.ax]) + " [m]", uy = std::string(1, names[d.ay]) + " [m]";
  top.draw(img, ux, uy, fmt::format("top view ({}{} plane)", names[d.ax], names[d.ay]));
  top.polyline(img, ref_c[d.ax], ref_c[d.ay], kRef, 3);
  top.polyline(img, est_c[d.ax], est_c[d.ay], kEst, 2);
  for (const auto& [a, b] : d.loops) top.polyline(img, {a[d.ax], b[d.ax]}, {a[d.ay], b[d.ay]}, kLoop, 1);
  if (n) {
    const cv::Point2d s = top.px(ref_c[d.ax][0], ref_c[d.ay][0]);
    cv::circle(img, cv::Point(static_cast<int>(s.x), static_cast<int>(s.y)), 5, kBlack, 1, cv::LINE_AA);
    text(img, "start", cv::Point(static_cast<int>(s.x) + 7, static_cast<int>(s.y) - 7), 0.4);
  }

  // legend and statistics under the top view
  int y = 760;
  legendEntry(img, {90, y}, kRef, "reference (ground truth, associated poses)");
  legendEntry(img, {90, y + 24}, kEst, fmt::format("estimate, aligned (scale {:.6g})", d.scale));
  legendEntry(img, {90, y + 48}, kErr, "APE");
  if (!d.loops.empty()) {
    legendEntry(img, {500, y}, kLoop, fmt::format("{} loop edges", d.loops.size()));
  }
  y += 90;
  const ErrorStats& st = d.ape_stats;
  if (st.count) {
    text(img, fmt::format("APE ({}):  rmse {:.6g}   mean {:.6g}   median {:.6g}", d.ape_unit, st.rmse, st.mean, st.median),
         {90, y});
    text(img, fmt::format("std {:.6g}   min {:.6g}   max {:.6g}   n {}", st.std, st.min, st.max, st.count), {90, y + 24});
  }

  // x, y, z and the APE over time
  const std::string tl = d.by_index ? "pose index" : "t [s]";
  const auto [t0, t1] = range({&d.t_s});
  for (int k = 0; k < 4; ++k) {
    Axes a;
    a.box = cv::Rect(850, 80 + k * 235, 620, 170);
    a.x0 = t0, a.x1 = t1;
    if (k < 3) {
      std::tie(a.y0, a.y1) = range({&ref_c[k], &est_c[k]});
      a.draw(img, tl, std::string(1, names[k]) + " [m]", "");
      a.polyline(img, d.t_s, ref_c[k], kRef, 3);
      a.polyline(img, d.t_s, est_c[k], kEst, 1);
    } else {
      std::tie(a.y0, a.y1) = range({&d.ape});
      a.y0 = std::min(a.y0, 0.0);
      a.draw(img, tl, "APE [" + d.ape_unit + "]", "");
      if (!d.ape.empty()) a.polyline(img, d.t_s, d.ape, kErr, 1);
      if (st.count) {
        const int yr = static_cast<int>(std::lround(a.px(t0, st.rmse).y));
        if (yr > a.box.y && yr < a.box.y + a.box.height) {
          for (int x = a.box.x; x < a.box.x + a.box.width; x += 12)
            cv::line(img, {x, yr}, {std::min(x + 6, a.box.x + a.box.width), yr}, kErr, 1);
          const std::string label = fmt::format("dashed: rmse {:.4g}", st.rmse);
          cv::rectangle(img, cv::Rect(a.box.x + 4, a.box.y + 3, textWidth(label, 0.4) + 8, 18),
                        cv::Scalar(255, 255, 255), cv::FILLED);
          text(img, label, {a.box.x + 8, a.box.y + 16}, 0.4, kErr);
        }
      }
    }
  }

  bool ok = false;
  try {
    ok = cv::imwrite(path, img);
  } catch (const cv::Exception&) {
    throw InputError(path, "cannot write the plot (unknown image extension or unwritable folder)");
  }
  if (!ok) throw InputError(path, "cannot write the plot");
}

}  // namespace dsmloop
