/// \file
/// Dense dual active-set QP solver (Goldfarb–Idnani, in the DAQP form of Arnström, Bemporad
/// and Axehill 2022: the active set is factorised as LDLᵀ of its Gram matrix in the H⁻¹ metric,
/// updated row by row when a constraint enters or leaves).
///
/// Problem (dense::Qp): min ½xᵀHx + fᵀx s.t. lower ≤ A x ≤ upper, lb ≤ x ≤ ub, H ≻ 0 (an H
/// that is not positive definite is reported as Status::not_convex, never thrown).
///
/// Why this form: with the Gram matrix G = Ā H⁻¹ Āᵀ of all n + m constraints (Ā = [I; A])
/// precomputed once per (H, A), an iteration costs O(q·(n + m) + q²) for q active constraints
/// instead of the O(n²) of a factor-of-H update, and a change of f or of the bounds costs one
/// solve with the Cholesky factor of H. The price is (n + m)² doubles of memory, which suits
/// condensed MPC problems (n = Np·nu of a few hundred).
///
/// Algorithm, with signed constraints ãₖ = sₖ āₖ (sₖ = +1 upper, −1 lower) and λ ≥ 0:
///   x(λ) = x_u − H⁻¹ Σ ãₖ λₖ,  x_u = −H⁻¹ f.  Start from λ = 0 on a (warm) active set W.
///   repeat: solve G̃_W λ* = d̃_W (the active constraints hold with equality);
///     if λ* ≥ 0: λ = λ*; add the most violated constraint (none: optimal);
///     else: step λ toward λ* until a multiplier hits 0, drop that constraint.
///   Adding a constraint linearly dependent on W (zero pivot) moves λ along the null-space
///   direction p (G̃ p = 0, x unchanged) until an active multiplier hits 0 and drops it; if no
///   multiplier blocks, the dual is unbounded and the primal is infeasible.
///   An equality (lower = upper: an equality row, a fixed variable) keeps a multiplier of either
///   sign once active and is never dropped, so a warm start with it at the "wrong" side costs
///   nothing.
#pragma once

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <vector>

#include "gpmpc/qp/common.hpp"
#include "gpmpc/qp/dense/model.hpp"
#include "gpmpc/qp/dense/results.hpp"
#include "gpmpc/qp/detail/dual_active_set.hpp"

namespace gpmpc::qp::dense {

/// Dense dual active-set solver. setup() allocates and factorises; update() and solve()
/// neither allocate nor throw (after setup): data they cannot
/// take come back as the status of the next solve (invalid_data, not_convex).
///
/// Constraint indices inside the solver: k ∈ [0, n) is the bound on x_k, k ∈ [n, n + m) the
/// general row k − n.
class Solver {
 public:
  Solver() = default;
  /// Same as setup(qp, settings).
  explicit Solver(const Qp& qp, const Settings& settings = {}) { setup(qp, settings); }

  /// Validates the problem, factorises H (Cholesky), builds the Gram matrix of all constraints
  /// and sizes every workspace for n variables, m rows. An H that is not positive definite
  /// is not an error here: solve() returns not_convex until an update brings one that is.
  /// \throws std::invalid_argument for bad sizes, NaN or an asymmetric H.
  void setup(const Qp& qp, const Settings& settings = {}) {
    qp.validate();
    settings_ = settings;
    n_ = qp.n();
    m_ = qp.m();
    const Index nc = n_ + m_;
    H_ = qp.H;
    A_ = qp.A;
    W_.resize(n_, nc);
    G_.resize(nc, nc);
    is_set_up_ = false;
    matrices_valid_ = vectors_valid_ = true;
    das_.resize(nc, n_);
    convex_ = factorize();

    f_.resize(n_);
    xu_.resize(n_);
    rhs_.setZero(n_);
    result_ = Result{};
    result_.x.setZero(n_);
    result_.y_bounds.setZero(n_);
    result_.y_rows.setZero(m_);
    result_.active.bounds.assign(static_cast<std::size_t>(n_), Side::inactive);
    result_.active.rows.assign(static_cast<std::size_t>(m_), Side::inactive);
    is_set_up_ = true;
    update_vectors(qp);
  }

  /// Takes new data of the sizes given to setup(). Neither allocates nor throws; the
  /// warm-start active set of the last solve stays usable. Like sparse::Solver::update(), the
  /// solver keeps its own copy of what it takes (the caller's qp may change afterwards).
  ///  - Change::vectors: f, lower, upper, lb, ub and constant; H and A must be those last
  ///    taken (not checked: that would cost as much as the update). One Cholesky solve and
  ///    one product with A.
  ///  - Change::all: also H and A, refactorised in the storage of setup() (for A(p) and B(p)
  ///    that change every LPV iteration).
  /// Data of other sizes, with a NaN or an asymmetric H are not taken: the solves return
  /// invalid_data until an update is taken (a Change::all one if the refused update was
  /// Change::all, whose vectors were meant for the refused matrices). An H that is not
  /// positive definite is taken (the solves return not_convex).
  /// \throws std::logic_error before setup().
  void update(const Qp& qp, Change what) {
    if (!is_set_up_) throw std::logic_error("dense::Solver::update before setup");
    if (what == Change::all)
      update_matrices(qp);
    else
      update_vectors(qp);
  }

  /// Cold solve from the empty active set. Does not allocate.
  Status solve() { return run(nullptr); }

  /// Warm solve starting from `warm` (e.g. the previous result's active set): its entries
  /// whose bound is finite and that are linearly independent of the earlier ones are
  /// factorised first; wrong guesses are dropped by the iterations. A dual method needs no
  /// primal starting point. Does not allocate. An active set whose sizes are not n and m
  /// gives invalid_data.
  Status solve(const ActiveSet& warm) {
    if (static_cast<Index>(warm.bounds.size()) != n_ || static_cast<Index>(warm.rows.size()) != m_)
      return is_set_up_ ? refuse(Status::invalid_data) : refuse(Status::not_set_up);
    return run(&warm);
  }

  /// Result of the last solve.
  const Result& result() const { return result_; }
  const Settings& settings() const { return settings_; }
  /// Changes the settings without a new setup.
  void set_settings(const Settings& s) { settings_ = s; }
  Index n() const { return n_; }
  Index m() const { return m_; }

 private:
  // update(qp, Change::all).
  void update_matrices(const Qp& qp) {
    matrices_valid_ =
        qp.n() == n_ && qp.m() == m_ && qp.has_valid_matrices() && qp.has_valid_vectors();
    if (!matrices_valid_) return;
    H_ = qp.H;
    A_ = qp.A;
    convex_ = factorize();
    update_vectors(qp);
  }

  // update(qp, Change::vectors), also the last part of setup() and of update_matrices().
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
    xu_ = -f_;
    llt_.solveInPlace(xu_);
    das_.vu.head(n_) = xu_;
    das_.vu.tail(m_).noalias() = A_ * xu_;
  }

  friend class detail::DualActiveSet;  // calls the backend functions below

  // Backend of the dual iteration (qp/detail/dual_active_set.hpp): Gram entries are read from
  // the precomputed G.
  void gram_column(Index k, VectorXd& col, double& gkk) const {
    for (Index c = 0; c < das_.size(); ++c) col[c] = G_(das_.active(c), k);
    gkk = G_(k, k);
  }
  double gram(Index t, Index c) const { return G_(das_.active(t), das_.active(c)); }
  void appended(Index, const VectorXd&, double) const {}
  void removed(Index, Index) const {}

  /// Cholesky factor of H_ and the Gram matrix G = Ā H⁻¹ Āᵀ of A_, in storage sized by setup().
  /// False (G not built) if H_ is not positive definite within settings_.definite_tolerance.
  bool factorize() {
    llt_.compute(H_);
    if (llt_.info() != Eigen::Success ||
        (n_ > 0 && !(llt_.matrixLLT().diagonal().minCoeff() >
                     settings_.definite_tolerance * std::sqrt(H_.diagonal().maxCoeff()))))
      return false;
    // G = Ā H⁻¹ Āᵀ = WᵀW with W = L⁻¹ Āᵀ; the rank update keeps G exactly symmetric.
    W_.leftCols(n_).setIdentity();
    W_.rightCols(m_) = A_.transpose();
    llt_.matrixL().solveInPlace(W_);
    G_.setZero();
    G_.selfadjointView<Eigen::Lower>().rankUpdate(W_.transpose());
    G_.triangularView<Eigen::StrictlyUpper>() = G_.transpose();
    declare_decoupled();
    return true;
  }

  /// Declares to the dual iteration every variable whose H row is zero off the diagonal and
  /// that at most two rows of A use (Settings::implicit_decoupled_bounds). O(n(n + m)).
  void declare_decoupled() {
    das_.clear_decoupled();
    for (Index k = 0; k < n_; ++k) {
      bool coupled = false;
      for (Index j = 0; j < n_ && !coupled; ++j) coupled = j != k && H_(j, k) != 0.0;
      if (coupled) continue;
      Index rows[2] = {-1, -1};
      double coef[2] = {0.0, 0.0};
      int count = 0;
      for (Index i = 0; i < m_ && count <= 2; ++i) {
        if (A_(i, k) == 0.0) continue;
        if (count < 2) {
          rows[count] = n_ + i;
          coef[count] = A_(i, k);
        }
        ++count;
      }
      if (count <= 2) das_.add_decoupled(k, G_(k, k), rows, coef, count);
    }
    das_.finish_decoupled();
  }

  /// v = Ā x(λ) for the current λ, O(q·(n + m)): a combination of Gram columns.
  void constraint_values(VectorXd& v) const {
    v = das_.vu;
    for (Index c = 0; c < das_.size(); ++c)
      v.noalias() -= das_.signed_multiplier(c) * G_.col(das_.active(c));
  }

  /// x = −H⁻¹(f + Āᵀy) for the current λ, y the signed multipliers.
  void primal() {
    Result& r = result_;
    r.y_bounds.setZero();
    r.y_rows.setZero();
    for (Index c = 0; c < das_.size(); ++c) {
      const Index k = das_.active(c);
      const double y = das_.signed_multiplier(c);
      if (k < n_)
        r.y_bounds[k] = y;
      else
        r.y_rows[k - n_] = y;
    }
    das_.for_each_implicit([&r](Index k, Side, double y) { r.y_bounds[k] = y; });
    rhs_ = f_ + r.y_bounds;
    rhs_.noalias() += A_.transpose() * r.y_rows;
    r.x = -rhs_;
    llt_.solveInPlace(r.x);
  }

  /// aₖᵀx at the result's x.
  double constraint_value(Index k) const {
    return k < n_ ? result_.x[k] : A_.row(k - n_).dot(result_.x);
  }

  Status run(const ActiveSet* warm) {
    if (!is_set_up_) return refuse(Status::not_set_up);
    if (!matrices_valid_ || !vectors_valid_) return refuse(Status::invalid_data);
    if (!convex_) return refuse(Status::not_convex);
    const Status status = das_.run(*this, warm, settings_);
    finish(status);
    return status;
  }

  /// A solve that did not run: the result keeps its x and multipliers, with `status` and no
  /// iteration.
  Status refuse(Status status) {
    result_.status = status;
    result_.iterations = 0;
    return status;
  }

  /// Fills the result from the active set and λ; x is recomputed from the Cholesky factor
  /// (more accurate than accumulating Gram columns), then refined on the active equalities.
  void finish(Status status) {
    Result& r = result_;
    r.status = status;
    r.iterations = das_.iterations();
    das_.write_active_set(r.active);
    primal();
    das_.refine(*this, settings_);
    // H x = −(f + Āᵀy), so ½xᵀHx = −½xᵀ(f + Āᵀy): no product with H needed.
    r.objective = -0.5 * r.x.dot(rhs_) + f_.dot(r.x) + constant_;
  }

  Settings settings_;
  Index n_ = 0, m_ = 0;
  bool is_set_up_ = false;
  // Whether the last matrices and the last vectors offered were taken: refused matrices stay
  // refused (the vectors were meant for them) until a Change::all update is taken.
  bool matrices_valid_ = true, vectors_valid_ = true;
  bool convex_ = true;  ///< H_ is positive definite (llt_, G_ and x_u are valid)
  MatrixXd H_, A_;
  Eigen::LLT<MatrixXd> llt_;
  MatrixXd G_;  ///< (n+m)², Gram matrix Ā H⁻¹ Āᵀ.
  MatrixXd W_;  ///< n × (n+m), L⁻¹ Āᵀ (workspace of factorize()).
  VectorXd f_;  ///< n
  double constant_ = 0.0;
  VectorXd xu_;                ///< n, unconstrained minimiser −H⁻¹ f.
  VectorXd rhs_;               ///< n, f + Āᵀy of the last primal().
  detail::DualActiveSet das_;  ///< bounds of all n + m constraints, active set, iteration
  Result result_;
};

}  // namespace gpmpc::qp::dense
