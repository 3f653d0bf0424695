#include "svg.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>

namespace dsmloop::bench::svg {

const char* colour(size_t k) {
  static const char* const palette[] = {"#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#17becf"};
  return palette[k % (sizeof(palette) / sizeof(palette[0]))];
}

std::string escape(const std::string& s) {
  std::string o;
  for (char c : s) {
    if (c == '&') o += "&amp;";
    else if (c == '<') o += "&lt;";
    else if (c == '>') o += "&gt;";
    else if (c == '"') o += "&quot;";
    else o += c;
  }
  return o;
}

double Axis::operator()(double v) const {
  const double a = log ? std::log10(lo) : lo, b = log ? std::log10(hi) : hi;
  const double u = log ? std::log10(std::max(v, 1e-300)) : v;
  return p0 + (u - a) / (b - a) * (p1 - p0);
}

std::vector<double> Axis::ticks(int n) const {
  std::vector<double> t;
  if (log) {
    for (int e = static_cast<int>(std::floor(std::log10(lo))); e <= static_cast<int>(std::ceil(std::log10(hi))); ++e)
      for (double m : {1.0, 2.0, 5.0}) {
        const double v = m * std::pow(10.0, e);
        if (v >= lo * (1 - 1e-9) && v <= hi * (1 + 1e-9)) t.push_back(v);
      }
    return t;
  }
  const double raw = (hi - lo) / std::max(1, n);
  const double p = std::pow(10.0, std::floor(std::log10(raw)));
  const double step = raw / p < 1.5 ? p : raw / p < 3.5 ? 2 * p : raw / p < 7.5 ? 5 * p : 10 * p;
  for (double v = std::ceil(lo / step) * step; v <= hi + 1e-9 * step; v += step) t.push_back(std::abs(v) < 1e-12 * step ? 0 : v);
  return t;
}

Plot::Plot(int width, int height, const std::string& title) : width_(width), height_(height) {
  textPx(width / 2.0, 18, title, "middle", 13);
}

void Plot::setRanges(double x_lo, double x_hi, double y_lo, double y_hi, bool x_log) {
  const auto widen = [](double& lo, double& hi, bool log) {
    if (hi > lo) return;
    if (log) lo /= 2, hi *= 2;
    else lo -= 0.5, hi += 0.5;
  };
  widen(x_lo, x_hi, x_log);
  widen(y_lo, y_hi, false);
  x = {x_lo, x_hi, left_, width_ - right_, x_log};
  y = {y_lo, y_hi, height_ - bottom_, top_, false};
}

void Plot::setEqualRanges(double x_lo, double x_hi, double y_lo, double y_hi) {
  const double w = width_ - left_ - right_, h = height_ - top_ - bottom_;
  const double k = std::max({(x_hi - x_lo) / w, (y_hi - y_lo) / h, 1e-9});  // metres per pixel
  const double cx = (x_lo + x_hi) / 2, cy = (y_lo + y_hi) / 2;
  setRanges(cx - k * w / 2, cx + k * w / 2, cy - k * h / 2, cy + k * h / 2);
}

void Plot::axes(const std::string& x_label, const std::string& y_label, bool x_ticks) {
  line(x.lo, y.lo, x.hi, y.lo, "#000");
  line(x.lo, y.lo, x.lo, y.hi, "#000");
  if (x_ticks)
    for (double v : x.ticks()) {
      body_ += fmt::format("<line x1=\"{0:.1f}\" y1=\"{1:.1f}\" x2=\"{0:.1f}\" y2=\"{2:.1f}\" stroke=\"#000\"/>\n", x(v), y.p0, y.p0 + 4);
      textPx(x(v), y.p0 + 16, fmt::format("{:.3g}", v), "middle", 10);
    }
  for (double v : y.ticks()) {
    body_ += fmt::format("<line x1=\"{0:.1f}\" y1=\"{1:.1f}\" x2=\"{2:.1f}\" y2=\"{1:.1f}\" stroke=\"#ddd\"/>\n", x.p0, y(v), x.p1);
    textPx(x.p0 - 5, y(v) + 4, fmt::format("{:.3g}", v), "end", 10);
  }
  textPx((x.p0 + x.p1) / 2, height_ - 8, x_label, "middle", 11);
  body_ += fmt::format("<text x=\"14\" y=\"{0:.1f}\" font-size=\"11\" text-anchor=\"middle\" transform=\"rotate(-90 14 {0:.1f})\">{1}</text>\n",
                       (y.p0 + y.p1) / 2, escape(y_label));
}

void Plot::polyline(const std::vector<std::array<double, 2>>& pts, const std::string& colour, double width,
                    const std::string& extra) {
  std::string p;
  for (const auto& q : pts) p += fmt::format("{:.1f},{:.1f} ", x(q[0]), y(q[1]));
  body_ += fmt::format("<polyline fill=\"none\" stroke=\"{}\" stroke-width=\"{}\" {} points=\"{}\"/>\n", colour, width, extra, p);
}

void Plot::line(double x0, double y0, double x1, double y1, const std::string& colour, double width) {
  body_ += fmt::format("<line x1=\"{:.1f}\" y1=\"{:.1f}\" x2=\"{:.1f}\" y2=\"{:.1f}\" stroke=\"{}\" stroke-width=\"{}\"/>\n", x(x0),
                       y(y0), x(x1), y(y1), colour, width);
}

void Plot::rect(double x0, double y0, double x1, double y1, const std::string& stroke, const std::string& fill) {
  const double a = std::min(x(x0), x(x1)), b = std::min(y(y0), y(y1));
  body_ += fmt::format("<rect x=\"{:.1f}\" y=\"{:.1f}\" width=\"{:.1f}\" height=\"{:.1f}\" stroke=\"{}\" fill=\"{}\"/>\n", a, b,
                       std::abs(x(x1) - x(x0)), std::abs(y(y1) - y(y0)), stroke, fill);
}

void Plot::circle(double cx, double cy, double r, const std::string& colour) {
  body_ += fmt::format("<circle cx=\"{:.1f}\" cy=\"{:.1f}\" r=\"{}\" fill=\"none\" stroke=\"{}\"/>\n", x(cx), y(cy), r, colour);
}

void Plot::text(double tx, double ty, const std::string& s, const std::string& anchor, int size) { textPx(x(tx), y(ty), s, anchor, size); }

void Plot::textPx(double px, double py, const std::string& s, const std::string& anchor, int size) {
  body_ += fmt::format("<text x=\"{:.1f}\" y=\"{:.1f}\" font-size=\"{}\" text-anchor=\"{}\">{}</text>\n", px, py, size, anchor, escape(s));
}

void Plot::legend(const std::vector<std::pair<std::string, std::string>>& names_colours) {
  double py = top_ + 12;
  for (const auto& [name, c] : names_colours) {
    body_ += fmt::format("<line x1=\"{0:.1f}\" y1=\"{1:.1f}\" x2=\"{2:.1f}\" y2=\"{1:.1f}\" stroke=\"{3}\" stroke-width=\"3\"/>\n",
                         x.p1 - 120, py - 4, x.p1 - 100, c);
    textPx(x.p1 - 95, py, name, "start", 11);
    py += 15;
  }
}

std::string Plot::str() const {
  return fmt::format("<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{0}\" height=\"{1}\" viewBox=\"0 0 {0} {1}\" "
                     "font-family=\"sans-serif\">\n<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n{2}</svg>\n",
                     width_, height_, body_);
}

}  // namespace dsmloop::bench::svg
