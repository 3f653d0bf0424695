// Block sparse Cholesky of the pose graph: solves against dense Eigen on random patterns (a chain
// with long-range pairs, as a pose graph with loops), refactorisation, the layout's slots and their
// orientation, failure on a matrix that is not positive definite, bad patterns.
#include "dsmloop/loop/block_sparse_cholesky.h"

#include <gtest/gtest.h>

#include <Eigen/Cholesky>
#include <memory>
#include <random>
#include <stdexcept>

namespace dsmloop {
namespace {

/// A symmetric positive definite block matrix on a pattern, dense, and its Cholesky object.
struct RandomSystem {
  std::vector<std::pair<int, int>> pairs;
  std::unique_ptr<BlockSparseCholesky> cholesky;
  Eigen::MatrixXd dense;

  RandomSystem(int n, int long_range, unsigned seed) {
    std::mt19937 rng(seed);
    std::uniform_int_distribution<int> vertex(0, n - 1);
    for (int k = 0; k + 1 < n; ++k) pairs.emplace_back(k, k + 1);
    for (int k = 0; k + 3 < n; k += 2) pairs.emplace_back(k + 3, k);
    for (int l = 0; l < long_range;) {
      const int a = vertex(rng), b = vertex(rng);
      if (a == b) continue;
      pairs.emplace_back(a, b);
      ++l;
    }
    pairs.push_back(pairs.front());  // a repeated pair is allowed
    cholesky = std::make_unique<BlockSparseCholesky>(n, pairs);
    // Random off-diagonal blocks, diagonal blocks made dominant: positive definite.
    std::normal_distribution<double> normal(0.0, 1.0);
    dense = Eigen::MatrixXd::Zero(7 * n, 7 * n);
    for (const auto& [a, b] : pairs) {
      Mat7 B;
      for (int i = 0; i < 49; ++i) B(i) = normal(rng);
      dense.block<7, 7>(7 * a, 7 * b) = B;
      dense.block<7, 7>(7 * b, 7 * a) = B.transpose();
    }
    for (int a = 0; a < n; ++a) {
      Mat7 M;
      for (int i = 0; i < 49; ++i) M(i) = normal(rng);
      dense.block<7, 7>(7 * a, 7 * a) = M * M.transpose() + 100.0 * Mat7::Identity();
    }
  }

  /// Puts factor * dense into the Cholesky object's matrix, through the slots.
  void load(double factor = 1.0) {
    BlockSparseCholesky& c = *cholesky;
    c.clear();
    const int n = c.blocks();
    for (int a = 0; a < n; ++a) c.matrix()[c.slot(a, a).index] = factor * dense.block<7, 7>(7 * a, 7 * a);
    for (const auto& [a, b] : pairs) {
      const BlockSparseCholesky::Slot s = c.slot(a, b);
      c.matrix()[s.index] = factor * (s.transposed ? Mat7(dense.block<7, 7>(7 * b, 7 * a)) : Mat7(dense.block<7, 7>(7 * a, 7 * b)));
    }
  }
};

Eigen::VectorXd randomVector(int size, unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> normal(0.0, 1.0);
  Eigen::VectorXd v(size);
  for (int i = 0; i < size; ++i) v[i] = normal(rng);
  return v;
}

TEST(BlockSparseCholesky, SolvesLikeDenseCholesky) {
  for (unsigned seed : {1u, 2u, 3u}) {
    RandomSystem s(60, 8, seed);
    BlockSparseCholesky* c = s.cholesky.get();
    const Eigen::VectorXd damping = randomVector(7 * 60, seed + 10).cwiseAbs();
    const Eigen::VectorXd b = randomVector(7 * 60, seed + 20);
    s.load();
    ASSERT_TRUE(c->factorize(damping));
    const Eigen::MatrixXd damped = s.dense + Eigen::MatrixXd(damping.asDiagonal());
    const Eigen::VectorXd expected = damped.llt().solve(b);
    const Eigen::VectorXd x = c->solve(b);
    EXPECT_LT((x - expected).norm(), 1e-10 * expected.norm());
    EXPECT_LT((damped * x - b).norm(), 1e-10 * b.norm());
    // Fill-in appears (the long-range pairs) but the factor stays far from dense.
    EXPECT_GT(c->factorOffDiagonalBlocks(), 60);
    EXPECT_LT(c->factorOffDiagonalBlocks(), 60 * 59 / 4);
  }
}

TEST(BlockSparseCholesky, RefactorisesWithOtherValues) {
  RandomSystem s(30, 4, 5);
  BlockSparseCholesky* c = s.cholesky.get();
  const Eigen::VectorXd b = randomVector(7 * 30, 6);
  s.load();
  ASSERT_TRUE(c->factorize(Eigen::VectorXd::Zero(7 * 30)));
  const Eigen::VectorXd x1 = c->solve(b);
  // Same pattern, doubled values and a damping: the same object factorises the new matrix.
  s.load(2.0);
  const Eigen::VectorXd damping = Eigen::VectorXd::Constant(7 * 30, 3.0);
  ASSERT_TRUE(c->factorize(damping));
  const Eigen::MatrixXd damped = 2.0 * s.dense + Eigen::MatrixXd(damping.asDiagonal());
  EXPECT_LT((damped * c->solve(b) - b).norm(), 1e-10 * b.norm());
  EXPECT_GT((c->solve(b) - x1).norm(), 1e-3);
}

TEST(BlockSparseCholesky, IsDeterministic) {
  RandomSystem s1(40, 6, 9), s2(40, 6, 9);
  BlockSparseCholesky *c1 = s1.cholesky.get(), *c2 = s2.cholesky.get();
  const Eigen::VectorXd d = Eigen::VectorXd::Constant(7 * 40, 0.5), b = randomVector(7 * 40, 4);
  s1.load();
  s2.load();
  ASSERT_TRUE(c1->factorize(d));
  ASSERT_TRUE(c2->factorize(d));
  const Eigen::VectorXd x1 = c1->solve(b), x2 = c2->solve(b);
  for (int i = 0; i < x1.size(); ++i) EXPECT_EQ(x1[i], x2[i]);
}

TEST(BlockSparseCholesky, SlotOrientation) {
  const BlockSparseCholesky c(3, {{0, 1}, {2, 1}});
  EXPECT_EQ(c.blocks(), 3);
  EXPECT_EQ(c.factorOffDiagonalBlocks(), 2);  // a path: no fill-in
  // (a, b) and (b, a) share an entry, one of them transposed.
  const auto s01 = c.slot(0, 1), s10 = c.slot(1, 0);
  EXPECT_EQ(s01.index, s10.index);
  EXPECT_NE(s01.transposed, s10.transposed);
  EXPECT_FALSE(c.slot(1, 1).transposed);
  EXPECT_THROW(c.slot(0, 2), std::invalid_argument);  // not in the pattern
  EXPECT_THROW(c.slot(0, 3), std::invalid_argument);  // out of range
}

TEST(BlockSparseCholesky, NotPositiveDefiniteFails) {
  BlockSparseCholesky c(2, {{0, 1}});
  auto load = [&c] {
    c.clear();
    c.matrix()[c.slot(0, 0).index] = Mat7::Identity();
    c.matrix()[c.slot(1, 1).index] = Mat7::Identity();
    c.matrix()[c.slot(0, 1).index] = 2.0 * Mat7::Identity();  // [[I, 2I], [2I, I]] is indefinite
  };
  load();
  EXPECT_FALSE(c.factorize(Eigen::VectorXd::Zero(14)));
  load();
  EXPECT_TRUE(c.factorize(Eigen::VectorXd::Constant(14, 2.0)));  // [[3I, 2I], [2I, 3I]]
}

TEST(BlockSparseCholesky, BadPatternThrows) {
  EXPECT_THROW(BlockSparseCholesky(3, {{0, 0}}), std::invalid_argument);
  EXPECT_THROW(BlockSparseCholesky(3, {{0, 3}}), std::invalid_argument);
  EXPECT_THROW(BlockSparseCholesky(3, {{-1, 1}}), std::invalid_argument);
  const BlockSparseCholesky empty(0, {});
  EXPECT_EQ(empty.blocks(), 0);
}

}  // namespace
}  // namespace dsmloop
