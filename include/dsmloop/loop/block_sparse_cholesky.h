#pragma once
// Sparse Cholesky factorisation L L^T = P A P^T of a symmetric positive definite matrix made of
// 7x7 blocks: the normal equations of a Sim(3) pose graph, one block row per free vertex.
//
// Built for many factorisations of one block pattern (every Levenberg-Marquardt and GNC iteration
// of optimisePoseGraph): the constructor computes the fill-reducing ordering (AMD on the block
// graph, so a block is never split) and the block pattern of L once; the matrix is then assembled
// into that layout and factorize() turns it into L in place, with dense 7x7 arithmetic only (no
// allocation, no search, no copy). Deterministic: the same input gives bit-identical output. Used
// by src/loop/pose_graph_solver.cpp; tested on its own.
#include <Eigen/Core>
#include <utility>
#include <vector>

#include "dsmloop/geometry/sim3.h"

namespace dsmloop {

class BlockSparseCholesky {
 public:
  /// An n_blocks x n_blocks block matrix whose nonzero blocks are the diagonal ones and (a, b),
  /// (b, a) for each pair (a != b, both in [0, n_blocks); repeats are allowed). Throws
  /// std::invalid_argument on a pair out of range or on the diagonal.
  BlockSparseCholesky(int n_blocks, const std::vector<std::pair<int, int>>& pairs);

  int blocks() const { return static_cast<int>(position_.size()); }
  /// Off-diagonal blocks of L (fill-in included), a measure of the factorisation's cost.
  int factorOffDiagonalBlocks() const { return static_cast<int>(row_.size()) - blocks(); }

  /// Where block (a, b) of A is kept in matrix(): that entry holds A_ab, or A_ab^T (= A_ba) when
  /// `transposed`. A diagonal block (a == b) is kept whole (both triangles: factorize() reads its
  /// lower one). Throws std::invalid_argument when (a, b) is not in the pattern given to the
  /// constructor.
  struct Slot {
    int index = 0;
    bool transposed = false;
  };
  Slot slot(int a, int b) const;

  /// The matrix A to factorise, one triangle of P A P^T in the factor's layout (fill-in blocks
  /// included, which must be zero): clear() it, then add A's blocks at their slots.
  std::vector<Mat7>& matrix() { return values_; }
  void clear();
  /// Factorises A + diag(damping) in place (damping: 7 * blocks() values added to A's diagonal):
  /// matrix() then holds the factor, no longer A. False when that matrix is not positive definite
  /// (numerically); solve() then must not be called.
  bool factorize(const Eigen::VectorXd& damping);
  /// x solving (A + diag(damping)) x = b with the last successful factorize().
  Eigen::VectorXd solve(const Eigen::VectorXd& b) const;

 private:
  std::vector<int> position_;   ///< position_[a]: elimination position of block a
  std::vector<int> original_;   ///< original_[k]: the block at elimination position k
  std::vector<int> col_start_;  ///< column k of L: stored blocks [col_start_[k], col_start_[k + 1]), diagonal first
  std::vector<int> row_;        ///< elimination position of each stored block's row (ascending in a column)
  /// A, then after factorize() its factor L, each diagonal block of L inverted.
  std::vector<Mat7> values_;
  std::vector<bool> given_;  ///< per stored block: in A's pattern (false: fill-in)

  /// Index in L of block (row, col), row > col (elimination positions), -1 when not in L.
  int factorIndex(int row, int col) const;
};

}  // namespace dsmloop
