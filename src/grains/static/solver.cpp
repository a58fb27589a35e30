// Direct and preconditioned iterative solves of the static method; see solver.hpp.
// GCC 12 reports maybe-uninitialized inside Eigen's AVX-512 kernels with
// -march=native (a false positive in the library's code, not ours).
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#include "grains/static/solver.hpp"

#include <Eigen/Dense>
#include <Eigen/IterativeLinearSolvers>
#include <Eigen/SparseLU>
#include <Eigen/OrderingMethods>

namespace grains {

// (A third of the fill and of the time of SparseLU's own column ordering with
// partial pivoting.)
struct PermutedLU::Impl {
  Eigen::PermutationMatrix<Eigen::Dynamic, Eigen::Dynamic, int> perm;
  Eigen::SparseLU<Eigen::SparseMatrix<double>, Eigen::NaturalOrdering<int>> lu;
};

PermutedLU::PermutedLU() = default;
PermutedLU::~PermutedLU() = default;

bool PermutedLU::compute(const Eigen::SparseMatrix<double>& A) {
  impl_ = std::make_unique<Impl>();
  impl_->lu.setPivotThreshold(0.01);
  Eigen::AMDOrdering<int> amd;
  amd(A, impl_->perm);
  const Eigen::SparseMatrix<double> PA = impl_->perm.transpose() * A * impl_->perm;
  impl_->lu.compute(PA);
  return impl_->lu.info() == Eigen::Success;
}

Eigen::VectorXd PermutedLU::solve(const Eigen::VectorXd& b) const {
  const Eigen::VectorXd pb = impl_->perm.transpose() * b;
  const Eigen::VectorXd y = impl_->lu.solve(pb);
  return impl_->perm * y;
}

struct StaticSolver::Impl {
  bool valid = false;
  Eigen::Index m = 0, mg = 0;
  std::size_t layout = 0;
  PermutedLU lu;      // of the grain block A
  Eigen::MatrixXd X;  // A⁻¹ B
  Eigen::MatrixXd C;  // C (nc x mg), dense
  Eigen::FullPivLU<Eigen::MatrixXd> schur;

  bool factorize(const Eigen::SparseMatrix<double>& K, Eigen::Index grain_block);
  Eigen::VectorXd grain_solve(const Eigen::VectorXd& b) const;
  // P⁻¹ b with the factorized reference matrix P (the preconditioner).
  Eigen::VectorXd apply(const Eigen::VectorXd& b) const;
};

namespace {

// The factorized reference matrix as an Eigen preconditioner.
struct Reference {
  const StaticSolver::Impl* impl = nullptr;
  template <class M>
  Reference& analyzePattern(const M&) { return *this; }
  template <class M>
  Reference& factorize(const M&) { return *this; }
  template <class M>
  Reference& compute(const M&) { return *this; }
  template <class R>
  Eigen::VectorXd solve(const Eigen::MatrixBase<R>& b) const { return impl->apply(b.eval()); }
  Eigen::ComputationInfo info() const { return Eigen::Success; }
};

}  // namespace

StaticSolver::StaticSolver() : impl_(std::make_unique<Impl>()) {}
StaticSolver::~StaticSolver() = default;
void StaticSolver::reset() { impl_->valid = false; }

bool StaticSolver::Impl::factorize(const Eigen::SparseMatrix<double>& K, Eigen::Index grain_block) {
  valid = false;
  m = K.rows();
  mg = grain_block;
  const Eigen::Index nc = m - mg;
  if (!lu.compute(K.topLeftCorner(mg, mg))) return false;
  if (nc > 0) {
    const Eigen::MatrixXd B = Eigen::MatrixXd(K.topRightCorner(mg, nc));
    C = Eigen::MatrixXd(K.bottomLeftCorner(nc, mg));
    const Eigen::MatrixXd D = Eigen::MatrixXd(K.bottomRightCorner(nc, nc));
    X.resize(mg, nc);
    for (Eigen::Index k = 0; k < nc; ++k) X.col(k) = grain_solve(B.col(k));
    if (!X.allFinite()) return false;
    schur.compute(D - C * X);
    if (!schur.isInvertible()) return false;
  }
  valid = true;
  return true;
}

Eigen::VectorXd StaticSolver::Impl::grain_solve(const Eigen::VectorXd& b) const { return lu.solve(b); }

Eigen::VectorXd StaticSolver::Impl::apply(const Eigen::VectorXd& b) const {
  const Eigen::Index nc = m - mg;
  Eigen::VectorXd x(m);
  const Eigen::VectorXd y = grain_solve(b.head(mg));
  if (nc > 0) {
    const Eigen::VectorXd z = schur.solve(b.tail(nc) - C * y);
    x.head(mg) = y - X * z;
    x.tail(nc) = z;
  } else {
    x = y;
  }
  return x;
}

StaticSolver::Result StaticSolver::solve(const Eigen::SparseMatrix<double>& K, Eigen::Index mg,
                                         std::size_t layout, const Eigen::VectorXd& b,
                                         Eigen::VectorXd& x) {
  Impl& s = *impl_;
  if (s.valid && K.rows() == s.m && mg == s.mg && layout == s.layout) {
    Eigen::BiCGSTAB<Eigen::SparseMatrix<double>, Reference> it;
    it.preconditioner().impl = &s;
    it.setTolerance(tolerance);
    it.setMaxIterations(max_iterations);
    it.compute(K);
    x = it.solve(b);
    ++iterative_solves;
    krylov_iterations += static_cast<std::size_t>(it.iterations());
    if (it.info() == Eigen::Success && x.allFinite()) {
      // The matrix has drifted from the reference (each status change since
      // costs about one iteration): factorize the next one.
      if (it.iterations() > refactor_after) s.valid = false;
      return Result::solved;
    }
  }
  // First solve, another size, or no convergence: factorize this matrix.
  ++factorizations;
  s.layout = layout;
  if (!s.factorize(K, mg)) return Result::singular;
  x = s.apply(b);
  return x.allFinite() ? Result::solved : Result::failed;
}

}  // namespace grains
