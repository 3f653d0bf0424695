// Photometric BA: the per-observation Jacobians against numeric differentiation, and a small
// bundle adjustment on rendered keyframes with perturbed depths and pose.
#include "dsmloop/mapping/photometric_ba.h"
#include "dsmloop/mapping/photometric_ba_ceres.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <random>

#include "../frontend/odometry_fixture.h"

using namespace dsmloop;

namespace {
constexpr double kDeg = M_PI / 180.0;

// Smooth image (wavelengths of 150-300 px): its central-difference gradients, interpolated, agree
// with the slope of the bilinear lookup to ~1 %, so analytic and numeric Jacobians can be compared.
cv::Mat smoothImage(int w, int h, double phase) {
  cv::Mat img(h, w, CV_32F);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x)
      img.at<float>(y, x) = static_cast<float>(120 + 50 * std::sin(0.03 * x + phase) * std::cos(0.022 * y - phase) +
                                               30 * std::sin(0.017 * (x + y) + 2 * phase) + 0.05 * x);
  return img;
}

PinholeCamera testCamera() {
  PinholeCamera c;
  c.width = 640;
  c.height = 480;
  c.fx = 500;
  c.fy = 510;
  c.cx = 319.5;
  c.cy = 241.0;
  return c;
}

struct JacobianSetup {
  PinholeCamera cam = testCamera();
  Keyframe host, target;
  std::vector<MapPoint> points;
};

JacobianSetup jacobianSetup() {
  JacobianSetup s;
  s.host.pyramid = ImagePyramid(smoothImage(640, 480, 0.0), 1);
  s.target.pyramid = ImagePyramid(smoothImage(640, 480, 0.7), 1);
  s.host.T_world_cam = odo_test::motion(0.3, -0.2, 0.1, 0.05, -0.1, 0.02);
  s.target.T_world_cam = s.host.T_world_cam * odo_test::motion(0.12, -0.04, 0.06, 2 * kDeg, -3 * kDeg, 1.5 * kDeg);
  s.host.light = {0.08, 4.0};
  s.target.light = {-0.05, -6.0};
  s.host.exposure = 1.0;
  s.target.exposure = 1.3;
  std::mt19937 rng(5);
  std::uniform_real_distribution<float> U(80.f, 560.f), V(70.f, 410.f), D(0.2f, 1.0f), I(40.f, 200.f);
  for (int i = 0; i < 12; ++i) {
    MapPoint p;
    p.u = U(rng);
    p.v = V(rng);
    p.idepth = D(rng);
    for (auto& v : p.intensity) v = I(rng);
    s.points.push_back(p);
  }
  return s;
}

// Projection of the point centre into the target (pinhole, as the BA).
Vec2 centreUV(const JacobianSetup& s, const MapPoint& p) {
  const SE3 T_th = s.target.T_world_cam.inverse() * s.host.T_world_cam;
  return s.cam.project(T_th * (s.cam.unproject(Vec2(p.u, p.v)) / static_cast<double>(p.idepth)));
}

// Central numeric derivative, along one parameter, of all pattern residuals (`dr`) and of the
// projected centre (`duv`).
struct Numeric {
  Eigen::Matrix<double, kPatternSize, 1> dr;
  Vec2 duv;
};
template <class Apply>
Numeric numeric(const JacobianSetup& s, const MapPoint& p, const BundleAdjustmentOptions& o, double eps, Apply apply) {
  JacobianSetup a = s, b = s;  // copies of the keyframes
  MapPoint pa = p, pb = p;
  apply(a, pa, eps);
  apply(b, pb, -eps);
  const ObservationJacobian ja = observationJacobian(pa, a.host, a.target, s.cam, o);
  const ObservationJacobian jb = observationJacobian(pb, b.host, b.target, s.cam, o);
  EXPECT_TRUE(ja.valid && jb.valid);
  // The actual step (idepth is a float).
  const double step = pa.idepth != pb.idepth ? static_cast<double>(pa.idepth) - pb.idepth : 2 * eps;
  Numeric n;
  for (int k = 0; k < kPatternSize; ++k) n.dr[k] = (ja.residuals[k] - jb.residuals[k]) / step;
  n.duv = (centreUV(a, pa) - centreUV(b, pb)) / step;
  return n;
}

void perturbPose(Keyframe& kf, int dof, double eps) {
  Vec6 xi = Vec6::Zero();
  xi[dof] = eps;
  kf.T_world_cam = (SE3::exp(xi) * kf.T_world_cam.inverse()).inverse();  // T_cw <- exp(delta) T_cw
}
}  // namespace

TEST(PhotometricBA, ObservationResidualsMatchTheBAsOwnSums) {
  const JacobianSetup s = jacobianSetup();
  const BundleAdjustmentOptions o;
  for (const MapPoint& p : s.points) {
    const ObservationJacobian j = observationJacobian(p, s.host, s.target, s.cam, o);
    ASSERT_TRUE(j.valid);
    double sq = 0;
    for (double r : j.residuals) sq += r * r;
    EXPECT_NEAR(sq, j.sum_sq, 1e-6 * std::max(1.0, sq));
    EXPECT_GT(j.energy, 0.0);
  }
  // A point that projects outside the target is not valid.
  MapPoint far = s.points[0];
  far.u = 2.f;
  far.v = 2.f;
  Keyframe t2 = s.target;
  t2.T_world_cam = s.host.T_world_cam * odo_test::motion(0, 0, 0, 0, 0.5, 0);
  EXPECT_FALSE(observationJacobian(far, s.host, t2, s.cam, o).valid);
}

// Every pattern row k of the 17 columns (host 6 + 2, target 6 + 2, idepth), two ways:
//  (1) geometry, exactly: J(k, c) == gradient_k . d(u, v)_centre / d param_c, with the centre's
//      projection differentiated numerically (tolerance 1e-3 relative): the BA's formula, DSO's
//      "gradient at the pattern pixel through the centre's projection Jacobian";
//  (2) end to end: J(k, c) against the numeric derivative of residual k, the pattern moving rigidly
//      with the centre exactly as the BA samples it (so every row, not only the centre's). The image
//      is smooth but the interpolated central-difference gradient still differs from the slope of the
//      bilinear lookup by ~1-2 % of |gradient|: tolerance 4 % of |gradient_k| * |d(u, v) / d param|,
//      plus 1e-3 relative (the affine columns have no image term and must match to that).
TEST(PhotometricBA, JacobiansMatchNumericDifferentiation) {
  const JacobianSetup s = jacobianSetup();
  const BundleAdjustmentOptions o;
  const PyramidLevel& L = s.target.pyramid.level(0);
  double worst_geo = 0, worst_num = 0;
  int checked = 0;
  for (const MapPoint& p : s.points) {
    const ObservationJacobian j = observationJacobian(p, s.host, s.target, s.cam, o);
    ASSERT_TRUE(j.valid);
    const Vec2 uv = centreUV(s, p);
    std::vector<std::pair<Numeric, Eigen::Matrix<double, kPatternSize, 1>>> cols;  // (numeric, analytic)
    std::vector<std::string> names;
    for (int frame = 0; frame < 2; ++frame) {
      const auto& J = frame == 0 ? j.J_host : j.J_target;
      const char* fname = frame == 0 ? "host" : "target";
      for (int c = 0; c < 8; ++c) {
        // Steps giving ~0.1-0.5 px of image motion for the pose (linear range, above the texel grid).
        const double eps = c < 3 ? 5e-4 / std::max(0.2f, p.idepth) : c < 6 ? 6e-4 : c == 6 ? 1e-4 : 1e-2;
        cols.push_back({numeric(s, p, o, eps, [c, frame](JacobianSetup& x, MapPoint&, double e) {
                          Keyframe& kf = frame == 0 ? x.host : x.target;
                          if (c < 6) perturbPose(kf, c, e);
                          else if (c == 6) kf.light.a += e;
                          else kf.light.b += e;
                        }),
                        J.col(c)});
        names.push_back(std::string(fname) + " col " + std::to_string(c));
      }
    }
    cols.push_back({numeric(s, p, o, 2e-3 * p.idepth, [](JacobianSetup&, MapPoint& q, double e) { q.idepth += static_cast<float>(e); }),
                    j.J_idepth});
    names.push_back("idepth");
    for (size_t c = 0; c < cols.size(); ++c) {
      const Numeric& n = cols[c].first;
      for (int k = 0; k < kPatternSize; ++k) {
        const Eigen::Vector3f d = interpolateDI(L.data(), static_cast<float>(uv.x()) + kPattern[k][0],
                                                static_cast<float>(uv.y()) + kPattern[k][1], L.width);
        const Vec2 g(d[1], d[2]);
        const double an = cols[c].second[k];
        const double scale = g.norm() * n.duv.norm();
        const bool geometric = (c % 8) < 6 || c == 16;
        if (geometric) {
          const double e = std::abs(an - g.dot(n.duv));
          worst_geo = std::max(worst_geo, e / scale);
          EXPECT_LE(e, 1e-3 * scale + 1e-9) << names[c] << " row " << k << ": analytic " << an << " vs gradient . duv " << g.dot(n.duv);
        } else {
          EXPECT_LT(n.duv.norm(), 1e-9) << names[c];
        }
        const double e = std::abs(an - n.dr[k]);
        worst_num = std::max(worst_num, e / (scale + std::abs(an) + 1e-9));
        EXPECT_LE(e, 0.04 * scale + 1e-3 * std::abs(an) + 1e-6) << names[c] << " row " << k << ": analytic " << an << " vs numeric " << n.dr[k];
        ++checked;
      }
    }
  }
  EXPECT_EQ(checked, 12 * 17 * kPatternSize);
  std::printf("Jacobians: worst geometric error %.2e, worst numeric error %.3f (of |gradient| |duv|)\n", worst_geo, worst_num);
}

// The focal column (c = log of a common scale of fx and fy; the host ray and the projection
// both change): against the numeric derivative of the centre's projection (the BA's geometric
// form, 1e-3) and of every pattern residual (the tolerance of the test above).
TEST(PhotometricBA, FocalJacobianMatchesNumericDifferentiation) {
  const JacobianSetup s = jacobianSetup();
  const BundleAdjustmentOptions o;
  const PyramidLevel& L = s.target.pyramid.level(0);
  const auto scaled = [&](double c) { return s.cam.withFocalScale(std::exp(c)); };
  const double eps = 2e-4;
  int checked = 0;
  for (const MapPoint& p : s.points) {
    const ObservationJacobian j = observationJacobian(p, s.host, s.target, s.cam, o);
    const ObservationJacobian ja = observationJacobian(p, s.host, s.target, scaled(eps), o);
    const ObservationJacobian jb = observationJacobian(p, s.host, s.target, scaled(-eps), o);
    ASSERT_TRUE(j.valid && ja.valid && jb.valid);
    const SE3 T_th = s.target.T_world_cam.inverse() * s.host.T_world_cam;
    const auto uvAt = [&](double c) {
      const PinholeCamera k = scaled(c);
      return k.project(T_th * (k.unproject(Vec2(p.u, p.v)) / static_cast<double>(p.idepth)));
    };
    const Vec2 duv = (uvAt(eps) - uvAt(-eps)) / (2 * eps);
    const Vec2 uv = uvAt(0);
    EXPECT_GT(duv.norm(), 1.0);  // the focal length moves the projection here
    for (int k = 0; k < kPatternSize; ++k) {
      const Eigen::Vector3f d = interpolateDI(L.data(), static_cast<float>(uv.x()) + kPattern[k][0],
                                              static_cast<float>(uv.y()) + kPattern[k][1], L.width);
      const Vec2 g(d[1], d[2]);
      const double scale = g.norm() * duv.norm();
      EXPECT_LE(std::abs(j.J_focal[k] - g.dot(duv)), 1e-3 * scale + 1e-9) << "row " << k;
      const double num = (ja.residuals[k] - jb.residuals[k]) / (2 * eps);
      EXPECT_LE(std::abs(j.J_focal[k] - num), 0.04 * scale + 1e-6) << "row " << k << ": analytic " << j.J_focal[k] << " numeric " << num;
      ++checked;
    }
  }
  EXPECT_EQ(checked, 12 * kPatternSize);
}

TEST(PhotometricBA, AffineJacobiansAreExact) {
  // r = I_t - b_t - alpha (I_h - b_h), alpha = exp(a_t - a_h) e_t / e_h.
  const JacobianSetup s = jacobianSetup();
  const MapPoint& p = s.points[3];
  const ObservationJacobian j = observationJacobian(p, s.host, s.target, s.cam, BundleAdjustmentOptions{});
  const double alpha = std::exp(s.target.light.a - s.host.light.a) * s.target.exposure / s.host.exposure;
  for (int k = 0; k < kPatternSize; ++k) {
    const double ih = p.intensity[static_cast<size_t>(k)] - s.host.light.b;
    EXPECT_NEAR(j.J_target(k, 6), -alpha * ih, 1e-9);
    EXPECT_NEAR(j.J_target(k, 7), -1.0, 1e-12);
    EXPECT_NEAR(j.J_host(k, 6), alpha * ih, 1e-9);
    EXPECT_NEAR(j.J_host(k, 7), alpha, 1e-12);
  }
}

// ---------------------------------------------------------------------------------------------
namespace {
struct BASetup {
  std::vector<std::unique_ptr<Keyframe>> kfs;
  std::vector<SE3> truth;
  std::vector<std::vector<float>> true_idepth;  // per keyframe, per point
};

// The pixel of largest gradient per cell x cell block, if above min_grad (the mapping module does not
// link the frontend's selector).
std::vector<Eigen::Vector2i> gridPoints(const PyramidLevel& L, int cell, int border, float min_grad) {
  std::vector<Eigen::Vector2i> out;
  for (int y0 = border; y0 + cell <= L.height - border; y0 += cell)
    for (int x0 = border; x0 + cell <= L.width - border; x0 += cell) {
      float best = min_grad * min_grad;
      Eigen::Vector2i bp(-1, -1);
      for (int y = y0; y < y0 + cell; ++y)
        for (int x = x0; x < x0 + cell; ++x)
          if (L.grad_sq[static_cast<size_t>(y) * L.width + x] > best) {
            best = L.grad_sq[static_cast<size_t>(y) * L.width + x];
            bp = Eigen::Vector2i(x, y);
          }
      if (bp.x() >= 0) out.push_back(bp);
    }
  return out;
}

// Three keyframes 4 cm apart sideways (and 2 cm forward for the last); 0 and 2 fixed at the truth
// (that fixes the gauge and the scale), 1 free with a perturbed pose. Points hosted by 0 and 1
// with the true inverse depth times (1 + N(0, depth_noise)).
// Points on a grid of the keyframe's level 0 at their true inverse depth times (1 + noise N(0, 1)),
// pattern intensities from the image; returns the true inverse depths.
template <class Depth>
std::vector<float> addGridPoints(Keyframe& kf, const Depth& depth, float noise, std::mt19937& rng) {
  std::normal_distribution<float> N(0.f, 1.f);
  std::vector<float> tid;
  const PyramidLevel& L = kf.pyramid.level(0);
  for (const auto& px : gridPoints(L, 16, 8, 12.f)) {
    const float id = odo_test::trueIdepth(depth, px.x(), px.y());
    if (id <= 0.f) continue;
    MapPoint p;
    p.u = static_cast<float>(px.x());
    p.v = static_cast<float>(px.y());
    p.idepth = id * std::max(0.5f, 1.f + noise * N(rng));
    for (int k = 0; k < kPatternSize; ++k) {
      p.intensity[static_cast<size_t>(k)] = interpolateDI(L.data(), p.u + kPattern[k][0], p.v + kPattern[k][1], L.width)[0];
      p.weight[static_cast<size_t>(k)] = 1.f;
    }
    p.grad_sq = L.grad_sq[static_cast<size_t>(px.y()) * L.width + px.x()];
    kf.points.push_back(p);
    tid.push_back(id);
  }
  return tid;
}

BASetup baSetup(double depth_noise, const SE3& pose_error, int levels = 2) {
  BASetup s;
  const PinholeCamera cam = odo_test::camera();
  const SE3 base = odo_test::basePose();
  s.truth = {base, base * odo_test::motion(0.04, 0, 0), base * odo_test::motion(0.08, -0.01, 0.02)};
  std::mt19937 rng(11);
  for (size_t i = 0; i < s.truth.size(); ++i) {
    auto kf = std::make_unique<Keyframe>();
    kf->id = static_cast<int>(i);
    const auto f = odo_test::synth().renderAt(s.truth[i]);
    kf->pyramid = ImagePyramid(f.image, levels);
    kf->T_world_cam = s.truth[i];
    kf->fixed = i != 1;
    s.true_idepth.push_back(i < 2 ? addGridPoints(*kf, f.depth, static_cast<float>(depth_noise), rng) : std::vector<float>());
    s.kfs.push_back(std::move(kf));
  }
  s.kfs[1]->T_world_cam = s.truth[1] * pose_error;
  (void)cam;
  return s;
}

double medianDepthError(const BASetup& s) {
  std::vector<double> e;
  for (size_t i = 0; i < s.kfs.size(); ++i)
    for (size_t j = 0; j < s.kfs[i]->points.size(); ++j) {
      const MapPoint& p = s.kfs[i]->points[j];
      if (p.outlier) continue;
      e.push_back(std::abs(p.idepth - s.true_idepth[i][j]) / s.true_idepth[i][j]);
    }
  std::sort(e.begin(), e.end());
  return e.empty() ? 1.0 : e[e.size() / 2];
}
}  // namespace

TEST(PhotometricBA, RefinesPoseAndDepthsOfRenderedKeyframes) {
  const SE3 pose_error = odo_test::motion(0.004, -0.003, 0.005, 0.1 * kDeg, -0.15 * kDeg, 0.1 * kDeg);
  BASetup s = baSetup(0.08, pose_error);
  ASSERT_GT(s.kfs[0]->points.size(), 300u);
  ASSERT_GT(s.kfs[1]->points.size(), 300u);
  const auto poseErr = [&](double* t, double* r) {
    const SE3 d = s.truth[1].inverse() * s.kfs[1]->T_world_cam;
    *t = d.translation().norm();
    *r = d.log().tail<3>().norm() / kDeg;
  };
  double t0, r0;
  poseErr(&t0, &r0);
  const double d0 = medianDepthError(s);
  BundleAdjustmentOptions o;
  o.iterations = 10;
  std::vector<Keyframe*> window;
  for (auto& k : s.kfs) window.push_back(k.get());
  const BundleAdjustmentReport rep = bundleAdjust(window, odo_test::camera(), o);
  double t1, r1;
  poseErr(&t1, &r1);
  const double d1 = medianDepthError(s);
  std::printf("BA: %d iterations, rms %.2f -> %.2f, %d residuals, %d points, %d outliers; pose %.2f mm %.3f deg -> %.2f mm %.3f deg; "
              "median depth error %.2f %% -> %.2f %%; a %.4f b %.3f\n",
              rep.iterations, rep.initial_rms, rep.final_rms, rep.residuals, rep.points, rep.outliers_removed, 1e3 * t0, r0,
              1e3 * t1, r1, 100 * d0, 100 * d1, s.kfs[1]->light.a, s.kfs[1]->light.b);
  // Tolerances: translation error down to < 40 % and < 2.5 mm (from 7 mm), rotation < 0.05 deg
  // (from 0.2), median inverse-depth error halved and < 3 % (from ~5.4 %), RMS residual down.
  EXPECT_LT(rep.final_rms, rep.initial_rms);
  EXPECT_LT(t1, 0.4 * t0);
  EXPECT_LT(t1, 2.5e-3);
  EXPECT_LT(r1, 0.05);
  EXPECT_LT(d1, 0.5 * d0);
  EXPECT_LT(d1, 0.03);
  EXPECT_LT(rep.outliers_removed, rep.points / 10);
  EXPECT_NEAR(s.kfs[1]->light.a, 0.0, 0.02);
  EXPECT_NEAR(s.kfs[1]->light.b, 0.0, 2.0);
  // The fixed keyframes keep their pose and light.
  EXPECT_LT((s.kfs[0]->T_world_cam.inverse() * s.truth[0]).log().norm(), 1e-12);
  EXPECT_LT((s.kfs[2]->T_world_cam.inverse() * s.truth[2]).log().norm(), 1e-12);
}

TEST(PhotometricBA, TDistributionRefinesPoseAndDepthsAsHuberDoes) {
  // robust tdist: a t fitted per target keyframe; the same bounds as the Huber test above, the
  // fitted t's are reported, and a tenth of the target's image painted over (an occluder) neither
  // stops the refinement nor throws away most points.
  for (const bool occluded : {false, true}) {
    const SE3 pose_error = odo_test::motion(0.004, -0.003, 0.005, 0.1 * kDeg, -0.15 * kDeg, 0.1 * kDeg);
    BASetup s = baSetup(0.08, pose_error);
    if (occluded) {
      cv::Mat img = odo_test::synth().renderAt(s.truth[2]).image.clone();
      img(cv::Rect(img.cols / 3, 0, img.cols / 10, img.rows)).setTo(cv::Scalar(250));
      s.kfs[2]->pyramid = ImagePyramid(img, s.kfs[2]->pyramid.levels());
    }
    BundleAdjustmentOptions o;
    o.iterations = 10;
    o.robust = "tdist";
    std::vector<Keyframe*> window;
    for (auto& k : s.kfs) window.push_back(k.get());
    const double d0 = medianDepthError(s);
    const BundleAdjustmentReport rep = bundleAdjust(window, odo_test::camera(), o);
    const SE3 d = s.truth[1].inverse() * s.kfs[1]->T_world_cam;
    const double d1 = medianDepthError(s);
    ASSERT_EQ(rep.tdist.size(), 3u);
    std::printf("BA tdist%s: rms %.2f -> %.2f, %d outliers of %d; pose %.2f mm %.3f deg; depth error %.2f %% -> %.2f %%; "
                "t: nu %.2f %.2f %.2f sigma %.2f %.2f %.2f\n",
                occluded ? " (occluded)" : "", rep.initial_rms, rep.final_rms, rep.outliers_removed, rep.points,
                1e3 * d.translation().norm(), d.log().tail<3>().norm() / kDeg, 100 * d0, 100 * d1, rep.tdist[0].nu,
                rep.tdist[1].nu, rep.tdist[2].nu, rep.tdist[0].sigma, rep.tdist[1].sigma, rep.tdist[2].sigma);
    for (const StudentT& t : rep.tdist) {
      EXPECT_GE(t.nu, 0.5);
      EXPECT_LE(t.nu, 200.0);
      EXPECT_GT(t.sigma, 0.0);
      EXPECT_LT(t.sigma, 30.0);
    }
    EXPECT_LT(d.translation().norm(), 2.5e-3);
    EXPECT_LT(d.log().tail<3>().norm() / kDeg, 0.05);
    EXPECT_LT(d1, 0.5 * d0);
    EXPECT_LT(d1, 0.03);
    EXPECT_LT(rep.outliers_removed, rep.points / (occluded ? 4 : 10));
  }
}


TEST(PhotometricBA, StaysAtTheTruth) {
  // True depths and poses: the BA must not walk away (only the residual interpolation bias).
  BASetup s = baSetup(0.0, SE3());
  BundleAdjustmentOptions o;
  o.iterations = 10;
  std::vector<Keyframe*> window;
  for (auto& k : s.kfs) window.push_back(k.get());
  const BundleAdjustmentReport rep = bundleAdjust(window, odo_test::camera(), o);
  const SE3 d = s.truth[1].inverse() * s.kfs[1]->T_world_cam;
  const double dep = medianDepthError(s);
  std::printf("BA at the truth: rms %.2f -> %.2f; pose %.2f mm %.3f deg; median depth error %.2f %%\n", rep.initial_rms,
              rep.final_rms, 1e3 * d.translation().norm(), d.log().tail<3>().norm() / kDeg, 100 * dep);
  EXPECT_LE(rep.final_rms, rep.initial_rms);
  EXPECT_LT(d.translation().norm(), 2e-3);
  EXPECT_LT(d.log().tail<3>().norm() / kDeg, 0.05);
  EXPECT_LT(dep, 0.02);
}

TEST(PhotometricBA, NothingToDoWithoutAFreeKeyframe) {
  BASetup s = baSetup(0.05, SE3());
  s.kfs[1]->fixed = true;
  std::vector<Keyframe*> window;
  for (auto& k : s.kfs) window.push_back(k.get());
  const float id0 = s.kfs[0]->points[0].idepth;
  const BundleAdjustmentReport rep = bundleAdjust(window, odo_test::camera(), BundleAdjustmentOptions{});
  EXPECT_EQ(rep.iterations, 0);
  EXPECT_EQ(s.kfs[0]->points[0].idepth, id0);
  EXPECT_EQ(bundleAdjust({s.kfs[0].get()}, odo_test::camera(), BundleAdjustmentOptions{}).iterations, 0);
}

// The Ceres formulation (bench/ba_solver_bench.cpp compares the solvers) is the same problem: the
// same energy at the start, and it refines the perturbed keyframe as the hand-written BA does.
TEST(PhotometricBA, CeresSolvesTheSameProblem) {
  const SE3 pose_error = odo_test::motion(0.004, -0.003, 0.005, 0.1 * kDeg, -0.15 * kDeg, 0.1 * kDeg);
  BASetup own = baSetup(0.08, pose_error);
  BASetup cer = baSetup(0.08, pose_error);
  BundleAdjustmentOptions o;
  o.iterations = 10;
  std::vector<Keyframe*> w_own, w_cer;
  for (auto& k : own.kfs) w_own.push_back(k.get());
  for (auto& k : cer.kfs) w_cer.push_back(k.get());
  const BundleAdjustmentReport r_own = bundleAdjust(w_own, odo_test::camera(), o);
  CeresBundleAdjustmentOptions co;
  co.function_tolerance = 1e-9;  // all 10 iterations, as the hand-written one takes here
  const BundleAdjustmentReport r_cer = bundleAdjustCeres(w_cer, odo_test::camera(), o, 0, co);
  const auto err = [](const BASetup& s) { return (s.truth[1].inverse() * s.kfs[1]->T_world_cam).translation().norm(); };
  std::printf("own: E %.6g -> %.6g, %d iterations, %.2f mm; ceres: E %.6g -> %.6g, %d iterations, %.2f mm (from %.2f mm)\n",
              r_own.initial_energy, r_own.final_energy, r_own.iterations, 1e3 * err(own), r_cer.initial_energy,
              r_cer.final_energy, r_cer.iterations, 1e3 * err(cer),
              1e3 * pose_error.translation().norm());
  EXPECT_NEAR(r_cer.initial_energy, r_own.initial_energy, 1e-9 * r_own.initial_energy);
  EXPECT_EQ(r_cer.residuals, r_own.residuals);
  EXPECT_LT(r_cer.final_energy, 0.9 * r_cer.initial_energy);
  // Different steps (IRLS Gauss-Newton against LM on the exact square-root Huber Jacobian) on a
  // non-convex problem: final energies within a few percent (here 122.1k and 125.5k from 1667k).
  EXPECT_NEAR(r_cer.final_energy, r_own.final_energy, 0.05 * r_own.final_energy);
  EXPECT_LT(err(cer), 2.5e-3);
  EXPECT_LT(err(own), 2.5e-3);
  // The fixed keyframes keep their pose.
  EXPECT_LT((cer.kfs[0]->T_world_cam.inverse() * cer.truth[0]).log().norm(), 1e-12);
  EXPECT_LT((cer.kfs[2]->T_world_cam.inverse() * cer.truth[2]).log().norm(), 1e-12);
}

// Coarse to fine (DSM): from a pose error too large for level 0 alone, two coarser levels first
// bring the free keyframe back.
TEST(PhotometricBA, CoarseLevelsWidenTheConvergenceBasin) {
  const SE3 pose_error = odo_test::motion(0.012, -0.008, 0.010, 0.6 * kDeg, -0.8 * kDeg, 0.4 * kDeg);
  const auto run = [&](int coarse_levels, double* t_err, double* r_err) {
    BASetup s = baSetup(0.08, pose_error, 3);
    BundleAdjustmentOptions o;
    o.iterations = 10;
    o.coarse_levels = coarse_levels;
    o.coarse_iterations = 5;
    std::vector<Keyframe*> window;
    for (auto& k : s.kfs) window.push_back(k.get());
    const BundleAdjustmentReport rep = bundleAdjust(window, odo_test::camera(), o);
    const SE3 d = s.truth[1].inverse() * s.kfs[1]->T_world_cam;
    *t_err = d.translation().norm();
    *r_err = d.log().tail<3>().norm() / kDeg;
    return rep;
  };
  double t0, r0, t2, r2;
  const BundleAdjustmentReport fine = run(0, &t0, &r0);
  const BundleAdjustmentReport c2f = run(2, &t2, &r2);
  std::printf("from %.1f mm %.2f deg: level 0 only %.2f mm %.3f deg (rms %.2f); levels 2-1-0 %.2f mm %.3f deg (rms %.2f)\n",
              1e3 * pose_error.translation().norm(), pose_error.log().tail<3>().norm() / kDeg, 1e3 * t0, r0, fine.final_rms,
              1e3 * t2, r2, c2f.final_rms);
  EXPECT_LT(t2, 2.5e-3);
  EXPECT_LT(r2, 0.05);
  EXPECT_GT(t0, 2 * t2);
}

// Focal self-calibration (ba.focal_prior): keyframes that turn by a few degrees, rendered with
// the test camera, adjusted with a camera whose focal lengths are 2 % too long. Turning makes
// the focal length observable (a pure translation does not).
namespace {
BASetup turningSetup() {
  BASetup s;
  const SE3 base = odo_test::basePose();
  s.truth = {base, base * odo_test::motion(0.03, 0, 0.01, 0, 2.5 * kDeg, 0), base * odo_test::motion(0.06, 0.005, 0.02, 0.8 * kDeg, 5 * kDeg, 0),
             base * odo_test::motion(0.09, 0.01, 0.03, 1.2 * kDeg, 7.5 * kDeg, 0.5 * kDeg)};
  std::mt19937 rng(5);
  for (size_t i = 0; i < s.truth.size(); ++i) {
    auto kf = std::make_unique<Keyframe>();
    kf->id = static_cast<int>(i);
    const auto f = odo_test::synth().renderAt(s.truth[i]);
    kf->pyramid = ImagePyramid(f.image, 2);
    kf->T_world_cam = s.truth[i];
    kf->fixed = i == 0;
    s.true_idepth.push_back(i < 2 ? addGridPoints(*kf, f.depth, 0.02f, rng) : std::vector<float>());
    s.kfs.push_back(std::move(kf));
  }
  return s;
}

PinholeCamera focalScaled(double s) { return odo_test::camera().withFocalScale(s); }

double focalAfterBA(BASetup& s, const PinholeCamera& cam, const BundleAdjustmentOptions& o, BundleAdjustmentReport* rep) {
  std::vector<Keyframe*> window;
  for (auto& k : s.kfs) window.push_back(k.get());
  double c = 0.0;
  *rep = bundleAdjust(window, cam, o, 0, &c);
  return c;
}
}  // namespace

TEST(PhotometricBA, FocalSelfCalibrationRecoversAFocalLengthTwoPercentOff) {
  BundleAdjustmentOptions o;
  o.iterations = 20;
  o.focal_prior = 1e3;
  BASetup s = turningSetup();
  ASSERT_GT(s.kfs[0]->points.size(), 300u);
  BundleAdjustmentReport rep;
  const double c = focalAfterBA(s, focalScaled(1.02), o, &rep);
  // The images' focal length is 1 / 1.02 of the given one: c = log(1 / 1.02) = -0.0198.
  std::printf("focal: given x1.02, estimated x%.4f (true %.4f); information %.3g; rms %.2f -> %.2f\n", 1.02 * std::exp(c),
              1.0, rep.focal_information, rep.initial_rms, rep.final_rms);
  EXPECT_NEAR(1.02 * std::exp(c), 1.0, 0.004);
  EXPECT_GT(rep.focal_information, 0.0);
  // Without the focal variable the same window fits worse.
  BASetup f = turningSetup();
  std::vector<Keyframe*> window;
  for (auto& k : f.kfs) window.push_back(k.get());
  const BundleAdjustmentReport fixed = bundleAdjust(window, focalScaled(1.02), o);
  EXPECT_LT(rep.final_rms, fixed.final_rms);
}

TEST(PhotometricBA, FocalSelfCalibrationStaysAtAGoodCalibration) {
  BundleAdjustmentOptions o;
  o.iterations = 20;
  o.focal_prior = 1e3;
  BASetup s = turningSetup();
  BundleAdjustmentReport rep;
  const double c = focalAfterBA(s, odo_test::camera(), o, &rep);
  std::printf("focal at the true calibration: x%.4f\n", std::exp(c));
  EXPECT_LT(std::abs(c), 0.003);
}

TEST(PhotometricBA, FocalIsHeldWhereTheWindowSaysTooLittleOfIt) {
  BundleAdjustmentOptions o;
  o.iterations = 10;
  o.focal_prior = 1e3;
  o.focal_min_information = 1e30;
  BASetup s = turningSetup();
  BundleAdjustmentReport rep;
  EXPECT_EQ(focalAfterBA(s, focalScaled(1.02), o, &rep), 0.0);
  EXPECT_LT(rep.focal_information, 1e30);
  // No focal variable without a prior, even with a scale passed in.
  BundleAdjustmentOptions off;
  off.focal_prior = 0;
  BASetup t = turningSetup();
  EXPECT_EQ(focalAfterBA(t, focalScaled(1.02), off, &rep), 0.0);
  EXPECT_EQ(rep.focal_information, 0.0);
}
