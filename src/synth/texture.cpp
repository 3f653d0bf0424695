// Procedural, natural-image-like textures and their mip pyramids.
#include <algorithm>
#include <cmath>
#include <functional>
#include <vector>

#include <opencv2/imgproc.hpp>

#include "dsmloop/synth/scene.h"
#include "dsmloop/util/error.h"
#include "rng.h"

namespace dsmloop::synth {

namespace {

bool isPowerOfTwo(int n) { return n > 0 && (n & (n - 1)) == 0; }

inline float fade(float t) { return t * t * t * (t * (t * 6.f - 15.f) + 10.f); }

/// One octave of periodic value noise (values in [-1, 1]) with cells of cell_x x cell_y texels,
/// added with weight `amp` into `img` (CV_32F, size x size; cells must divide size).
void addValueNoise(cv::Mat& img, int cell_x, int cell_y, float amp, Rng& rng) {
  const int n = img.cols;
  const int px = std::max(1, n / cell_x), py = std::max(1, n / cell_y);
  std::vector<float> lattice(static_cast<size_t>(px) * py);
  for (float& v : lattice) v = static_cast<float>(rng.uniform(-1.0, 1.0));
  std::vector<int> ix0(n), ix1(n);
  std::vector<float> wx(n);
  const float cx = static_cast<float>(n) / px, cy = static_cast<float>(n) / py;
  for (int x = 0; x < n; ++x) {
    const float f = (x + 0.5f) / cx;
    const int i = static_cast<int>(std::floor(f));
    ix0[x] = ((i % px) + px) % px;
    ix1[x] = (ix0[x] + 1) % px;
    wx[x] = fade(f - i);
  }
  for (int y = 0; y < n; ++y) {
    const float f = (y + 0.5f) / cy;
    const int j = static_cast<int>(std::floor(f));
    const int j0 = ((j % py) + py) % py, j1 = (j0 + 1) % py;
    const float wy = fade(f - j);
    const float* r0 = &lattice[static_cast<size_t>(j0) * px];
    const float* r1 = &lattice[static_cast<size_t>(j1) * px];
    float* out = img.ptr<float>(y);
    for (int x = 0; x < n; ++x) {
      const float a = r0[ix0[x]] + wx[x] * (r0[ix1[x]] - r0[ix0[x]]);
      const float b = r1[ix0[x]] + wx[x] * (r1[ix1[x]] - r1[ix0[x]]);
      out[x] += amp * (a + wy * (b - a));
    }
  }
}

/// Fractal (1/f-like) noise: octaves from `largest` texels down to 2; amplitude ~ cell^hurst.
/// Normalised to a standard deviation of about 1. `aniso` stretches cells along x.
cv::Mat fractalNoise(int n, int largest, double hurst, Rng& rng, int aniso = 1) {
  cv::Mat img(n, n, CV_32F, cv::Scalar(0));
  double var = 0;
  for (int cell = std::min(largest, n); cell >= 2; cell /= 2) {
    const float amp = static_cast<float>(std::pow(cell / static_cast<double>(largest), hurst));
    addValueNoise(img, std::min(n, cell * aniso), cell, amp, rng);
    var += amp * amp / 3.0 * 0.45;  // variance of the interpolated lattice, roughly
  }
  img *= static_cast<float>(1.0 / std::sqrt(std::max(var, 1e-9)));
  return img;
}

/// Draws a shape at the 9 wrapped positions so that textures tile without seams.
void drawWrapped(cv::Mat& img, const std::function<void(cv::Mat&, cv::Point)>& draw) {
  const int n = img.cols;
  for (int dy = -1; dy <= 1; ++dy)
    for (int dx = -1; dx <= 1; ++dx) draw(img, cv::Point(dx * n, dy * n));
}

double logUniform(Rng& rng, double lo, double hi) { return lo * std::pow(hi / lo, rng.uniform()); }

/// Random shapes with sharp edges and corners, sizes spread over scales [smin, smax] texels.
void addShapes(cv::Mat& img, int count, double smin, double smax, double vlo, double vhi, Rng& rng,
               const cv::Mat* fill_noise = nullptr) {
  const int n = img.cols;
  cv::Mat mask;  // for shapes filled with noise; cleared where used
  if (fill_noise) mask = cv::Mat(n, n, CV_8U, cv::Scalar(0));
  for (int i = 0; i < count; ++i) {
    const double size = logUniform(rng, smin, smax);
    const cv::Point2f c(static_cast<float>(rng.uniform(0, n)), static_cast<float>(rng.uniform(0, n)));
    const double value = rng.uniform(vlo, vhi);
    const int kind = rng.integer(0, 9);
    const bool textured = fill_noise != nullptr && rng.chance(0.3);
    cv::Mat& target = textured ? mask : img;
    const cv::Scalar col = textured ? cv::Scalar(255) : cv::Scalar(value);
    if (kind <= 3) {  // rectangle, axis-aligned or rotated
      const float angle = rng.chance(0.6) ? 0.f : static_cast<float>(rng.uniform(0, 180));
      const cv::RotatedRect rr(c, cv::Size2f(static_cast<float>(size), static_cast<float>(size * rng.uniform(0.2, 1.0))), angle);
      cv::Point2f pts[4];
      rr.points(pts);
      drawWrapped(target, [&](cv::Mat& m, cv::Point off) {
        std::vector<cv::Point> p;
        for (const auto& q : pts) p.emplace_back(cvRound(q.x) + off.x, cvRound(q.y) + off.y);
        cv::fillConvexPoly(m, p, col, cv::LINE_8);
      });
    } else if (kind <= 5) {  // blob (disc or ellipse)
      const cv::Size axes(std::max(1, cvRound(size / 2)), std::max(1, cvRound(size / 2 * rng.uniform(0.4, 1.0))));
      const double angle = rng.uniform(0, 180);
      drawWrapped(target, [&](cv::Mat& m, cv::Point off) {
        cv::ellipse(m, cv::Point(cvRound(c.x), cvRound(c.y)) + off, axes, angle, 0, 360, col, cv::FILLED, cv::LINE_8);
      });
    } else if (kind <= 7) {  // triangle / quadrilateral
      const int k = rng.integer(3, 4);
      std::vector<cv::Point> p;
      for (int j = 0; j < k; ++j) {
        const double a = 2 * M_PI * (j + rng.uniform(0, 0.7)) / k;
        const double r = size * 0.5 * rng.uniform(0.5, 1.0);
        p.emplace_back(cvRound(c.x + r * std::cos(a)), cvRound(c.y + r * std::sin(a)));
      }
      drawWrapped(target, [&](cv::Mat& m, cv::Point off) {
        std::vector<cv::Point> q = p;
        for (auto& e : q) e += off;
        cv::fillPoly(m, std::vector<std::vector<cv::Point>>{q}, col, cv::LINE_8);
      });
    } else {  // stroke
      const double a = rng.uniform(0, M_PI);
      const cv::Point d(cvRound(std::cos(a) * size), cvRound(std::sin(a) * size));
      const int thick = rng.integer(1, 4);
      drawWrapped(target, [&](cv::Mat& m, cv::Point off) {
        const cv::Point p0(cvRound(c.x) + off.x, cvRound(c.y) + off.y);
        cv::line(m, p0, p0 + d, col, thick, cv::LINE_8);
      });
    }
    if (textured) {
      const float base = static_cast<float>(value), amp = static_cast<float>(rng.uniform(0.05, 0.2));
      // The shape lies within `size` (+ stroke width) of its centre: visit only the wrapped
      // copies of that square.
      const int r = static_cast<int>(size) + 8;
      const cv::Rect around(cvRound(c.x) - r, cvRound(c.y) - r, 2 * r + 1, 2 * r + 1);
      for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx) {
          const cv::Rect box = (around + cv::Point(dx * n, dy * n)) & cv::Rect(0, 0, n, n);
          for (int y = box.y; y < box.y + box.height; ++y) {
            uint8_t* mk = mask.ptr<uint8_t>(y);
            const float* nz = fill_noise->ptr<float>(y);
            float* out = img.ptr<float>(y);
            for (int x = box.x; x < box.x + box.width; ++x)
              if (mk[x]) {
                out[x] = base + amp * nz[x];
                mk[x] = 0;
              }
          }
        }
    }
  }
}

/// Rows of short dark bars, like lines of text.
void addTextBlock(cv::Mat& img, cv::Rect area, Rng& rng, double ink) {
  const int line_h = std::max(3, area.height / rng.integer(6, 14));
  for (int y = area.y + line_h / 2; y + line_h / 2 < area.y + area.height; y += line_h) {
    int x = area.x + rng.integer(0, std::max(1, line_h));
    while (x < area.x + area.width - 2) {
      const int w = rng.integer(std::max(2, line_h / 2), std::max(3, line_h * 3));
      const int xe = std::min(x + w, area.x + area.width);
      cv::rectangle(img, cv::Rect(x, y - line_h / 4, std::max(1, xe - x), std::max(1, line_h / 2)),
                    cv::Scalar(ink), cv::FILLED);
      x = xe + std::max(2, line_h / 2);
    }
  }
}

void clamp01(cv::Mat& img) { cv::min(cv::max(img, 0.03), 0.97, img); }

cv::Mat makeClutter(int n, Rng& rng) {
  cv::Mat noise = fractalNoise(n, n / 4, 0.9, rng);
  cv::Mat fine = fractalNoise(n, 16, 0.5, rng);
  cv::Mat img = 0.5 + 0.13 * noise;
  addShapes(img, n * n / 2500, 4, n / 6.0, 0.08, 0.92, rng, &fine);
  // Weakly textured patches (painted surfaces).
  for (int i = 0; i < 4; ++i) {
    const int w = rng.integer(n / 10, n / 4), h = rng.integer(n / 10, n / 4);
    const int x = rng.integer(0, n - w), y = rng.integer(0, n - h);
    cv::Mat roi = img(cv::Rect(x, y, w, h));
    roi = rng.uniform(0.3, 0.8) + 0.01 * fine(cv::Rect(x, y, w, h));
  }
  addShapes(img, n * n / 4000, 2, 16, 0.05, 0.95, rng);
  clamp01(img);
  return img;
}

cv::Mat makeWall(int n, Rng& rng) {
  cv::Mat img = rng.uniform(0.5, 0.72) + 0.035 * fractalNoise(n, n / 2, 1.0, rng) +
                0.012 * fractalNoise(n, 8, 0.3, rng);
  cv::Mat fine = fractalNoise(n, 32, 0.6, rng);
  // Stains and patches with soft, low-contrast edges.
  cv::Mat stains(n, n, CV_32F, cv::Scalar(0));
  addShapes(stains, 25, n / 40.0, n / 8.0, -0.06, 0.06, rng);
  cv::GaussianBlur(stains, stains, cv::Size(0, 0), 3.0, 3.0, cv::BORDER_REFLECT);
  img += stains;
  // Framed pictures, notices, switches: sharp structure at a few places.
  const int frames = rng.integer(5, 9);
  const cv::Mat picture_noise = fractalNoise(n, n / 8, 0.8, rng);
  for (int i = 0; i < frames; ++i) {
    const int w = rng.integer(n / 14, n / 5), h = rng.integer(n / 14, n / 5);
    const int x = rng.integer(2, n - w - 2), y = rng.integer(2, n - h - 2);
    const double frame_v = rng.chance(0.5) ? rng.uniform(0.05, 0.25) : rng.uniform(0.75, 0.95);
    cv::rectangle(img, cv::Rect(x, y, w, h), cv::Scalar(frame_v), cv::FILLED);
    const int b = std::max(2, std::min(w, h) / 12);
    cv::Rect inner(x + b, y + b, w - 2 * b, h - 2 * b);
    cv::Mat sub = img(inner);
    if (rng.chance(0.5)) {
      sub = rng.uniform(0.8, 0.95);
      addTextBlock(img, cv::Rect(inner.x + b, inner.y + b, inner.width - 2 * b, inner.height - 2 * b), rng, rng.uniform(0.05, 0.3));
    } else {
      cv::Mat content = rng.uniform(0.3, 0.7) + 0.18 * picture_noise(inner);
      content.copyTo(sub);
      addShapes(sub, 10 + inner.area() / 2000, 3, std::max(4.0, inner.width / 2.5), 0.05, 0.95, rng, nullptr);
    }
  }
  for (int i = 0; i < 30; ++i) {  // switches, sockets, small marks
    const int s = rng.integer(6, 18);
    const int x = rng.integer(0, n - s), y = rng.integer(0, n - s);
    cv::rectangle(img, cv::Rect(x, y, s, s + rng.integer(0, s)), cv::Scalar(rng.uniform(0.1, 0.95)), cv::FILLED);
  }
  // A few long edges (shelves, cables, mouldings).
  for (int i = 0; i < 3; ++i) {
    const int y = rng.integer(0, n - 1);
    const int th = rng.integer(1, 6);
    const double v = rng.uniform(0.15, 0.9);
    drawWrapped(img, [&](cv::Mat& m, cv::Point off) {
      cv::line(m, cv::Point(off.x, y + off.y), cv::Point(n + off.x, y + off.y), cv::Scalar(v), th);
    });
  }
  img += 0.02 * fine;
  clamp01(img);
  return img;
}

cv::Mat makeFloor(int n, Rng& rng) {
  cv::Mat noise = fractalNoise(n, n / 2, 0.9, rng);
  cv::Mat fine = fractalNoise(n, 16, 0.4, rng);
  cv::Mat img(n, n, CV_32F);
  const int tiles = 1 << rng.integer(2, 3);  // 4 or 8 tiles per texture side
  const int t = n / tiles;
  const double grout = rng.uniform(0.1, 0.25);
  const double base = rng.uniform(0.3, 0.55);
  std::vector<double> tile_v(static_cast<size_t>(tiles * tiles));
  for (double& v : tile_v) v = base + rng.uniform(-0.12, 0.12);
  const int gw = std::max(2, t / 40);
  for (int y = 0; y < n; ++y) {
    float* out = img.ptr<float>(y);
    const float* nz = noise.ptr<float>(y);
    const float* fn = fine.ptr<float>(y);
    for (int x = 0; x < n; ++x) {
      const bool g = (x % t) < gw || (y % t) < gw;
      const double v = g ? grout : tile_v[static_cast<size_t>((y / t) * tiles + x / t)];
      out[x] = static_cast<float>(v + 0.07 * nz[x] + 0.05 * fn[x]);
    }
  }
  addShapes(img, 40, 3, n / 12.0, 0.05, 0.7, rng, &fine);  // dirt, marks, small objects
  clamp01(img);
  return img;
}

cv::Mat makeWood(int n, Rng& rng) {
  cv::Mat grain = fractalNoise(n, n / 8, 0.7, rng, 8);
  cv::Mat fine = fractalNoise(n, 8, 0.5, rng);
  cv::Mat img(n, n, CV_32F);
  const int planks = 1 << rng.integer(3, 4);
  const int ph = n / planks;
  std::vector<double> pv(static_cast<size_t>(planks));
  std::vector<int> seam(static_cast<size_t>(planks));
  for (int i = 0; i < planks; ++i) {
    pv[static_cast<size_t>(i)] = rng.uniform(0.3, 0.6);
    seam[static_cast<size_t>(i)] = rng.integer(0, n - 1);
  }
  for (int y = 0; y < n; ++y) {
    const int p = y / ph;
    float* out = img.ptr<float>(y);
    const float* gr = grain.ptr<float>(y);
    const float* fn = fine.ptr<float>(y);
    for (int x = 0; x < n; ++x) {
      const bool edge = (y % ph) < 2 || std::abs(x - seam[static_cast<size_t>(p)]) < 2;
      out[x] = static_cast<float>(edge ? 0.12 : pv[static_cast<size_t>(p)] + 0.1 * gr[x] + 0.03 * fn[x]);
    }
  }
  addShapes(img, 40, 3, n / 20.0, 0.1, 0.5, rng);  // knots, scratches
  clamp01(img);
  return img;
}

cv::Mat makeCeiling(int n, Rng& rng) {
  cv::Mat img = rng.uniform(0.7, 0.85) + 0.015 * fractalNoise(n, n / 2, 1.0, rng) +
                0.01 * fractalNoise(n, 8, 0.3, rng);
  const int panels = 1 << rng.integer(2, 3);
  const int p = n / panels;
  const double line_v = rng.uniform(0.45, 0.6);
  for (int i = 0; i < panels; ++i) {
    cv::rectangle(img, cv::Rect(i * p, 0, 2, n), cv::Scalar(line_v), cv::FILLED);
    cv::rectangle(img, cv::Rect(0, i * p, n, 2), cv::Scalar(line_v), cv::FILLED);
  }
  for (int i = 0; i < 10; ++i) {  // vents, sprinklers, detectors
    const int r = rng.integer(3, 10);
    cv::circle(img, cv::Point(rng.integer(r, n - r), rng.integer(r, n - r)), r, cv::Scalar(rng.uniform(0.2, 0.5)), cv::FILLED);
  }
  clamp01(img);
  return img;
}

cv::Mat makePoster(int n, Rng& rng) {
  cv::Mat fine = fractalNoise(n, 16, 0.5, rng);
  cv::Mat img = rng.uniform(0.2, 0.8) + 0.2 * fractalNoise(n, n / 2, 0.9, rng);
  addShapes(img, 60, n / 40.0, n / 3.0, 0.03, 0.97, rng, &fine);
  const int bw = n / 10;
  addTextBlock(img, cv::Rect(bw, n - 3 * bw, n - 2 * bw, 2 * bw), rng, rng.uniform(0.02, 0.2));
  clamp01(img);
  return img;
}

/// A building front: plaster with weak large-scale noise and dirt streaks, a regular grid of
/// windows (frames, glass with reflections, blinds drawn to different heights, sills) and
/// optional cornices between the floors. The grid divides the texture, so it tiles.
cv::Mat makeFacade(int n, Rng& rng) {
  const double base = rng.uniform(0.42, 0.78);
  cv::Mat img = base + 0.04 * fractalNoise(n, n / 2, 1.0, rng) + 0.015 * fractalNoise(n, 8, 0.4, rng);
  // Vertical dirt streaks (stretched noise, blurred).
  const cv::Mat streak = fractalNoise(n, n / 16, 0.8, rng, 8).t();
  img += 0.02 * streak;
  const int cols = rng.chance(0.25) ? 16 : 8, floors = 8;
  const int px = n / cols, py = n / floors;
  const double ww = rng.uniform(cols == 16 ? 0.55 : 0.36, cols == 16 ? 0.7 : 0.5);
  const double wh = rng.uniform(0.42, 0.56);
  const int w = std::max(3, cvRound(px * ww)), h = std::max(3, cvRound(py * wh));
  const int fb = std::max(1, px / 28);  // frame
  const double frame_v = rng.chance(0.6) ? rng.uniform(0.8, 0.95) : rng.uniform(0.12, 0.3);
  const bool mullion = rng.chance(0.5), cornice = rng.chance(0.6);
  const double cornice_v = std::clamp(base + (rng.chance(0.5) ? 0.15 : -0.15), 0.1, 0.95);
  const cv::Mat glass_noise = fractalNoise(n, n / 16, 0.7, rng);
  const double glass_v = rng.uniform(0.1, 0.28);
  if (cornice) {
    const int ch = std::max(2, py / 24);
    for (int f = 0; f < floors; ++f) {
      const int y = f * py + py - ch;
      cv::rectangle(img, cv::Rect(0, y, n, ch), cv::Scalar(cornice_v), cv::FILLED);
      cv::rectangle(img, cv::Rect(0, y + ch - 1, n, 1), cv::Scalar(cornice_v * 0.6), cv::FILLED);
    }
  }
  for (int f = 0; f < floors; ++f)
    for (int c = 0; c < cols; ++c) {
      const int x0 = c * px + (px - w) / 2, y0 = f * py + (py - h) / 2;
      const cv::Rect win(x0, y0, w, h);
      cv::rectangle(img, win, cv::Scalar(frame_v), cv::FILLED);
      const cv::Rect pane(x0 + fb, y0 + fb, w - 2 * fb, h - 2 * fb);
      cv::Mat g = img(pane);
      // Glass: dark, with a reflection gradient and noise; each window a little different.
      const double gv = glass_v + rng.uniform(-0.06, 0.08);
      for (int y = 0; y < pane.height; ++y) {
        float* row = g.ptr<float>(y);
        const float* nz = glass_noise.ptr<float>(pane.y + y);
        for (int x = 0; x < pane.width; ++x)
          row[x] = static_cast<float>(gv + 0.08 * (x + y) / (pane.width + pane.height) + 0.05 * nz[pane.x + x]);
      }
      // Blinds or curtains drawn from the top to a random height.
      if (rng.chance(0.55)) {
        const int bh = std::max(1, cvRound(pane.height * rng.uniform(0.1, 0.9)));
        const double bv = rng.uniform(0.45, 0.9);
        cv::rectangle(img, cv::Rect(pane.x, pane.y, pane.width, bh), cv::Scalar(bv), cv::FILLED);
        for (int y = pane.y + 2; y < pane.y + bh; y += 3)
          cv::line(img, cv::Point(pane.x, y), cv::Point(pane.x + pane.width - 1, y), cv::Scalar(bv * 0.85), 1);
      }
      if (mullion) {
        const int mx = pane.x + pane.width / 2;
        cv::rectangle(img, cv::Rect(mx - fb / 2, pane.y, std::max(1, fb), pane.height), cv::Scalar(frame_v), cv::FILLED);
        const int my = pane.y + pane.height / 3;
        cv::rectangle(img, cv::Rect(pane.x, my, pane.width, std::max(1, fb)), cv::Scalar(frame_v), cv::FILLED);
      }
      // Sill.
      const int sh = std::max(2, py / 40);
      cv::rectangle(img, cv::Rect(x0 - fb, y0 + h, w + 2 * fb, sh), cv::Scalar(std::min(0.95, frame_v + 0.05)), cv::FILLED);
      cv::rectangle(img, cv::Rect(x0 - fb, y0 + h + sh, w + 2 * fb, 1), cv::Scalar(0.15), cv::FILLED);
    }
  clamp01(img);
  return img;
}

/// Asphalt: fine grain, large-scale variation, repaired patches, cracks, stains and a few
/// manhole covers.
cv::Mat makeRoad(int n, Rng& rng) {
  const double base = rng.uniform(0.26, 0.36);
  cv::Mat img = base + 0.04 * fractalNoise(n, n / 2, 1.0, rng) + 0.03 * fractalNoise(n, 4, 0.2, rng);
  const cv::Mat fine = fractalNoise(n, 4, 0.3, rng);
  for (int i = 0; i < 6; ++i) {  // patches
    const int w = rng.integer(n / 16, n / 4), h = rng.integer(n / 16, n / 5);
    const int x = rng.integer(0, n - w), y = rng.integer(0, n - h);
    const double v = base + rng.uniform(-0.08, 0.06);
    cv::Mat roi = img(cv::Rect(x, y, w, h));
    cv::Mat patch = v + 0.05 * fine(cv::Rect(x, y, w, h));
    patch.copyTo(roi);
  }
  cv::Mat stains(n, n, CV_32F, cv::Scalar(0));
  addShapes(stains, 30, n / 60.0, n / 10.0, -0.07, 0.02, rng);
  cv::GaussianBlur(stains, stains, cv::Size(0, 0), 4.0, 4.0, cv::BORDER_REFLECT);
  img += stains;
  for (int i = 0; i < 25; ++i) {  // cracks: random walks
    cv::Point2d p(rng.uniform(0, n), rng.uniform(0, n));
    double a = rng.uniform(0, 2 * M_PI);
    const int steps = rng.integer(5, 30);
    const double v = base * rng.uniform(0.3, 0.6);
    for (int k = 0; k < steps; ++k) {
      a += rng.uniform(-0.6, 0.6);
      const cv::Point2d q = p + cv::Point2d(std::cos(a), std::sin(a)) * rng.uniform(3, 12);
      drawWrapped(img, [&](cv::Mat& m, cv::Point off) {
        cv::line(m, cv::Point(cvRound(p.x), cvRound(p.y)) + off, cv::Point(cvRound(q.x), cvRound(q.y)) + off, cv::Scalar(v), 1);
      });
      p = q;
    }
  }
  for (int i = 0; i < 2; ++i) {  // manhole covers
    const int r = std::max(4, n / 40);
    const cv::Point c(rng.integer(r, n - r), rng.integer(r, n - r));
    cv::circle(img, c, r, cv::Scalar(0.18), cv::FILLED);
    cv::circle(img, c, r, cv::Scalar(0.4), 1);
    for (int k = -r + 2; k < r - 1; k += 3) cv::line(img, c + cv::Point(k, -r / 2), c + cv::Point(k, r / 2), cv::Scalar(0.3), 1);
  }
  clamp01(img);
  return img;
}

}  // namespace

Texture Texture::fromImage(const cv::Mat& image, int size) {
  if (!isPowerOfTwo(size)) throw InputError("synth texture: size must be a power of two");
  if (image.empty()) throw InputError("synth texture: empty image");
  cv::Mat f;
  if (image.depth() == CV_8U) image.convertTo(f, CV_32F, 1.0 / 255.0);
  else image.convertTo(f, CV_32F);
  if (f.channels() != 1) cv::cvtColor(f, f, cv::COLOR_BGR2GRAY);
  if (f.cols != size || f.rows != size) cv::resize(f, f, cv::Size(size, size), 0, 0, cv::INTER_AREA);
  Texture t;
  t.levels_.push_back(f);
  while (t.levels_.back().cols > 1) {
    const cv::Mat& prev = t.levels_.back();
    const int h = prev.cols / 2;
    cv::Mat next(h, h, CV_32F);
    for (int y = 0; y < h; ++y) {
      const float* a = prev.ptr<float>(2 * y);
      const float* b = prev.ptr<float>(2 * y + 1);
      float* o = next.ptr<float>(y);
      for (int x = 0; x < h; ++x) o[x] = 0.25f * (a[2 * x] + a[2 * x + 1] + b[2 * x] + b[2 * x + 1]);
    }
    t.levels_.push_back(next);
  }
  t.buildPadded();
  return t;
}

void Texture::buildPadded() {
  padded_.clear();
  for (const cv::Mat& m : levels_) {
    const int n = m.cols;
    const size_t stride = static_cast<size_t>(n) + 1;
    std::vector<float> b(stride * (n + 1));
    for (int y = 0; y <= n; ++y)
      for (int x = 0; x <= n; ++x) b[static_cast<size_t>(y) * stride + x] = m.at<float>(y % n, x % n);
    padded_.push_back(std::move(b));
  }
  relink();
}

void Texture::relink() {
  info_.clear();
  for (size_t i = 0; i < levels_.size() && i < padded_.size(); ++i) {
    const int n = levels_[i].cols;
    Level L;
    L.mask = static_cast<unsigned>(n - 1);
    L.stride = static_cast<size_t>(n) + 1;
    L.scale = 1.0f / static_cast<float>(1u << i);
    L.data = padded_[i].data();
    info_.push_back(L);
  }
}

Texture makeProceduralTexture(TextureStyle style, uint64_t seed, int size) {
  if (!isPowerOfTwo(size) || size < 64) throw InputError("synth texture: size must be a power of two >= 64");
  Rng rng(Rng::mix(seed, static_cast<uint64_t>(style) + 101));
  cv::Mat img;
  switch (style) {
    case TextureStyle::Clutter: img = makeClutter(size, rng); break;
    case TextureStyle::Wall: img = makeWall(size, rng); break;
    case TextureStyle::Floor: img = makeFloor(size, rng); break;
    case TextureStyle::Ceiling: img = makeCeiling(size, rng); break;
    case TextureStyle::Wood: img = makeWood(size, rng); break;
    case TextureStyle::Poster: img = makePoster(size, rng); break;
    case TextureStyle::Facade: img = makeFacade(size, rng); break;
    case TextureStyle::Road: img = makeRoad(size, rng); break;
  }
  return Texture::fromImage(img, size);
}

}  // namespace dsmloop::synth
