// The lifting of soft rows into a hard stage QP (qp/soft_lifting.hpp).
#include "gpmpc/qp/soft_lifting.hpp"

#include <algorithm>

namespace gpmpc::qp {

void SoftLifting::setup(const StageQp& qp) {
  qp.validate();
  active_ = qp.has_soft_rows();
  if (!active_) return;
  nx_ = qp.nx;
  nu_ = qp.nu;
  N_ = qp.horizon();
  hard_.assign(std::size_t(N_ + 1), {});
  soft_.assign(std::size_t(N_ + 1), {});
  ns_ = 0;
  slack_count_ = 0;
  for (Index i = 0; i <= N_; ++i) {
    const VectorXd& l = i < N_ ? stage(qp, i).soft_linear : qp.terminal.soft_linear;
    const VectorXd& q = i < N_ ? stage(qp, i).soft_quadratic : qp.terminal.soft_quadratic;
    const Index nc = i < N_ ? stage(qp, i).D.rows() : qp.terminal.D.rows();
    for (Index j = 0; j < nc; ++j)
      (is_soft_row(l, q, j) ? soft_[std::size_t(i)] : hard_[std::size_t(i)]).push_back(j);
    ns_ = std::max(ns_, Index(soft_[std::size_t(i)].size()));
    slack_count_ += Index(soft_[std::size_t(i)].size());
  }
  nc_.resize(std::size_t(N_ + 1));
  for (Index i = 0; i <= N_; ++i)
    nc_[std::size_t(i)] = i < N_ ? stage(qp, i).D.rows() : qp.terminal.D.rows();
  const Index nw = nu_ + ns_;
  lifted_ = StageQp::sized(nx_, nw, N_);
  for (Index l = 0; l < N_; ++l) {
    Stage& s = lifted_.stages[std::size_t(l)];
    const Index rows = Index(hard_[std::size_t(l)].size() + 2 * soft_[std::size_t(l + 1)].size());
    s.D.setZero(rows, nx_);
    s.E.setZero(rows, nw);
    s.lower.setConstant(rows, -infinity);
    s.upper.setConstant(rows, infinity);
    if (stage(qp, l).S.size() != 0) s.S.setZero(nw, nx_);
  }
  const Index rows_n = Index(hard_[std::size_t(N_)].size());
  lifted_.terminal.D.setZero(rows_n, nx_);
  lifted_.terminal.lower.setConstant(rows_n, -infinity);
  lifted_.terminal.upper.setConstant(rows_n, infinity);
  fill_matrices(qp);
  fill_vectors(qp);
}

bool SoftLifting::update(const StageQp& qp, Change what) {
  if (!active_ || !has_pattern_of_setup(qp) || !qp.is_valid()) return false;
  if (what == Change::all) fill_matrices(qp);
  fill_vectors(qp);
  return true;
}

double SoftLifting::recover(const Eigen::Ref<const VectorXd>& lifted_u, VectorXd& u,
                            VectorXd& slack) const {
  const Index nw = nu_ + ns_;
  u.resize(N_ * nu_);
  slack.resize(slack_count_);
  for (Index l = 0; l < N_; ++l) u.segment(l * nu_, nu_) = lifted_u.segment(l * nw, nu_);
  Index k = 0;
  double largest = 0;
  for (Index i = 1; i <= N_; ++i)
    for (std::size_t t = 0; t < soft_[std::size_t(i)].size(); ++t, ++k) {
      slack[k] = std::max(0.0, lifted_u[(i - 1) * nw + nu_ + Index(t)]);
      largest = std::max(largest, slack[k]);
    }
  return largest;
}

bool SoftLifting::has_pattern_of_setup(const StageQp& qp) const {
  if (qp.nx != nx_ || qp.nu != nu_ || qp.horizon() != N_) return false;
  for (Index i = 0; i <= N_; ++i) {
    const VectorXd& l = i < N_ ? stage(qp, i).soft_linear : qp.terminal.soft_linear;
    const VectorXd& q = i < N_ ? stage(qp, i).soft_quadratic : qp.terminal.soft_quadratic;
    const Index nc = i < N_ ? stage(qp, i).D.rows() : qp.terminal.D.rows();
    if (nc != nc_[std::size_t(i)]) return false;
    const std::vector<Index>& soft = soft_[std::size_t(i)];
    if (l.size() == 0 && q.size() == 0) {  // no weights: no soft row
      if (!soft.empty()) return false;
      continue;
    }
    if (l.size() != nc || q.size() != nc) return false;
    std::size_t t = 0;
    for (Index j = 0; j < nc; ++j) {
      const bool expected = t < soft.size() && soft[t] == j;
      if (is_soft_row(l, q, j) != expected) return false;
      t += expected;
    }
  }
  return true;
}

void SoftLifting::fill_matrices(const StageQp& qp) {
  for (Index l = 0; l < N_; ++l) {
    const Stage& o = stage(qp, l);
    Stage& s = lifted_.stages[std::size_t(l)];
    s.A = o.A;
    s.B.leftCols(nu_) = o.B;
    s.B.rightCols(ns_).setZero();
    s.Q = o.Q;
    s.R.setIdentity();
    s.R.topLeftCorner(nu_, nu_) = o.R;
    if (o.S.size() != 0) s.S.topRows(nu_) = o.S;
    Index r = 0;
    for (Index j : hard_[std::size_t(l)]) {
      s.D.row(r) = o.D.row(j);
      s.E.row(r).head(nu_) = o.E.row(j);
      ++r;
    }
    const bool next_terminal = l + 1 == N_;
    const MatrixXd& Dn = next_terminal ? qp.terminal.D : stage(qp, l + 1).D;
    const VectorXd& q2 =
        next_terminal ? qp.terminal.soft_quadratic : stage(qp, l + 1).soft_quadratic;
    const std::vector<Index>& soft = soft_[std::size_t(l + 1)];
    for (std::size_t t = 0; t < soft.size(); ++t, r += 2) {
      const Index j = soft[t];
      s.R(nu_ + Index(t), nu_ + Index(t)) = q2[j];
      s.D.row(r).noalias() = Dn.row(j) * o.A;
      s.E.row(r).head(nu_).noalias() = Dn.row(j) * o.B;
      s.E.row(r).tail(ns_).setZero();
      s.E(r, nu_ + Index(t)) = -1;
      s.D.row(r + 1) = s.D.row(r);
      s.E.row(r + 1) = s.E.row(r);
      s.E(r + 1, nu_ + Index(t)) = 1;
    }
  }
  lifted_.terminal.Q = qp.terminal.Q;
  Index r = 0;
  for (Index j : hard_[std::size_t(N_)]) lifted_.terminal.D.row(r++) = qp.terminal.D.row(j);
}

void SoftLifting::fill_vectors(const StageQp& qp) {
  lifted_.x0 = qp.x0;
  for (Index l = 0; l < N_; ++l) {
    const Stage& o = stage(qp, l);
    Stage& s = lifted_.stages[std::size_t(l)];
    s.c = o.c;
    s.q = o.q;
    s.r.head(nu_) = o.r;
    s.r.tail(ns_).setZero();
    s.u_lower.head(nu_) = o.u_lower;
    s.u_upper.head(nu_) = o.u_upper;
    s.u_lower.tail(ns_).setZero();  // σ ≥ 0 (also the unused slack columns: 0 there)
    s.x_lower = o.x_lower;
    s.x_upper = o.x_upper;
    Index r = 0;
    for (Index j : hard_[std::size_t(l)]) {
      s.lower[r] = o.lower[j];
      s.upper[r] = o.upper[j];
      ++r;
    }
    const bool next_terminal = l + 1 == N_;
    const MatrixXd& Dn = next_terminal ? qp.terminal.D : stage(qp, l + 1).D;
    const VectorXd& lo = next_terminal ? qp.terminal.lower : stage(qp, l + 1).lower;
    const VectorXd& up = next_terminal ? qp.terminal.upper : stage(qp, l + 1).upper;
    const VectorXd& q1 = next_terminal ? qp.terminal.soft_linear : stage(qp, l + 1).soft_linear;
    const std::vector<Index>& soft = soft_[std::size_t(l + 1)];
    for (std::size_t t = 0; t < soft.size(); ++t, r += 2) {
      const Index j = soft[t];
      const double dc = Dn.row(j).dot(o.c);
      s.r[nu_ + Index(t)] = q1[j];
      s.upper[r] = up[j] - dc;
      s.lower[r + 1] = lo[j] - dc;
    }
  }
  lifted_.terminal.q = qp.terminal.q;
  lifted_.terminal.x_lower = qp.terminal.x_lower;
  lifted_.terminal.x_upper = qp.terminal.x_upper;
  Index r = 0;
  for (Index j : hard_[std::size_t(N_)]) {
    lifted_.terminal.lower[r] = qp.terminal.lower[j];
    lifted_.terminal.upper[r] = qp.terminal.upper[j];
    ++r;
  }
}

}  // namespace gpmpc::qp
