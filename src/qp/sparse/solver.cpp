// The Riccati-based dual active-set solver (qp/sparse/solver.hpp): the backend of the dual
// iteration whose products with H⁻¹ are Riccati solves on the stages.
#include "gpmpc/qp/sparse/solver.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace gpmpc::qp::sparse {

void Solver::setup(const StageQp& qp, const Settings& settings) {
  qp.validate();
  if (qp.has_soft_rows())
    throw std::invalid_argument(
        "sparse solver: soft rows are solved through RiccatiSolver (qp/soft_lifting.hpp)");
  settings_ = settings;
  qp_ = qp;
  map_.setup(qp_);
  nx_ = qp.nx;
  nu_ = qp.nu;
  N_ = qp.horizon();
  n_ = N_ * nu_;
  nc_ = map_.size();
  const std::size_t Ns = static_cast<std::size_t>(N_);
  P_.assign(Ns + 1, MatrixXd::Zero(nx_, nx_));
  K_.assign(Ns, MatrixXd::Zero(nu_, nx_));
  Sbar_.assign(Ns, MatrixXd::Zero(nu_, nx_));
  // A computed prototype: LLT(size) leaves its info flag uninitialised, and copying it reads it.
  llt_.assign(Ns, Eigen::LLT<MatrixXd>(MatrixXd::Identity(nu_, nu_)));
  Acl_.assign(Ns, MatrixXd::Zero(nx_, nx_));
  Lb_.assign(Ns, MatrixXd::Zero(nu_, nx_));
  Rinv_.assign(Ns, MatrixXd::Zero(nu_, nu_));
  Pc_.setZero(nx_, N_);
  BtP_.resize(nu_, nx_);
  AtP_.resize(nx_, nx_);
  Rbar_.resize(nu_, nu_);
  Pt_.resize(nx_, nx_);
  Linv_.resize(nu_, nu_);
  p_.resize(nx_);
  pbar_.resize(nx_);
  tu_.resize(nu_);
  tx_.resize(nx_);
  gx_.resize(nx_);
  gu_.resize(nu_);
  kk_.setZero(nu_, N_);
  X_.setZero(nx_, N_ + 1);
  U_.setZero(nu_, N_);
  Xh_.setZero(nx_, N_ + 1);
  Uh_.setZero(nu_, N_);
  GX_.setZero(nx_, N_ + 1);
  GU_.setZero(nu_, N_);
  gram_.resize(n_ + 1);
  das_.resize(nc_, n_);
  first_row_.assign(Ns + 1, -1);
  for (Index k = nc_ - 1; k >= map_.bounds(); --k)
    if (map_[k].kind == Kind::polytope) first_row_[static_cast<std::size_t>(map_[k].stage)] = k;
  result_ = Result{};
  result_.u.setZero(nu_, N_);
  result_.x.setZero(nx_, N_ + 1);
  size_result(map_.bounds(), map_.rows());
  is_set_up_ = true;
  matrices_valid_ = vectors_valid_ = true;
  convex_ = factorize();
  if (convex_) refresh_vectors();
}

void Solver::update(const StageQp& qp, Change what) {
  if (!is_set_up_) throw std::logic_error("sparse::Solver::update before setup");
  const bool valid = map_.has_structure_of_setup(qp) && !qp.has_soft_rows() &&
                     (what == Change::all ? qp.is_valid() : vectors_valid(qp));
  vectors_valid_ = valid;
  if (what == Change::all) matrices_valid_ = valid;
  if (!valid) return;
  if (what == Change::all) {
    qp_ = qp;  // same sizes: Eigen assignments reuse the storage
    convex_ = factorize();
  } else {
    qp_.copy_vectors_from(qp);
  }
  if (convex_) refresh_vectors();  // the vectors' solves wait for a definite factorisation
}

Status Solver::solve() { return run(*this, nullptr); }

Status Solver::solve(const ActiveSet& warm) { return run(*this, &warm); }

bool Solver::vectors_valid(const StageQp& qp) const {
  auto bad = [](const VectorXd& v, Index n, bool inf_ok) {
    if (v.size() != n) return true;
    for (Index k = 0; k < n; ++k)
      if (std::isnan(v[k]) || (!inf_ok && std::isinf(v[k]))) return true;
    return false;
  };
  bool wrong = bad(qp.x0, nx_, false) || bad(qp.terminal.q, nx_, false) ||
               bad(qp.terminal.lower, qp.terminal.D.rows(), true) ||
               bad(qp.terminal.upper, qp.terminal.D.rows(), true) ||
               bad(qp.terminal.x_lower, nx_, true) || bad(qp.terminal.x_upper, nx_, true);
  for (Index i = 0; i < N_ && !wrong; ++i) {
    const Stage& s = qp.stages[static_cast<std::size_t>(i)];
    const Index nc = s.D.rows();
    wrong = bad(s.c, nx_, false) || bad(s.q, nx_, false) || bad(s.r, nu_, false) ||
            bad(s.lower, nc, true) || bad(s.upper, nc, true) || bad(s.u_lower, nu_, true) ||
            bad(s.u_upper, nu_, true) || bad(s.x_lower, nx_, true) || bad(s.x_upper, nx_, true);
  }
  return !wrong;
}

bool Solver::factorize() {
  P_[static_cast<std::size_t>(N_)] = qp_.terminal.Q;
  for (Index i = N_ - 1; i >= 0; --i) {
    const std::size_t is = static_cast<std::size_t>(i);
    const Stage& s = stage(i);
    const MatrixXd& Pn = P_[is + 1];
    BtP_.noalias() = s.B.transpose().lazyProduct(Pn);
    Rbar_ = s.R;
    Rbar_.noalias() += BtP_.lazyProduct(s.B);
    Sbar_[is].noalias() = BtP_.lazyProduct(s.A);
    if (s.S.size() != 0) Sbar_[is] += s.S;
    llt_[is].compute(Rbar_);
    if (llt_[is].info() != Eigen::Success ||
        !(llt_[is].matrixLLT().diagonal().minCoeff() >
          settings_.definite_tolerance * std::sqrt(std::max(Rbar_.diagonal().maxCoeff(), 0.0))))
      return false;
    // The solves use the closed loop A + BK, −R̄⁻¹Bᵀ and −R̄⁻¹: fewer products per stage.
    negative_inverse(llt_[is].matrixLLT(), Rinv_[is]);
    K_[is].noalias() = Rinv_[is].lazyProduct(Sbar_[is]);
    AtP_.noalias() = s.A.transpose().lazyProduct(Pn);
    P_[is] = s.Q;
    P_[is].noalias() += AtP_.lazyProduct(s.A);
    P_[is].noalias() += Sbar_[is].transpose().lazyProduct(K_[is]);
    Pt_ = P_[is].transpose();
    P_[is] = 0.5 * (P_[is] + Pt_);
    Acl_[is] = s.A;
    Acl_[is].noalias() += s.B.lazyProduct(K_[is]);
    Lb_[is].noalias() = Rinv_[is].lazyProduct(s.B.transpose());
  }
  declare_decoupled();
  return true;
}

void Solver::declare_decoupled() {
  das_.clear_decoupled();
  for (Index i = 0; i < N_; ++i) {
    const Stage& s = stage(i);
    const Index first = first_row_[static_cast<std::size_t>(i)];
    for (Index c = 0; c < nu_; ++c) {
      bool coupled = !s.B.col(c).isZero(0.0) || (s.S.size() != 0 && !s.S.row(c).isZero(0.0));
      for (Index j = 0; j < nu_ && !coupled; ++j) coupled = j != c && s.R(c, j) != 0.0;
      if (coupled) continue;
      Index rows[2] = {-1, -1};
      double coef[2] = {0.0, 0.0};
      int count = 0;
      for (Index r = 0; r < s.E.rows() && count <= 2; ++r) {
        if (s.E(r, c) == 0.0) continue;
        if (count < 2) {
          rows[count] = first + r;
          coef[count] = s.E(r, c);
        }
        ++count;
      }
      if (count <= 2)
        das_.add_decoupled(i * nu_ + c, -Rinv_[static_cast<std::size_t>(i)](c, c), rows, coef,
                           count);
    }
  }
  das_.finish_decoupled();
}

void Solver::negative_inverse(const MatrixXd& L, MatrixXd& out) {
  Linv_.setZero();
  for (Index j = 0; j < nu_; ++j) {
    Linv_(j, j) = 1.0 / L(j, j);
    for (Index r = j + 1; r < nu_; ++r) {
      double t = 0.0;
      for (Index k = j; k < r; ++k) t += L(r, k) * Linv_(k, j);
      Linv_(r, j) = -t / L(r, r);
    }
  }
  out.noalias() = -(Linv_.transpose().lazyProduct(Linv_));
}

void Solver::solve_full() {
  p_ = GX_.col(N_);
  for (Index i = N_ - 1; i >= 0; --i) {
    const std::size_t is = static_cast<std::size_t>(i);
    pbar_ = p_ + Pc_.col(i);
    kk_.col(i).noalias() = Rinv_[is].lazyProduct(GU_.col(i));
    kk_.col(i).noalias() += Lb_[is].lazyProduct(pbar_);
    p_ = GX_.col(i);
    p_.noalias() += Acl_[is].transpose().lazyProduct(pbar_);
    p_.noalias() += K_[is].transpose().lazyProduct(GU_.col(i));
  }
  X_.col(0) = qp_.x0;
  for (Index i = 0; i < N_; ++i) {
    const Stage& s = stage(i);
    U_.col(i) = kk_.col(i);
    U_.col(i).noalias() += K_[static_cast<std::size_t>(i)].lazyProduct(X_.col(i));
    X_.col(i + 1) = s.c;
    X_.col(i + 1).noalias() += s.A.lazyProduct(X_.col(i));
    X_.col(i + 1).noalias() += s.B.lazyProduct(U_.col(i));
  }
}

void Solver::solve_unit(Index k) {
  const Index j = map_[k].stage;
  map_.stage_gradient(qp_, k, -1.0, gx_, gu_);
  Index start = N_ - 1;
  if (j == N_) {
    p_ = gx_;
  } else {
    const std::size_t js = static_cast<std::size_t>(j);
    kk_.col(j).noalias() = Rinv_[js].lazyProduct(gu_);
    p_ = gx_;
    p_.noalias() += K_[js].transpose().lazyProduct(gu_);
    start = j - 1;
  }
  for (Index i = start; i >= 0; --i) {
    const std::size_t is = static_cast<std::size_t>(i);
    kk_.col(i).noalias() = Lb_[is].lazyProduct(p_);
    pbar_ = p_;
    p_.noalias() = Acl_[is].transpose().lazyProduct(pbar_);
  }
  Xh_.col(0).setZero();
  for (Index i = 0; i < N_; ++i) {
    const Stage& s = stage(i);
    if (i <= j)
      Uh_.col(i) = kk_.col(i);
    else
      Uh_.col(i).setZero();
    Uh_.col(i).noalias() += K_[static_cast<std::size_t>(i)].lazyProduct(Xh_.col(i));
    Xh_.col(i + 1).noalias() = s.A.lazyProduct(Xh_.col(i));
    Xh_.col(i + 1).noalias() += s.B.lazyProduct(Uh_.col(i));
  }
}

void Solver::refresh_vectors() {
  for (Index i = 0; i < N_; ++i)
    Pc_.col(i).noalias() = P_[static_cast<std::size_t>(i + 1)].lazyProduct(stage(i).c);
  map_.read_bounds(qp_, das_.lower, das_.upper);
  gradient_from_multipliers(false);
  solve_full();
  for (Index k = 0; k < nc_; ++k) das_.vu[k] = map_.value(qp_, k, X_, U_);
}

void Solver::gradient_from_multipliers(bool with_active, bool with_implicit) {
  for (Index i = 0; i < N_; ++i) {
    GX_.col(i) = stage(i).q;
    GU_.col(i) = stage(i).r;
  }
  GX_.col(N_) = qp_.terminal.q;
  if (!with_active) return;
  for (Index c = 0; c < das_.size(); ++c)
    map_.add_gradient(qp_, das_.active(c), das_.signed_multiplier(c), GX_, GU_);
  if (with_implicit)
    das_.for_each_implicit(
        [this](Index k, Side, double y) { GU_(map_[k].index, map_[k].stage) += y; });
}

void Solver::gram_column(Index k, VectorXd& col, double& gkk) {
  solve_unit(k);
  for (Index c = 0; c < das_.size(); ++c) col[c] = map_.value(qp_, das_.active(c), Xh_, Uh_);
  gkk = map_.value(qp_, k, Xh_, Uh_);
}

void Solver::constraint_values(VectorXd& v) {
  if (das_.size() == 0) {
    gradient_from_multipliers(false);
    solve_full();
    v = das_.vu;
    return;
  }
  gradient_from_multipliers(true, /*with_implicit=*/false);
  solve_full();
  for (Index k = 0; k < nc_; ++k) v[k] = map_.value(qp_, k, X_, U_);
}

void Solver::primal() {
  gradient_from_multipliers(true);
  solve_full();
}

void Solver::finish() {
  Result& r = result_;
  // The values of the iteration leave out the bounds held implicitly.
  if (!das_.values_current() || das_.uses_decoupled()) primal();
  das_.refine(*this, settings_);
  write_multipliers();
  r.u = U_;
  r.x = X_;
  r.objective = objective();
}

double Solver::objective() {
  double J = 0.0;
  for (Index i = 0; i < N_; ++i) {
    const Stage& s = stage(i);
    tx_.noalias() = s.Q.lazyProduct(X_.col(i));
    tu_.noalias() = s.R.lazyProduct(U_.col(i));
    J += 0.5 * X_.col(i).dot(tx_) + s.q.dot(X_.col(i)) + 0.5 * U_.col(i).dot(tu_) +
         s.r.dot(U_.col(i));
    if (s.S.size() != 0) {
      tu_.noalias() = s.S.lazyProduct(X_.col(i));
      J += U_.col(i).dot(tu_);
    }
  }
  tx_.noalias() = qp_.terminal.Q.lazyProduct(X_.col(N_));
  return J + 0.5 * X_.col(N_).dot(tx_) + qp_.terminal.q.dot(X_.col(N_));
}

}  // namespace gpmpc::qp::sparse
