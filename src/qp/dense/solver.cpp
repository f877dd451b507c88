// The dense dual active-set solver (qp/dense/solver.hpp): the backend of the dual iteration
// that reads the Gram entries from the precomputed Ā H⁻¹ Āᵀ.
#include "gpmpc/qp/dense/solver.hpp"

#include <cmath>
#include <stdexcept>

namespace gpmpc::qp::dense {

void Solver::setup(const Qp& qp, const Settings& settings) {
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
  size_result(n_, m_);
  is_set_up_ = true;
  update_vectors(qp);
}

void Solver::update(const Qp& qp, Change what) {
  if (!is_set_up_) throw std::logic_error("dense::Solver::update before setup");
  if (what == Change::all)
    update_matrices(qp);
  else
    update_vectors(qp);
}

Status Solver::solve() { return run(*this, nullptr); }

Status Solver::solve(const ActiveSet& warm) { return run(*this, &warm); }

void Solver::update_matrices(const Qp& qp) {
  matrices_valid_ =
      qp.n() == n_ && qp.m() == m_ && qp.has_valid_matrices() && qp.has_valid_vectors();
  if (!matrices_valid_) return;
  H_ = qp.H;
  A_ = qp.A;
  convex_ = factorize();
  update_vectors(qp);
}

void Solver::update_vectors(const Qp& qp) {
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

void Solver::gram_column(Index k, VectorXd& col, double& gkk) const {
  for (Index c = 0; c < das_.size(); ++c) col[c] = G_(das_.active(c), k);
  gkk = G_(k, k);
}

bool Solver::factorize() {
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

void Solver::declare_decoupled() {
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

void Solver::constraint_values(VectorXd& v) const {
  v = das_.vu;
  for (Index c = 0; c < das_.size(); ++c)
    v.noalias() -= das_.signed_multiplier(c) * G_.col(das_.active(c));
}

void Solver::primal() {
  write_multipliers();
  Result& r = result_;
  rhs_ = f_ + r.y_bounds;
  rhs_.noalias() += A_.transpose() * r.y_rows;
  r.x = -rhs_;
  llt_.solveInPlace(r.x);
}

double Solver::constraint_value(Index k) const {
  return k < n_ ? result_.x[k] : A_.row(k - n_).dot(result_.x);
}

void Solver::finish() {
  Result& r = result_;
  primal();
  das_.refine(*this, settings_);
  // H x = −(f + Āᵀy), so ½xᵀHx = −½xᵀ(f + Āᵀy): no product with H needed.
  r.objective = -0.5 * r.x.dot(rhs_) + f_.dot(r.x) + constant_;
}

}  // namespace gpmpc::qp::dense
