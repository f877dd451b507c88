// The condensing of a stage QP into a dense QP in the inputs (qp/condensing.hpp).
#include "gpmpc/qp/condensing.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

namespace gpmpc::qp {

void Condenser::setup(const StageQp& qp, dense::Qp& out, const RateLimits& rates) {
  qp.validate();
  validate(rates, qp.nu);
  if (qp.has_soft_rows())
    throw std::invalid_argument(
        "condensing: soft rows are solved through CondensingSolver (qp/soft_lifting.hpp)");
  nx_ = qp.nx;
  nu_ = qp.nu;
  N_ = qp.horizon();
  nc_.resize(static_cast<std::size_t>(N_ + 1));
  row_offset_.resize(static_cast<std::size_t>(N_ + 2));
  xrow_stage_.clear();
  xrow_comp_.clear();
  xrow_row_.clear();
  Index rows = 0, max_nc = 0;
  for (Index i = 0; i <= N_; ++i) {
    const bool terminal = i == N_;
    const Index nc = terminal ? qp.terminal.D.rows() : stage(qp, i).D.rows();
    nc_[static_cast<std::size_t>(i)] = nc;
    max_nc = std::max(max_nc, nc);
    row_offset_[static_cast<std::size_t>(i)] = rows;
    rows += nc;
    if (i == 0) continue;
    const VectorXd& xl = terminal ? qp.terminal.x_lower : stage(qp, i).x_lower;
    const VectorXd& xu = terminal ? qp.terminal.x_upper : stage(qp, i).x_upper;
    for (Index k = 0; k < nx_; ++k) {
      if (std::isfinite(xl[k]) || std::isfinite(xu[k])) {
        xrow_stage_.push_back(i);
        xrow_comp_.push_back(k);
        xrow_row_.push_back(rows);
        ++rows;
      }
    }
  }
  rates_ = rates;
  rate_row_ = rows;
  m_ = rows + rate_rows(rates_, N_);
  const Index n = N_ * nu_;
  Gamma_.setZero(N_ * nx_, n);
  Y_.resize(nx_, nu_);
  Ytmp_.resize(nx_, nu_);
  Hij_.resize(nu_, nu_);
  Xbar_.resize(nx_, N_ + 1);
  lam_.resize(nx_);
  lam_new_.resize(nx_);
  tmp_x_.resize(nx_);
  tmp_c_.resize(max_nc);
  out.H.resize(n, n);
  out.f.resize(n);
  out.A.resize(m_, n);
  out.lower.resize(m_);
  out.upper.resize(m_);
  out.lb.resize(n);
  out.ub.resize(n);
  is_set_up_ = true;
  update_matrices(qp, out);
}

bool Condenser::update_matrices(const StageQp& qp, dense::Qp& out) {
  if (!has_structure_of_setup(qp)) return false;
  const Index N = N_, nx = nx_, nu = nu_;
  // Γ_{k,j} is stored in block row k − 1 (x_k, k = 1..N), block column j.
  for (Index j = 0; j < N; ++j) {
    Gamma_.block(j * nx, j * nu, nx, nu) = stage(qp, j).B;
    for (Index k = j + 1; k < N; ++k)
      Gamma_.block(k * nx, j * nu, nx, nu).noalias() =
          stage(qp, k).A * Gamma_.block((k - 1) * nx, j * nu, nx, nu);
  }
  // H, column block j: backward recursion of Y = Σ_{k>i} (A_{k−1}⋯A_{i+1})ᵀ Q_k Γ_{k,j}.
  for (Index j = 0; j < N; ++j) {
    Y_.noalias() = qp.terminal.Q * gamma(N, j);
    for (Index i = N - 1; i >= j; --i) {
      const Stage& s = stage(qp, i);
      Hij_.noalias() = s.B.transpose() * Y_;
      if (i == j) {
        Hij_ += s.R;
      } else if (s.S.size() != 0) {
        Hij_.noalias() += s.S * gamma(i, j);
      }
      out.H.block(i * nu, j * nu, nu, nu) = Hij_;
      if (i != j) out.H.block(j * nu, i * nu, nu, nu) = Hij_.transpose();
      if (i > j) {
        Ytmp_.noalias() = s.Q * gamma(i, j);
        Ytmp_.noalias() += s.A.transpose() * Y_;
        Y_.swap(Ytmp_);
      }
    }
  }
  // Symmetrise exactly: the two triangles were computed by the same products, but R or S
  // need not be bitwise symmetric in user data. In place (no temporary): the same values as
  // ½(H + Hᵀ), since a + b = b + a exactly.
  for (Index c = 0; c < out.H.cols(); ++c)
    for (Index r = c; r < out.H.rows(); ++r)
      out.H(r, c) = out.H(c, r) = 0.5 * (out.H(r, c) + out.H(c, r));
  // A: polytopic rows D_i x_i + E_i u_i and state-bound rows.
  out.A.setZero();
  for (Index i = 0; i <= N; ++i) {
    const Index nc = nc_[static_cast<std::size_t>(i)];
    if (nc == 0) continue;
    const Index r0 = row_offset_[static_cast<std::size_t>(i)];
    const MatrixXd& D = i == N ? qp.terminal.D : stage(qp, i).D;
    for (Index j = 0; j < i; ++j) out.A.block(r0, j * nu, nc, nu).noalias() = D * gamma(i, j);
    if (i < N) out.A.block(r0, i * nu, nc, nu) = stage(qp, i).E;
  }
  for (std::size_t t = 0; t < xrow_stage_.size(); ++t) {
    const Index i = xrow_stage_[t], k = xrow_comp_[t], r = xrow_row_[t];
    for (Index j = 0; j < i; ++j) out.A.block(r, j * nu, 1, nu) = gamma(i, j).row(k);
  }
  for_each_rate_entry(rates_, N, [&](Index r, Index stage, Index c, double coefficient) {
    out.A(rate_row_ + r, stage * nu + c) = coefficient;
  });
  return update_vectors(qp, out);
}

bool Condenser::update_vectors(const StageQp& qp, dense::Qp& out) {
  if (!has_structure_of_setup(qp)) return false;
  const Index N = N_, nx = nx_, nu = nu_;
  Xbar_.col(0) = qp.x0;
  for (Index i = 0; i < N; ++i) {
    const Stage& s = stage(qp, i);
    Xbar_.col(i + 1) = s.c;
    Xbar_.col(i + 1).noalias() += s.A * Xbar_.col(i);
  }
  tmp_x_.noalias() = qp.terminal.Q * Xbar_.col(N);
  double constant = 0.5 * Xbar_.col(N).dot(tmp_x_) + qp.terminal.q.dot(Xbar_.col(N));
  lam_ = tmp_x_ + qp.terminal.q;
  for (Index i = N - 1; i >= 0; --i) {
    const Stage& s = stage(qp, i);
    auto fi = out.f.segment(i * nu, nu);
    fi = s.r;
    fi.noalias() += s.B.transpose() * lam_;
    if (s.S.size() != 0) fi.noalias() += s.S * Xbar_.col(i);
    tmp_x_.noalias() = s.Q * Xbar_.col(i);
    constant += 0.5 * Xbar_.col(i).dot(tmp_x_) + s.q.dot(Xbar_.col(i));
    lam_new_ = tmp_x_ + s.q;
    lam_new_.noalias() += s.A.transpose() * lam_;
    lam_.swap(lam_new_);
    out.lb.segment(i * nu, nu) = s.u_lower;
    out.ub.segment(i * nu, nu) = s.u_upper;
  }
  out.constant = constant;
  for (Index i = 0; i <= N; ++i) {
    const Index nc = nc_[static_cast<std::size_t>(i)];
    if (nc == 0) continue;
    const Index r0 = row_offset_[static_cast<std::size_t>(i)];
    const MatrixXd& D = i == N ? qp.terminal.D : stage(qp, i).D;
    const VectorXd& lo = i == N ? qp.terminal.lower : stage(qp, i).lower;
    const VectorXd& up = i == N ? qp.terminal.upper : stage(qp, i).upper;
    auto t = tmp_c_.head(nc);
    t.noalias() = D * Xbar_.col(i);
    out.lower.segment(r0, nc) = lo - t;
    out.upper.segment(r0, nc) = up - t;
  }
  // A state bound that became finite after setup would have no row: refuse it. (One that
  // became infinite just gives a row that can never be active.)
  std::size_t t_check = 0;
  for (Index i = 1; i <= N; ++i) {
    const VectorXd& xl = i == N ? qp.terminal.x_lower : stage(qp, i).x_lower;
    const VectorXd& xu = i == N ? qp.terminal.x_upper : stage(qp, i).x_upper;
    for (Index k = 0; k < nx; ++k) {
      const bool has_row =
          t_check < xrow_stage_.size() && xrow_stage_[t_check] == i && xrow_comp_[t_check] == k;
      if (has_row) {
        ++t_check;
      } else if (std::isfinite(xl[k]) || std::isfinite(xu[k])) {
        return false;
      }
    }
  }
  for (std::size_t t = 0; t < xrow_stage_.size(); ++t) {
    const Index i = xrow_stage_[t], k = xrow_comp_[t];
    const Index r = xrow_row_[t];
    const VectorXd& xl = i == N ? qp.terminal.x_lower : stage(qp, i).x_lower;
    const VectorXd& xu = i == N ? qp.terminal.x_upper : stage(qp, i).x_upper;
    out.lower[r] = xl[k] - Xbar_(k, i);
    out.upper[r] = xu[k] - Xbar_(k, i);
  }
  const Index nr = m_ - rate_row_;
  write_rate_bounds(rates_, N, out.lower.segment(rate_row_, nr), out.upper.segment(rate_row_, nr));
  return true;
}

bool Condenser::set_rate_values(const RateLimits& rates) {
  if (!same_rate_rows(rates_, rates) || rate_limits_problem(rates, nu_)) return false;
  rates_.delta = rates.delta;
  rates_.u_previous = rates.u_previous;
  rates_.first_move_free = rates.first_move_free;
  return true;
}

bool Condenser::has_structure_of_setup(const StageQp& qp) const {
  if (!is_set_up_) throw std::logic_error("Condenser used before setup");
  if (qp.nx != nx_ || qp.nu != nu_ || qp.horizon() != N_) return false;
  if (qp.has_soft_rows()) return false;  // condensed as hard rows they would be wrong
  for (Index i = 0; i <= N_; ++i) {
    const Index nc = i == N_ ? qp.terminal.D.rows() : stage(qp, i).D.rows();
    if (nc != nc_[static_cast<std::size_t>(i)]) return false;
  }
  return true;
}

}  // namespace gpmpc::qp
