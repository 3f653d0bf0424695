// Block sparse Cholesky: AMD ordering and symbolic analysis once, right-looking numeric
// factorisation in 7x7 blocks. See the header.
#include "dsmloop/loop/block_sparse_cholesky.h"

#include <Eigen/Cholesky>
#include <Eigen/OrderingMethods>
#include <Eigen/SparseCore>
#include <algorithm>
#include <stdexcept>
#include <string>

namespace dsmloop {

namespace {

/// The elimination order (position -> block) of an approximate minimum degree ordering of the
/// block graph. Ordering blocks rather than scalars keeps each 7x7 block whole in the factor, and
/// the graph is 49 times smaller.
std::vector<int> amdOrder(int n, const std::vector<std::pair<int, int>>& pairs) {
  std::vector<Eigen::Triplet<double, int>> entries;
  entries.reserve(2 * pairs.size() + static_cast<size_t>(n));
  for (int a = 0; a < n; ++a) entries.emplace_back(a, a, 1.0);
  for (const auto& [a, b] : pairs) {
    entries.emplace_back(a, b, 1.0);
    entries.emplace_back(b, a, 1.0);
  }
  Eigen::SparseMatrix<double, Eigen::ColMajor, int> graph(n, n);
  graph.setFromTriplets(entries.begin(), entries.end());
  Eigen::PermutationMatrix<Eigen::Dynamic, Eigen::Dynamic, int> order;
  Eigen::AMDOrdering<int>()(graph, order);
  // Eigen's orderings give, as SimplicialCholesky uses them, the block eliminated k-th at k.
  return std::vector<int>(order.indices().data(), order.indices().data() + n);
}

/// For each column k of L (elimination positions), the rows of its below-diagonal blocks in
/// ascending order, from the lower neighbours of each row (k < i with A_ik != 0). Row i of L is
/// the union of the elimination-tree paths from those neighbours up to i; the tree is built along
/// the way (the parent of k is the first row that reaches it).
std::vector<std::vector<int>> factorPattern(const std::vector<std::vector<int>>& lower_neighbours) {
  const int n = static_cast<int>(lower_neighbours.size());
  std::vector<int> parent(n, -1), mark(n, -1);
  std::vector<std::vector<int>> rows(n);
  for (int i = 0; i < n; ++i) {
    mark[i] = i;
    for (int k : lower_neighbours[i]) {
      for (; mark[k] != i; k = parent[k]) {
        if (parent[k] < 0) parent[k] = i;
        rows[k].push_back(i);
        mark[k] = i;
      }
    }
  }
  return rows;
}

/// The inverse of a lower-triangular 7x7 matrix with a nonzero diagonal, by forward substitution
/// on the columns of the identity (the general triangular solve of Eigen is slower at this size).
Mat7 lowerTriangularInverse(const Mat7& L) {
  Mat7 X = Mat7::Zero();
  for (int c = 0; c < 7; ++c) {
    X(c, c) = 1.0 / L(c, c);
    for (int r = c + 1; r < 7; ++r) {
      double sum = 0;
      for (int k = c; k < r; ++k) sum += L(r, k) * X(k, c);
      X(r, c) = -sum / L(r, r);
    }
  }
  return X;
}

}  // namespace

BlockSparseCholesky::BlockSparseCholesky(int n_blocks, const std::vector<std::pair<int, int>>& pairs) {
  for (const auto& [a, b] : pairs) {
    if (a < 0 || b < 0 || a >= n_blocks || b >= n_blocks || a == b)
      throw std::invalid_argument("BlockSparseCholesky: pair (" + std::to_string(a) + ", " + std::to_string(b) +
                                  ") is out of range or on the diagonal");
  }
  original_ = amdOrder(n_blocks, pairs);
  position_.assign(n_blocks, 0);
  for (int k = 0; k < n_blocks; ++k) position_[original_[k]] = k;

  std::vector<std::vector<int>> lower_neighbours(n_blocks);
  for (const auto& [a, b] : pairs) {
    const int pa = position_[a], pb = position_[b];
    lower_neighbours[std::max(pa, pb)].push_back(std::min(pa, pb));
  }
  for (auto& l : lower_neighbours) {
    std::sort(l.begin(), l.end());
    l.erase(std::unique(l.begin(), l.end()), l.end());
  }
  const std::vector<std::vector<int>> rows = factorPattern(lower_neighbours);

  col_start_.assign(n_blocks + 1, 0);
  for (int k = 0; k < n_blocks; ++k) {
    col_start_[k] = static_cast<int>(row_.size());
    row_.push_back(k);
    row_.insert(row_.end(), rows[k].begin(), rows[k].end());
  }
  col_start_[n_blocks] = static_cast<int>(row_.size());

  values_.assign(row_.size(), Mat7::Zero());
  given_.assign(row_.size(), false);
  for (int k = 0; k < n_blocks; ++k) given_[col_start_[k]] = true;
  for (int i = 0; i < n_blocks; ++i) {
    for (int k : lower_neighbours[i]) given_[factorIndex(i, k)] = true;
  }
}

int BlockSparseCholesky::factorIndex(int row, int col) const {
  const auto first = row_.begin() + col_start_[col] + 1, last = row_.begin() + col_start_[col + 1];
  const auto it = std::lower_bound(first, last, row);
  return it != last && *it == row ? static_cast<int>(it - row_.begin()) : -1;
}

BlockSparseCholesky::Slot BlockSparseCholesky::slot(int a, int b) const {
  const int n = blocks();
  if (a < 0 || b < 0 || a >= n || b >= n)
    throw std::invalid_argument("BlockSparseCholesky::slot: block (" + std::to_string(a) + ", " + std::to_string(b) +
                                ") is out of range");
  const int pa = position_[a], pb = position_[b];
  if (pa == pb) return {col_start_[pa], false};
  const int l = factorIndex(std::max(pa, pb), std::min(pa, pb));
  if (l < 0 || !given_[l])
    throw std::invalid_argument("BlockSparseCholesky::slot: block (" + std::to_string(a) + ", " + std::to_string(b) +
                                ") is not in the pattern");
  // The entry holds block (row, col) of P A P^T, that is A_ab when a is the later one.
  return {l, pa < pb};
}

void BlockSparseCholesky::clear() {
  for (Mat7& m : values_) m.setZero();
}

bool BlockSparseCholesky::factorize(const Eigen::VectorXd& damping) {
  std::vector<Mat7>& L = values_;
  for (int k = 0; k < blocks(); ++k) L[col_start_[k]].diagonal() += damping.segment<7>(7 * original_[k]);
  Eigen::LLT<Mat7> llt;
  // Right-looking: factor column k, then subtract its outer products from the later columns. The
  // rows of column k below the diagonal all appear in the column of each of them (a property of
  // the elimination tree), in the same ascending order, so one forward scan finds every target.
  for (int k = 0; k < blocks(); ++k) {
    Mat7& D = L[col_start_[k]];
    llt.compute(D);
    if (llt.info() != Eigen::Success) return false;
    // The diagonal block keeps D^-1 of its factor D: every later use is a product with it, and a
    // 7x7 product is much cheaper than a triangular solve with a block right-hand side.
    D = lowerTriangularInverse(llt.matrixL());
    const int begin = col_start_[k] + 1, end = col_start_[k + 1];
    for (int p = begin; p < end; ++p) L[p] = L[p] * D.transpose();
    for (int q = begin; q < end; ++q) {
      const int column = row_[q];
      L[col_start_[column]].noalias() -= L[q] * L[q].transpose();
      int target = col_start_[column] + 1;
      for (int p = q + 1; p < end; ++p) {
        while (row_[target] != row_[p]) ++target;
        L[target].noalias() -= L[p] * L[q].transpose();
      }
    }
  }
  return true;
}

Eigen::VectorXd BlockSparseCholesky::solve(const Eigen::VectorXd& b) const {
  const std::vector<Mat7>& L = values_;
  const int n = blocks();
  Eigen::VectorXd y(b.size());
  for (int k = 0; k < n; ++k) y.segment<7>(7 * k) = b.segment<7>(7 * original_[k]);
  for (int k = 0; k < n; ++k) {  // L y' = y
    y.segment<7>(7 * k) = L[col_start_[k]] * y.segment<7>(7 * k);
    for (int p = col_start_[k] + 1; p < col_start_[k + 1]; ++p)
      y.segment<7>(7 * row_[p]).noalias() -= L[p] * y.segment<7>(7 * k);
  }
  for (int k = n - 1; k >= 0; --k) {  // L^T x = y'
    for (int p = col_start_[k] + 1; p < col_start_[k + 1]; ++p)
      y.segment<7>(7 * k).noalias() -= L[p].transpose() * y.segment<7>(7 * row_[p]);
    y.segment<7>(7 * k) = L[col_start_[k]].transpose() * y.segment<7>(7 * k);
  }
  Eigen::VectorXd x(b.size());
  for (int k = 0; k < n; ++k) x.segment<7>(7 * original_[k]) = y.segment<7>(7 * k);
  return x;
}

}  // namespace dsmloop
