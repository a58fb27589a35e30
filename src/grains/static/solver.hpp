// The linear solves of the static method (docs/model.md §8): K x = b for the reduced
// Jacobian of a contact network, K = [A B; C D] with A the grain block
// (sparse) and B, C, D the couplings of the (at most two) cell unknowns, whose
// rows and columns are dense.
//
// A direct solve factorizes A (SparseLU; the dense cell rows would ruin the
// fill-reducing ordering, so they are eliminated through the 2 x 2 Schur
// complement S = D - C A⁻¹ B; A is permuted symmetrically to keep the fill
// low). Within a load step the matrix changes little
// from solve to solve (a status change is a rank-one change of a contact's
// rows, the geometry moves by a strain of 1e-6), so after one factorization
// the next systems are solved by GMRES preconditioned with it: a few
// back-substitutions instead of a factorization (5 ms against 300 ms for
// 5600 grains). When the iterations do not converge within max_iterations, or
// the size of the system changes, the solver factorizes the current matrix.
#pragma once
#include <Eigen/Sparse>
#include <cstddef>
#include <memory>

namespace grains {

// The sparse direct solvers of the grain block (docs/performance.md, "Sparse
// solvers side by side", compares them on the bench networks):
//   sparse_lu  Eigen's SparseLU after a symmetric AMD permutation (AMD on
//              A + Aᵀ, then LU with a preference for the diagonal: the
//              matrices are nearly symmetric, their diagonal dominant);
//   umfpack    SuiteSparse UMFPACK (multifrontal LU, its own ordering);
//   klu        SuiteSparse KLU (BTF, AMD, left-looking LU).
enum class SparseBackend { sparse_lu, umfpack, klu };
const char* to_string(SparseBackend b);
// The backend a solver uses unless told otherwise (the fastest measured).
SparseBackend default_sparse_backend();

// The direct factorization of the solves below. A matrix with the pattern of
// the one factorized before (a status change keeps it; an opened or closed
// contact, a rattler or a held grain changes it) reuses its ordering and
// symbolic analysis: only the numerical factorization is made again.
class PermutedLU {
 public:
  explicit PermutedLU(SparseBackend backend = default_sparse_backend());
  ~PermutedLU();
  PermutedLU(const PermutedLU&) = delete;
  PermutedLU& operator=(const PermutedLU&) = delete;
  // False where the factorization fails (a singular matrix).
  bool compute(const Eigen::SparseMatrix<double>& A);
  Eigen::VectorXd solve(const Eigen::VectorXd& b) const;
  struct Impl;

 private:
  SparseBackend backend_;
  std::unique_ptr<Impl> impl_;
};

class StaticSolver {
 public:
  explicit StaticSolver(SparseBackend backend = default_sparse_backend());
  ~StaticSolver();
  StaticSolver(const StaticSolver&) = delete;
  StaticSolver& operator=(const StaticSolver&) = delete;

  enum class Result { solved, singular, failed };
  // mg: the size of the grain block (the first mg unknowns); layout: what the
  // unknowns are (a system with another layout is factorized anew).
  Result solve(const Eigen::SparseMatrix<double>& K, Eigen::Index mg, std::size_t layout,
               const Eigen::VectorXd& b, Eigen::VectorXd& x);
  // Forget the factorization (the next solve factorizes).
  void reset();

  // Diagnostics, summed over the solver's life.
  std::size_t factorizations = 0, iterative_solves = 0, krylov_iterations = 0;
  int max_iterations = 40;
  int refactor_after = 8;    // iterations of a solve beyond which the next factorizes
  double tolerance = 1e-11;  // relative residual of an iterative solve

  // The factorization (Eigen types with fixed-size members stay in the one
  // translation unit that is compiled with the library's flags).
  struct Impl;

 private:
  std::unique_ptr<Impl> impl_;
};

}  // namespace grains
