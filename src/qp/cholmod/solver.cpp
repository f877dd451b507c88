// The CHOLMOD backend of the dual active-set iteration (qp/cholmod/solver.hpp).
#include "gpmpc/qp/cholmod/solver.hpp"

#include <cholmod.h>

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>
#include <vector>

#include "gpmpc/qp/detail/dual_active_set.hpp"
#include "gpmpc/qp/detail/dual_solver_base.hpp"

namespace gpmpc::qp::cholmod {

namespace {

using RowSparseMatrix = Eigen::SparseMatrix<double, Eigen::RowMajor, int>;

/// A CHOLMOD view (no copy) of a compressed column-major matrix; stype 1: only the upper
/// triangle is stored and read.
cholmod_sparse view_upper(SparseMatrix& M) {
  cholmod_sparse s{};
  s.nrow = static_cast<std::size_t>(M.rows());
  s.ncol = static_cast<std::size_t>(M.cols());
  s.nzmax = static_cast<std::size_t>(M.nonZeros());
  s.p = M.outerIndexPtr();
  s.i = M.innerIndexPtr();
  s.x = M.valuePtr();
  s.stype = 1;
  s.itype = CHOLMOD_INT;
  s.xtype = CHOLMOD_REAL;
  s.dtype = CHOLMOD_DOUBLE;
  s.sorted = 1;
  s.packed = 1;
  return s;
}

/// Calls f(value) for the stored entries of column j of M whose row is at most j, in storage
/// order (the upper triangle, as the solver keeps it).
template <class F>
void for_each_upper(const SparseMatrix& M, Index j, F&& f) {
  for (SparseMatrix::InnerIterator it(M, j); it; ++it)
    if (it.row() <= j) f(it.row(), it.value());
}

}  // namespace

class Solver::Impl : detail::DualSolverBase<Result> {
 public:
  Impl() {
    cholmod_start(&common_);
    common_.print = 0;  // failures come back as statuses, never as output
    // A simplicial LDLᵀ factor, whose solves are plain loops over its columns (solve_in_place):
    // CHOLMOD's own solves allocate on every call (cholmod_solve2 of CHOLMOD 3 for a
    // simplicial factor, the BLAS kernels for a supernodal one).
    common_.supernodal = CHOLMOD_SIMPLICIAL;
    common_.final_ll = 0;
  }
  ~Impl() {
    release_factor();
    cholmod_finish(&common_);
  }
  Impl(const Impl&) = delete;
  Impl& operator=(const Impl&) = delete;

  void setup(const Qp& qp, const Settings& settings) {
    qp.validate();
    settings_ = settings;
    n_ = qp.n();
    m_ = qp.m();
    copy_pattern(qp);
    release_factor();
    cholmod_sparse H = view_upper(Hup_);
    factor_ = cholmod_analyze(&H, &common_);
    if (factor_ == nullptr) throw std::runtime_error("CHOLMOD analysis failed (out of memory?)");
    const Index nc = n_ + m_;
    das_.resize(nc, n_);
    gram_.resize(n_ + 1);
    f_.setZero(n_);
    rhs_.setZero(n_);
    w_.setZero(n_);
    x_.setZero(n_);
    y_.setZero(n_);
    result_ = Result{};
    result_.x.setZero(n_);
    size_result(n_, m_);
    is_set_up_ = true;
    matrices_valid_ = vectors_valid_ = true;
    convex_ = factorize(qp);
    if (common_.status < CHOLMOD_OK)
      throw std::runtime_error("CHOLMOD factorisation failed (out of memory?)");
    update_vectors(qp);
  }

  void update(const Qp& qp, Change what) {
    if (!is_set_up_) throw std::logic_error("cholmod::Solver::update before setup");
    if (what == Change::all)
      update_matrices(qp);
    else
      update_vectors(qp);
  }

  Status solve(const ActiveSet* warm) { return run(*this, warm); }

  const Result& result() const { return result_; }
  const Settings& settings() const { return settings_; }
  void set_settings(const Settings& s) { settings_ = s; }
  Index n() const { return n_; }
  Index m() const { return m_; }

 private:
  // -- Data --------------------------------------------------------------------------------

  /// Copies the sparsity patterns and values of qp: the upper triangle of H (what CHOLMOD
  /// reads), A by columns (products A x, Aᵀy) and by rows (aⱼᵀw), and where each entry of A's
  /// column storage sits in the row storage (so that new values are copied without a
  /// conversion). Allocates.
  void copy_pattern(const Qp& qp) {
    Hup_ = qp.H.triangularView<Eigen::Upper>();
    Hup_.makeCompressed();
    A_ = qp.A;
    A_.makeCompressed();
    Arow_ = A_;
    Arow_.makeCompressed();
    row_slot_.resize(static_cast<std::size_t>(A_.nonZeros()));
    std::vector<int> next(Arow_.outerIndexPtr(), Arow_.outerIndexPtr() + m_);
    for (Index j = 0, e = 0; j < n_; ++j)
      for (SparseMatrix::InnerIterator it(A_, j); it; ++it, ++e)
        row_slot_[static_cast<std::size_t>(e)] = next[static_cast<std::size_t>(it.row())]++;
  }

  /// Whether qp's H (upper triangle) and A store exactly the entries of setup(), in order.
  /// Does not allocate.
  bool has_pattern_of_setup(const Qp& qp) const {
    if (qp.n() != n_ || qp.m() != m_) return false;
    for (Index j = 0; j < n_; ++j) {
      int e = Hup_.outerIndexPtr()[j];
      bool same = true;
      for_each_upper(qp.H, j, [&](Index row, double) {
        same = same && e < Hup_.outerIndexPtr()[j + 1] && Hup_.innerIndexPtr()[e] == row;
        ++e;
      });
      if (!same || e != Hup_.outerIndexPtr()[j + 1]) return false;
      e = A_.outerIndexPtr()[j];
      for (SparseMatrix::InnerIterator it(qp.A, j); it; ++it, ++e)
        if (e >= A_.outerIndexPtr()[j + 1] || A_.innerIndexPtr()[e] != it.row()) return false;
      if (e != A_.outerIndexPtr()[j + 1]) return false;
    }
    return true;
  }

  /// Copies the values of H and A into the storage of setup() (same pattern). No allocation.
  void copy_values(const Qp& qp) {
    double* h = Hup_.valuePtr();
    for (Index j = 0; j < n_; ++j) for_each_upper(qp.H, j, [&h](Index, double v) { *h++ = v; });
    double* a = A_.valuePtr();
    for (Index j = 0; j < n_; ++j)
      for (SparseMatrix::InnerIterator it(qp.A, j); it; ++it) *a++ = it.value();
    for (std::size_t e = 0; e < row_slot_.size(); ++e)
      Arow_.valuePtr()[row_slot_[e]] = A_.valuePtr()[e];
  }

  void update_matrices(const Qp& qp) {
    matrices_valid_ = has_pattern_of_setup(qp) && qp.has_valid_matrices() && qp.has_valid_vectors();
    vectors_valid_ = matrices_valid_;
    if (!matrices_valid_) return;
    copy_values(qp);
    convex_ = factorize(qp);
    // CHOLMOD out of memory: no factor to solve with.
    if (common_.status < CHOLMOD_OK) matrices_valid_ = vectors_valid_ = false;
    if (matrices_valid_) update_vectors(qp);
  }

  void update_vectors(const Qp& qp) {
    vectors_valid_ = qp.n() == n_ && qp.m() == m_ && qp.has_valid_vectors();
    if (!vectors_valid_) return;
    f_ = qp.f;
    constant_ = qp.constant;
    das_.lower.head(n_) = qp.lb;
    das_.lower.tail(m_) = qp.lower;
    das_.upper.head(n_) = qp.ub;
    das_.upper.tail(m_) = qp.upper;
    if (!convex_) return;  // x_u waits for a positive definite H
    x_ = -f_;
    solve_in_place(x_);
    das_.vu.head(n_) = x_;
    das_.vu.tail(m_).noalias() = A_ * x_;
  }

  // -- Factorisation and solves ------------------------------------------------------------

  /// Numeric factorisation of Hup_ on the analysis of setup(). False if H is not positive
  /// definite within settings_.definite_tolerance (as dense::Solver: the smallest pivot of the
  /// Cholesky factor against sqrt of the largest diagonal entry of H).
  bool factorize(const Qp& qp) {
    cholmod_sparse H = view_upper(Hup_);
    if (!cholmod_factorize(&H, factor_, &common_)) return false;
    if (common_.status == CHOLMOD_NOT_POSDEF) return false;
    // The solves read a simplicial LDLᵀ (what the settings of the constructor ask for).
    if (factor_->is_super || factor_->is_ll || factor_->xtype != CHOLMOD_REAL) return false;
    double max_diagonal = 0.0;
    for (Index j = 0; j < n_; ++j) max_diagonal = std::max(max_diagonal, qp.H.coeff(j, j));
    if (n_ > 0 && !(smallest_pivot() > settings_.definite_tolerance * std::sqrt(max_diagonal)))
      return false;
    declare_decoupled(qp);
    return true;
  }

  /// The smallest pivot of the factor as that of a Cholesky factor: min sqrt(D_jj) (−1 if some
  /// D_jj ≤ 0).
  double smallest_pivot() const {
    const int* p = static_cast<const int*>(factor_->p);
    const double* x = static_cast<const double*>(factor_->x);
    double smallest = infinity;
    for (Index j = 0; j < n_; ++j) {
      const double d = x[p[j]];
      smallest = std::min(smallest, d > 0.0 ? std::sqrt(d) : -1.0);
    }
    return smallest;
  }

  /// b ← H⁻¹b with the factor P H Pᵀ = L D Lᵀ (L unit lower triangular, column j holding its
  /// diagonal D_jj first): y = P b, L z = y, D w = z, Lᵀ v = w, b = Pᵀ v. O(nnz(L)), in the
  /// workspace y_; no allocation.
  void solve_in_place(VectorXd& b) {
    const int* perm = static_cast<const int*>(factor_->Perm);
    const int* p = static_cast<const int*>(factor_->p);
    const int* nz = static_cast<const int*>(factor_->nz);
    const int* row = static_cast<const int*>(factor_->i);
    const double* x = static_cast<const double*>(factor_->x);
    for (Index k = 0; k < n_; ++k) y_[k] = b[perm[k]];
    for (Index j = 0; j < n_; ++j) {
      const double yj = y_[j];
      for (int e = p[j] + 1; e < p[j] + nz[j]; ++e) y_[row[e]] -= x[e] * yj;
    }
    for (Index j = 0; j < n_; ++j) y_[j] /= x[p[j]];
    for (Index j = n_ - 1; j >= 0; --j) {
      double yj = y_[j];
      for (int e = p[j] + 1; e < p[j] + nz[j]; ++e) yj -= x[e] * y_[row[e]];
      y_[j] = yj;
    }
    for (Index k = 0; k < n_; ++k) b[perm[k]] = y_[k];
  }

  void release_factor() { cholmod_free_factor(&factor_, &common_); }

  /// Declares to the dual iteration every variable whose H column is zero off the diagonal and
  /// that at most two rows of A use (Settings::implicit_decoupled_bounds), as dense::Solver.
  void declare_decoupled(const Qp& qp) {
    das_.clear_decoupled();
    for (Index k = 0; k < n_; ++k) {
      bool coupled = false;
      double hkk = 0.0;
      for (SparseMatrix::InnerIterator it(qp.H, k); it; ++it) {
        if (it.row() == k)
          hkk = it.value();
        else
          coupled = coupled || it.value() != 0.0;
      }
      if (coupled || !(hkk > 0.0)) continue;
      Index rows[2] = {-1, -1};
      double coef[2] = {0.0, 0.0};
      int count = 0;
      for (SparseMatrix::InnerIterator it(A_, k); it && count <= 2; ++it) {
        if (it.value() == 0.0) continue;
        if (count < 2) {
          rows[count] = n_ + it.row();
          coef[count] = it.value();
        }
        ++count;
      }
      if (count <= 2) das_.add_decoupled(k, 1.0 / hkk, rows, coef, count);
    }
    das_.finish_decoupled();
  }

  // -- Constraints -------------------------------------------------------------------------

  /// āₖᵀz: z_k for a bound, row k − n of A times z for a general row.
  double value_at(Index k, const VectorXd& z) const {
    if (k < n_) return z[k];
    double s = 0.0;
    for (RowSparseMatrix::InnerIterator it(Arow_, k - n_); it; ++it) s += it.value() * z[it.col()];
    return s;
  }

  /// g += y·āₖ.
  void add_constraint(Index k, double y, VectorXd& g) const {
    if (k < n_) {
      g[k] += y;
      return;
    }
    for (RowSparseMatrix::InnerIterator it(Arow_, k - n_); it; ++it) g[it.col()] += y * it.value();
  }

  friend class detail::DualActiveSet;  // calls the backend functions below

  // Backend of the dual iteration (qp/detail/dual_active_set.hpp). A Gram column is one solve
  // w = H⁻¹āₖ and the values of the active constraints at w; the active set's Gram matrix is
  // kept (gram_), as in the Riccati solver, since there is no precomputed one to read.
  void gram_column(Index k, VectorXd& col, double& gkk) {
    w_.setZero();
    add_constraint(k, 1.0, w_);
    solve_in_place(w_);
    for (Index c = 0; c < das_.size(); ++c) col[c] = value_at(das_.active(c), w_);
    gkk = value_at(k, w_);
  }
  double gram(Index t, Index c) const { return gram_(t, c); }
  void appended(Index q, const VectorXd& col, double gkk) { gram_.append(q, col, gkk); }
  void removed(Index r, Index q) { gram_.remove(r, q); }

  /// v = Ā x(λ) for the active set without the bounds held implicitly (the iteration moves
  /// those): one solve and one product with A (none at λ = 0).
  void constraint_values(VectorXd& v) {
    if (das_.size() == 0) {
      v = das_.vu;
      return;
    }
    x_ = f_;
    for (Index c = 0; c < das_.size(); ++c)
      add_constraint(das_.active(c), das_.signed_multiplier(c), x_);
    solve_in_place(x_);
    x_ = -x_;
    v.head(n_) = x_;
    v.tail(m_).noalias() = A_ * x_;
  }

  /// x = −H⁻¹(f + Āᵀy) for the current λ, y the signed multipliers (with the implicit ones).
  void primal() {
    write_multipliers();
    Result& r = result_;
    rhs_ = f_ + r.y_bounds;
    rhs_.noalias() += A_.transpose() * r.y_rows;
    r.x = -rhs_;
    solve_in_place(r.x);
  }

  double constraint_value(Index k) const { return value_at(k, result_.x); }

  // -- Result ------------------------------------------------------------------------------

  friend class detail::DualSolverBase<Result>;  // calls finish()

  /// The rest of the result after the iteration: x from one solve, refined on the active
  /// equalities, and the objective.
  void finish() {
    Result& r = result_;
    primal();
    das_.refine(*this, settings_);
    // H x = −(f + Āᵀy), so ½xᵀHx = −½xᵀ(f + Āᵀy): no product with H needed.
    r.objective = -0.5 * r.x.dot(rhs_) + f_.dot(r.x) + constant_;
  }

  Index n_ = 0, m_ = 0;
  SparseMatrix Hup_;           ///< upper triangle of H, the storage CHOLMOD factorises
  SparseMatrix A_;             ///< A by columns
  RowSparseMatrix Arow_;       ///< A by rows
  std::vector<int> row_slot_;  ///< entry e of A_'s storage is entry row_slot_[e] of Arow_'s
  cholmod_common common_{};
  cholmod_factor* factor_ = nullptr;  ///< simplicial LDLᵀ of P H Pᵀ
  VectorXd y_;                        ///< n, workspace of solve_in_place()
  VectorXd f_;
  double constant_ = 0.0;
  VectorXd rhs_;             ///< n, f + Āᵀy of the last primal()
  VectorXd w_;               ///< n, H⁻¹āₖ of the last Gram column
  VectorXd x_;               ///< n, x(λ) of the last constraint_values(), and x_u
  detail::ActiveGram gram_;  ///< Gram matrix of the active set
};

Solver::Solver() : impl_(std::make_unique<Impl>()) {}
Solver::Solver(const Qp& qp, const Settings& settings) : Solver() { setup(qp, settings); }
Solver::~Solver() = default;
Solver::Solver(Solver&&) noexcept = default;
Solver& Solver::operator=(Solver&&) noexcept = default;

void Solver::setup(const Qp& qp, const Settings& settings) { impl_->setup(qp, settings); }
void Solver::update(const Qp& qp, Change what) { impl_->update(qp, what); }
Status Solver::solve() { return impl_->solve(nullptr); }
Status Solver::solve(const ActiveSet& warm) { return impl_->solve(&warm); }
const Result& Solver::result() const { return impl_->result(); }
const Settings& Solver::settings() const { return impl_->settings(); }
void Solver::set_settings(const Settings& s) { impl_->set_settings(s); }
Index Solver::n() const { return impl_->n(); }
Index Solver::m() const { return impl_->m(); }

}  // namespace gpmpc::qp::cholmod
