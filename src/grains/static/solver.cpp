// Direct and preconditioned iterative solves of the static method; see solver.hpp.
// GCC 12 reports maybe-uninitialized inside Eigen's AVX-512 kernels with
// -march=native (a false positive in the library's code, not ours).
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#include "grains/static/solver.hpp"

#include <algorithm>
#include <vector>

#include <Eigen/Dense>
#include <Eigen/IterativeLinearSolvers>
#include <Eigen/SparseLU>
#include <Eigen/OrderingMethods>
#include <Eigen/KLUSupport>
#include <Eigen/UmfPackSupport>
#include <unsupported/Eigen/IterativeSolvers>

namespace grains {
namespace {
constexpr int kRestart = 60;  // > max_iterations: no restart in practice
}  // namespace

const char* to_string(SparseBackend b) {
  switch (b) {
    case SparseBackend::sparse_lu: return "sparse_lu";
    case SparseBackend::umfpack: return "umfpack";
    case SparseBackend::klu: return "klu";
  }
  return "?";
}

SparseBackend default_sparse_backend() { return SparseBackend::sparse_lu; }

namespace {
// Pᵀ A P for a permutation P (the same matrix as Eigen's product, without its
// row-major temporary): column j of the result is column p(j) of A, its rows
// renumbered by p⁻¹ and sorted.
Eigen::SparseMatrix<double> symmetric_permutation(
    const Eigen::SparseMatrix<double>& A, const Eigen::PermutationMatrix<Eigen::Dynamic, Eigen::Dynamic, int>& P) {
  const Eigen::Index n = A.cols();
  const auto& p = P.indices();
  std::vector<int> inv(static_cast<std::size_t>(n));
  for (Eigen::Index i = 0; i < n; ++i) inv[static_cast<std::size_t>(p(i))] = static_cast<int>(i);
  std::vector<std::pair<int, double>> column;
  std::vector<int> outer(static_cast<std::size_t>(n) + 1, 0), inner;
  std::vector<double> value;
  inner.reserve(static_cast<std::size_t>(A.nonZeros()));
  value.reserve(static_cast<std::size_t>(A.nonZeros()));
  for (Eigen::Index j = 0; j < n; ++j) {
    column.clear();
    for (Eigen::SparseMatrix<double>::InnerIterator e(A, p(j)); e; ++e) {
      column.emplace_back(inv[static_cast<std::size_t>(e.row())], e.value());
    }
    std::sort(column.begin(), column.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
    for (const auto& [r, v] : column) {
      inner.push_back(r);
      value.push_back(v);
    }
    outer[static_cast<std::size_t>(j) + 1] = static_cast<int>(inner.size());
  }
  return Eigen::Map<const Eigen::SparseMatrix<double>>(n, n, static_cast<Eigen::Index>(inner.size()),
                                                       outer.data(), inner.data(), value.data());
}
}  // namespace

struct PermutedLU::Impl {
  // The pattern analyzed last (outer and inner indices): a matrix with the
  // same pattern is factorized with the same ordering and symbolic analysis.
  std::vector<int> outer, inner;
  bool analyzed = false;
  // sparse_lu
  Eigen::PermutationMatrix<Eigen::Dynamic, Eigen::Dynamic, int> perm;
  Eigen::SparseLU<Eigen::SparseMatrix<double>, Eigen::NaturalOrdering<int>> lu;
  // umfpack, klu
  Eigen::UmfPackLU<Eigen::SparseMatrix<double>> umfpack;
  Eigen::KLU<Eigen::SparseMatrix<double>> klu;

  bool same_pattern(const Eigen::SparseMatrix<double>& A) const {
    const auto n = static_cast<std::size_t>(A.outerSize()), nz = static_cast<std::size_t>(A.nonZeros());
    return analyzed && outer.size() == n + 1 && inner.size() == nz &&
           std::equal(outer.begin(), outer.end(), A.outerIndexPtr()) &&
           std::equal(inner.begin(), inner.end(), A.innerIndexPtr());
  }
  void keep_pattern(const Eigen::SparseMatrix<double>& A) {
    outer.assign(A.outerIndexPtr(), A.outerIndexPtr() + A.outerSize() + 1);
    inner.assign(A.innerIndexPtr(), A.innerIndexPtr() + A.nonZeros());
    analyzed = true;
  }
};

PermutedLU::PermutedLU(SparseBackend backend) : backend_(backend), impl_(std::make_unique<Impl>()) {}
PermutedLU::~PermutedLU() = default;

bool PermutedLU::compute(const Eigen::SparseMatrix<double>& matrix) {
  Impl& f = *impl_;
  const bool reuse = f.same_pattern(matrix);
  Eigen::SparseMatrix<double> compressed;
  const Eigen::SparseMatrix<double>* a = &matrix;
  if (!matrix.isCompressed()) {
    compressed = matrix;
    compressed.makeCompressed();
    a = &compressed;
  }
  const Eigen::SparseMatrix<double>& A = *a;
  switch (backend_) {
    case SparseBackend::sparse_lu: {
      // (A third of the fill and of the time of SparseLU's own column
      // ordering with partial pivoting.)
      if (!reuse) {
        f.lu.setPivotThreshold(0.01);
        Eigen::AMDOrdering<int> amd;
        amd(A, f.perm);
      }
      const Eigen::SparseMatrix<double> PA = symmetric_permutation(A, f.perm);
      if (!reuse) f.lu.analyzePattern(PA);
      f.lu.factorize(PA);
      if (!reuse) f.keep_pattern(A);
      return f.lu.info() == Eigen::Success;
    }
    case SparseBackend::umfpack:
      if (!reuse) {
        // (No iterative refinement in its solves: the callers refine, GMRES.)
        f.umfpack.umfpackControl()[UMFPACK_IRSTEP] = 0;
        f.umfpack.analyzePattern(A);
        if (f.umfpack.info() != Eigen::Success) return f.analyzed = false;
        f.keep_pattern(A);
      }
      f.umfpack.factorize(A);
      return f.umfpack.info() == Eigen::Success;
    case SparseBackend::klu:
      if (!reuse) {
        f.klu.analyzePattern(A);
        if (f.klu.info() != Eigen::Success) return f.analyzed = false;
        f.keep_pattern(A);
      }
      f.klu.factorize(A);
      return f.klu.info() == Eigen::Success;
  }
  return false;
}

Eigen::VectorXd PermutedLU::solve(const Eigen::VectorXd& b) const {
  switch (backend_) {
    case SparseBackend::sparse_lu: {
      const Eigen::VectorXd pb = impl_->perm.transpose() * b;
      const Eigen::VectorXd y = impl_->lu.solve(pb);
      return impl_->perm * y;
    }
    case SparseBackend::umfpack: return impl_->umfpack.solve(b);
    case SparseBackend::klu: return impl_->klu.solve(b);
  }
  return b;
}

struct StaticSolver::Impl {
  explicit Impl(SparseBackend b) : lu(b) {}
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

StaticSolver::StaticSolver(SparseBackend backend) : impl_(std::make_unique<Impl>(backend)) {}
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
    // GMRES (restarted after kRestart iterations; one preconditioner
    // application per iteration, half of BiCGSTAB's, and in these systems
    // also fewer iterations: 9 and 10 against 11 and 18 on the bench).
    Eigen::GMRES<Eigen::SparseMatrix<double>, Reference> it;
    it.set_restart(kRestart);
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
