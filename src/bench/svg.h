#pragma once
// A tiny SVG writer for the report's plots: a plot area with linear or log axes, ticks, lines,
// boxes and a legend. Private to the bench module.
#include <array>
#include <string>
#include <vector>

namespace dsmloop::bench::svg {

/// Colour of the k-th method (a fixed palette, cycling).
const char* colour(size_t k);
/// Escapes &, <, >, " for text and attributes.
std::string escape(const std::string& s);

/// One axis: maps [lo, hi] to pixels [p0, p1]; log10 when log is set (lo, hi > 0).
struct Axis {
  double lo = 0, hi = 1, p0 = 0, p1 = 1;
  bool log = false;
  double operator()(double v) const;
  /// About n round tick values inside [lo, hi] (powers of ten and 2, 5 for a log axis).
  std::vector<double> ticks(int n = 5) const;
};

class Plot {
 public:
  /// A width x height picture with the plot area inside the margins.
  Plot(int width, int height, const std::string& title);
  Axis x, y;
  /// Sets the axes' data ranges (pixels come from the size and margins); widens empty ranges.
  void setRanges(double x_lo, double x_hi, double y_lo, double y_hi, bool x_log = false);
  /// Equal scales on both axes (for top views): the larger span decides.
  void setEqualRanges(double x_lo, double x_hi, double y_lo, double y_hi);
  void axes(const std::string& x_label, const std::string& y_label, bool x_ticks = true);
  void polyline(const std::vector<std::array<double, 2>>& pts, const std::string& colour, double width,
                const std::string& extra = "");
  void line(double x0, double y0, double x1, double y1, const std::string& colour, double width = 1);
  void rect(double x0, double y0, double x1, double y1, const std::string& stroke, const std::string& fill);
  void circle(double x, double y, double r, const std::string& colour);
  /// Text at data coordinates (anchor start|middle|end).
  void text(double x, double y, const std::string& s, const std::string& anchor = "middle", int size = 11);
  /// Text at pixel coordinates.
  void textPx(double px, double py, const std::string& s, const std::string& anchor = "start", int size = 11);
  void legend(const std::vector<std::pair<std::string, std::string>>& names_colours);
  std::string str() const;

 private:
  int width_, height_;
  double left_ = 60, right_ = 15, top_ = 30, bottom_ = 45;
  std::string body_;
};

}  // namespace dsmloop::bench::svg
