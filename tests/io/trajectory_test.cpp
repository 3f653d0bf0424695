#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <random>

#include "dsmloop/io/trajectory.h"
#include "dsmloop/util/error.h"

namespace dsmloop {
namespace {

namespace fs = std::filesystem;

class TrajectoryFile : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::path(::testing::TempDir()) /
           ("dsmloop_traj_" + std::string(::testing::UnitTest::GetInstance()->current_test_info()->name()));
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  std::string write(const std::string& name, const std::string& text) {
    const std::string p = (dir_ / name).string();
    std::ofstream(p, std::ios::binary) << text;
    return p;
  }
  std::string path(const std::string& name) const { return (dir_ / name).string(); }
  /// The InputError message, or "" when none was thrown.
  static std::string errorOf(const std::string& p, TrajectoryFormat f = TrajectoryFormat::Auto) {
    try {
      readTrajectory(p, f);
    } catch (const InputError& e) {
      return e.what();
    }
    return "";
  }
  fs::path dir_;
};

Trajectory randomTrajectory(size_t n, uint32_t seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> g(0.0, 1.0);
  Trajectory t;
  int64_t stamp = 1403715273262142976;  // EuRoC-sized nanoseconds
  for (size_t i = 0; i < n; ++i) {
    Vec6 xi;
    for (int k = 0; k < 6; ++k) xi[k] = g(rng);
    stamp += 1 + static_cast<int64_t>(std::abs(g(rng)) * 5e7);
    t.push_back(stamp, SE3::exp(xi * 2.0));
  }
  return t;
}

void expectSamePoses(const Trajectory& a, const Trajectory& b, double tol) {
  ASSERT_EQ(a.size(), b.size());
  for (size_t i = 0; i < a.size(); ++i) {
    EXPECT_LE((a.T_world_cam[i].matrix() - b.T_world_cam[i].matrix()).norm(), tol) << "pose " << i;
  }
}

// Found by fuzzing (fuzz/corpus/traj_tum/regression-huge-quaternion): the squares of finite
// components like 1e308 overflowed, and the pose got a zero quaternion instead of an error or a
// rotation.
TEST(TrajectoryText, HugeQuaternionComponentsGiveAUnitRotation) {
  const Trajectory tum = parseTrajectory("1.0 0 0 0 0 0 1e308 -0.331e308\n", "huge.txt", TrajectoryFormat::Tum);
  ASSERT_EQ(tum.size(), 1u);
  const Quat q = tum.T_world_cam[0].quat();
  EXPECT_NEAR(q.norm(), 1.0, 1e-12);
  EXPECT_NEAR(q.z() / q.w(), 1.0 / -0.331, 1e-12);
  const Trajectory euroc = parseTrajectory("100,1,2,3,1e300,0,0,1e300\n", "huge.csv", TrajectoryFormat::Euroc);
  EXPECT_NEAR(euroc.T_world_cam[0].quat().norm(), 1.0, 1e-12);
  EXPECT_NEAR(euroc.T_world_cam[0].quat().z(), std::sqrt(0.5), 1e-12);
  // Text and file readers agree, and errors name the source and the line.
  try {
    parseTrajectory("1.0 0 0 0 0 0 0 1\n2.0 0 0 0 0 0 0\n", "text.txt");
    ADD_FAILURE() << "7 columns accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("text.txt:2"), std::string::npos) << e.what();
  }
}

TEST(ParseSeconds, ExactDecimalToNanoseconds) {
  EXPECT_EQ(parseSecondsToNs("1403715273.262142976"), 1403715273262142976);
  EXPECT_EQ(parseSecondsToNs("1305031102.175304"), 1305031102175304000);
  EXPECT_EQ(parseSecondsToNs("0.05"), 50000000);
  EXPECT_EQ(parseSecondsToNs("-1.5"), -1500000000);
  EXPECT_EQ(parseSecondsToNs("+2"), 2000000000);
  EXPECT_EQ(parseSecondsToNs("7."), 7000000000);
  EXPECT_EQ(parseSecondsToNs(".25"), 250000000);
  // scientific notation, as numpy.savetxt writes it (evo's V102.txt)
  EXPECT_EQ(parseSecondsToNs("1.403715529112143517e+09"), 1403715529112143517);
  EXPECT_EQ(parseSecondsToNs("1.5E-3"), 1500000);
  // digits below a nanosecond are rounded half away from zero
  EXPECT_EQ(parseSecondsToNs("0.0000000014"), 1);
  EXPECT_EQ(parseSecondsToNs("0.0000000015"), 2);
  EXPECT_EQ(parseSecondsToNs("-0.0000000015"), -2);
  for (const char* bad : {"", "abc", "1.2.3", "1e", "1x", "--1", "1e400", "99999999999.0"})
    EXPECT_THROW(parseSecondsToNs(bad), InputError) << bad;
  EXPECT_EQ(secToNs(1.25), 1250000000);
  EXPECT_THROW(secToNs(std::nan("")), InputError);
}

TEST(Format, Names) {
  EXPECT_EQ(parseTrajectoryFormat("TUM"), TrajectoryFormat::Tum);
  EXPECT_EQ(parseTrajectoryFormat("euroc"), TrajectoryFormat::Euroc);
  EXPECT_EQ(parseTrajectoryFormat("kitti"), TrajectoryFormat::Kitti);
  EXPECT_EQ(parseTrajectoryFormat("auto"), TrajectoryFormat::Auto);
  EXPECT_THROW(parseTrajectoryFormat("csv"), InputError);
  for (auto f : {TrajectoryFormat::Tum, TrajectoryFormat::Euroc, TrajectoryFormat::Kitti})
    EXPECT_EQ(parseTrajectoryFormat(toString(f)), f);
}

TEST_F(TrajectoryFile, RoundTripEveryFormatExactly) {
  const Trajectory t = randomTrajectory(50, 5);
  for (auto f : {TrajectoryFormat::Tum, TrajectoryFormat::Euroc, TrajectoryFormat::Kitti}) {
    const std::string p = path("rt_" + toString(f) + ".txt");
    writeTrajectory(p, t, f);
    EXPECT_EQ(detectTrajectoryFormat(p), f);
    const Trajectory back = readTrajectory(p);
    // the writer prints the shortest exact form; only the quaternion re-normalisation (and, for
    // KITTI, the matrix -> quaternion conversion) rounds
    expectSamePoses(t, back, f == TrajectoryFormat::Kitti ? 1e-13 : 1e-15);
    if (f == TrajectoryFormat::Kitti) {
      EXPECT_TRUE(back.by_index);
      EXPECT_EQ(back.t_ns[7], 7);
    } else {
      EXPECT_FALSE(back.by_index);
      EXPECT_EQ(back.t_ns, t.t_ns);  // nanoseconds survive the seconds text exactly
    }
  }
}

TEST_F(TrajectoryFile, WritingIsDeterministic) {
  // (Reading normalises quaternions, which may move the last bit, so a re-written file is only
  // equal to within an ulp; writing the same trajectory twice must give the same bytes.)
  const Trajectory t = randomTrajectory(20, 9);
  writeTrajectory(path("a.txt"), t, TrajectoryFormat::Tum);
  writeTrajectory(path("b.txt"), randomTrajectory(20, 9), TrajectoryFormat::Tum);
  std::ifstream a(path("a.txt")), b(path("b.txt"));
  const std::string sa((std::istreambuf_iterator<char>(a)), {}), sb((std::istreambuf_iterator<char>(b)), {});
  EXPECT_EQ(sa, sb);
  // Auto picks the format from the extension when writing
  writeTrajectory(path("c.csv"), t, TrajectoryFormat::Auto);
  EXPECT_EQ(detectTrajectoryFormat(path("c.csv")), TrajectoryFormat::Euroc);
}

TEST_F(TrajectoryFile, ReadsCommentsHeadersAndConventions) {
  const std::string tum = write("t.txt",
                                "# timestamp tx ty tz qx qy qz qw\n"
                                "\n"
                                "1.0 1 2 3 0 0 0 1\r\n"
                                "1.5 4 5 6 0 0 0.7071067811865476 0.7071067811865476\n");
  const Trajectory t = readTrajectory(tum);
  ASSERT_EQ(t.size(), 2u);
  EXPECT_EQ(t.t_ns[1], 1500000000);
  EXPECT_EQ(t.T_world_cam[0].translation(), Vec3(1, 2, 3));
  // qz = qw = sqrt(1/2): 90 degrees about z, camera x axis -> world y axis
  EXPECT_LT((t.T_world_cam[1].rotation() * Vec3::UnitX() - Vec3::UnitY()).norm(), 1e-12);

  // EuRoC: quaternion w first; extra columns (velocity, biases) ignored; header with or without '#'
  const std::string euroc = write("e.csv",
                                  "timestamp,p_x,p_y,p_z,q_w,q_x,q_y,q_z,v_x\n"
                                  "1000,1,2,3,0.7071067811865476,0,0,0.7071067811865476,9\n"
                                  "2000, 1, 2, 3, 1, 0, 0, 0\n");
  const Trajectory e = readTrajectory(euroc);
  ASSERT_EQ(e.size(), 2u);
  EXPECT_EQ(e.t_ns[0], 1000);
  EXPECT_LT((e.T_world_cam[0].rotation() * Vec3::UnitX() - Vec3::UnitY()).norm(), 1e-12);

  // non-unit quaternions are normalised
  const Trajectory n = readTrajectory(write("n.txt", "0 0 0 0 0 0 0 2\n"));
  EXPECT_NEAR(n.T_world_cam[0].quat().norm(), 1.0, 1e-15);

  // KITTI: row-major 3x4; a slightly non-orthonormal matrix (7 digits) becomes the nearest rotation
  const Trajectory k = readTrajectory(write("k.txt",
                                            "1 0 0 1 0 1 0 2 0 0 1 3\n"
                                            "0 -1.0000001 0 0 1 0 0 0 0 0 1 0\n"));
  ASSERT_EQ(k.size(), 2u);
  EXPECT_EQ(k.T_world_cam[0].translation(), Vec3(1, 2, 3));
  EXPECT_LT((k.T_world_cam[1].rotation() * Vec3::UnitX() - Vec3::UnitY()).norm(), 1e-6);
}

TEST_F(TrajectoryFile, BadInputThrowsInputErrorNamingFileAndLine) {
  const auto expectError = [&](const std::string& name, const std::string& text, const std::string& needle,
                               TrajectoryFormat f = TrajectoryFormat::Auto) {
    const std::string p = write(name, text);
    const std::string msg = errorOf(p, f);
    EXPECT_NE(msg.find(p), std::string::npos) << name << ": '" << msg << "'";
    EXPECT_NE(msg.find(needle), std::string::npos) << name << ": '" << msg << "'";
  };
  EXPECT_NE(errorOf(path("missing.txt")).find("cannot open"), std::string::npos);
  expectError("empty.txt", "", "no poses");
  expectError("comments.txt", "# only a comment\n\n", "no poses");
  expectError("cols.txt", "1 2 3 4 5\n", "cannot tell");
  expectError("tum7.txt", "0 0 0 0 0 0 0 1\n1 0 0 0 0 0 1\n", ":2", TrajectoryFormat::Tum);
  expectError("nan.txt", "0 0 0 0 0 0 0 1\n1 nan 0 0 0 0 0 1\n", ":2");
  expectError("inf.txt", "0 0 0 inf 0 0 0 1\n", "finite");
  expectError("word.txt", "0 0 0 x 0 0 0 1\n", "'x'");
  expectError("stamp.txt", "zero 0 0 0 0 0 0 1\n", "timestamp");
  expectError("back.txt", "1 0 0 0 0 0 0 1\n0.5 0 0 0 0 0 0 1\n", "back in time");
  expectError("dup.txt", "1 0 0 0 0 0 0 1\n1 0 0 0 0 0 0 1\n", "repeats");
  expectError("zeroq.txt", "0 0 0 0 0 0 0 0\n", "zero norm");
  expectError("euroc_short.csv", "#h\n1,2,3\n", "at least 8");
  expectError("euroc_float_t.csv", "1.5,0,0,0,1,0,0,0\n", "nanoseconds");
  expectError("kitti_rot.txt", "2 0 0 0 0 1 0 0 0 0 1 0\n", "rotation");
  expectError("kitti_mirror.txt", "-1 0 0 0 0 1 0 0 0 0 1 0\n", "rotation");
  // a TUM file read as KITTI: the column count is reported
  expectError("as_kitti.txt", "0 0 0 0 0 0 0 1\n", "12 columns", TrajectoryFormat::Kitti);
  // repeated stamps can be allowed explicitly (evo accepts them)
  TrajectoryReadOptions lenient;
  lenient.allow_duplicate_timestamps = true;
  EXPECT_EQ(readTrajectory(path("dup.txt"), TrajectoryFormat::Auto, lenient).size(), 2u);
  EXPECT_THROW(readTrajectory(path("back.txt"), TrajectoryFormat::Auto, lenient), InputError);
}

TEST_F(TrajectoryFile, WriteToAnUnwritablePlaceIsAnInputError) {
  const Trajectory t = randomTrajectory(3, 1);
  EXPECT_THROW(writeTrajectory((dir_ / "no_such_dir" / "x.txt").string(), t, TrajectoryFormat::Tum), InputError);
}

TEST(TrajectorySharedData, ReadsTheReferenceTrajectories) {
  const std::string d = std::string(DSMLOOP_SHARED_DATA);
  if (!fs::exists(d + "/reference/evo/KITTI_00_gt.txt")) GTEST_SKIP() << "shared data absent: " << d;
  const Trajectory kitti = readTrajectory(d + "/reference/evo/KITTI_00_gt.txt");
  EXPECT_TRUE(kitti.by_index);
  EXPECT_EQ(kitti.size(), 4541u);
  const Trajectory tum = readTrajectory(d + "/reference/evo/freiburg1_xyz-groundtruth.txt");
  EXPECT_EQ(tum.size(), 3000u);
  const Trajectory sci = readTrajectory(d + "/reference/evo/V102.txt", TrajectoryFormat::Auto,
                                        TrajectoryReadOptions{true});
  EXPECT_EQ(sci.t_ns.front(), 1403715529112143517);
  // the desk sequence has its ground truth twice: TUM (seconds) and ASL CSV (ns); they must agree
  const Trajectory desk_tum = readTrajectory(d + "/desk_checkerboard/groundtruth_tum.txt");
  const Trajectory desk_csv = readTrajectory(d + "/desk_checkerboard/mav0/state_groundtruth_estimate0/data.csv");
  ASSERT_EQ(desk_tum.size(), desk_csv.size());
  EXPECT_EQ(desk_tum.t_ns, desk_csv.t_ns);
  expectSamePoses(desk_tum, desk_csv, 1e-12);
}

}  // namespace
}  // namespace dsmloop
