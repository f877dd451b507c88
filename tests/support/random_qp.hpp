/// \file
/// Random QP generators shared by qp_test and qp_benchmark (header-only, fixed seeds chosen
/// by the caller, no GoogleTest needed):
///  - dense and sparse QPs with a known KKT point, built backwards from a chosen solution and
///    active set (so degenerate, redundant and "many active" cases are exact by construction);
///  - random stage-structured QPs feasible by construction;
///  - the QArm-size benchmark problem (4 double integrators, Np = 50, box inputs).
#pragma once

#include <Eigen/Core>
#include <cmath>
#include <random>

#include "gpmpc/qp/cholmod/model.hpp"
#include "gpmpc/qp/dense/model.hpp"
#include "gpmpc/qp/stage_qp.hpp"

namespace gpmpc::test {

inline constexpr double qp_inf = qp::infinity;

/// Matrix of independent N(0, 1) entries.
inline MatrixXd qp_normal_matrix(std::mt19937_64& rng, Index rows, Index cols) {
  std::normal_distribution<double> n01(0.0, 1.0);
  MatrixXd M(rows, cols);
  for (Index j = 0; j < cols; ++j)
    for (Index i = 0; i < rows; ++i) M(i, j) = n01(rng);
  return M;
}

/// Random symmetric positive definite matrix MᵀM/n + shift·I (eigenvalues ≳ shift, ≲ 4 + shift).
inline MatrixXd random_spd(std::mt19937_64& rng, Index n, double shift) {
  const MatrixXd M = qp_normal_matrix(rng, n, n);
  MatrixXd H = M.transpose() * M / static_cast<double>(n);
  H.diagonal().array() += shift;
  return 0.5 * (H + H.transpose());
}

/// What each constraint of a known-solution QP is at the chosen solution (probabilities).
struct KnownQpSettings {
  double p_upper = 0.15;      ///< active at the upper side, multiplier > 0
  double p_lower = 0.15;      ///< active at the lower side, multiplier < 0
  double p_weak = 0.05;       ///< at a bound with multiplier 0 (degenerate)
  double p_equality = 0.05;   ///< lower == upper, multiplier of either sign
  double p_infinite = 0.3;    ///< probability an inactive side is infinite
  Index duplicated_rows = 0;  ///< rows copied (with their bounds) onto others: redundant
  double h_shift = 0.1;       ///< H = MᵀM/n + h_shift·I
};

/// A dense QP and one KKT point of it (the unique solution: H ≻ 0).
struct KnownQp {
  qp::dense::Qp qp;
  VectorXd x;         ///< n, the solution
  VectorXd y_bounds;  ///< n, one valid set of multipliers (not unique with redundant rows)
  VectorXd y_rows;    ///< m
};

/// Decides one two-sided constraint of a known-solution QP with value v at the solution: its
/// bounds (lo, up) and multiplier y, as KnownQpSettings says.
inline void decide_constraint(std::mt19937_64& rng, const KnownQpSettings& o, double v, double& lo,
                              double& up, double& y) {
  std::uniform_real_distribution<double> u01(0.0, 1.0), usym(-1.0, 1.0);
  const double r = u01(rng);
  const double gap_lo = 0.1 + u01(rng), gap_up = 0.1 + u01(rng);
  lo = u01(rng) < o.p_infinite ? -qp_inf : v - gap_lo;
  up = u01(rng) < o.p_infinite ? qp_inf : v + gap_up;
  y = 0.0;
  double c = o.p_upper;
  if (r < c) {
    up = v;
    y = 0.1 + u01(rng);
    return;
  }
  if (r < (c += o.p_lower)) {
    lo = v;
    y = -(0.1 + u01(rng));
    return;
  }
  if (r < (c += o.p_weak)) {
    if (u01(rng) < 0.5)
      up = v;
    else
      lo = v;
    return;
  }
  if (r < (c += o.p_equality)) {
    lo = up = v;
    y = usym(rng);
  }
}

/// Builds a QP backwards from x*, multipliers and an active pattern: f = −(Hx* + Āᵀy).
inline KnownQp random_known_qp(std::mt19937_64& rng, Index n, Index m,
                               const KnownQpSettings& o = {}) {
  std::uniform_real_distribution<double> u01(0.0, 1.0), usym(-1.0, 1.0);
  KnownQp k;
  qp::dense::Qp& d = k.qp;
  d = qp::dense::Qp::sized(n, m);
  d.H = random_spd(rng, n, o.h_shift);
  d.A = qp_normal_matrix(rng, m, n);
  k.x.resize(n);
  for (Index i = 0; i < n; ++i) k.x[i] = usym(rng);
  k.y_bounds.setZero(n);
  k.y_rows.setZero(m);
  auto decide = [&](double v, double& lo, double& up, double& y) {
    decide_constraint(rng, o, v, lo, up, y);
  };
  for (Index i = 0; i < n; ++i) decide(k.x[i], d.lb[i], d.ub[i], k.y_bounds[i]);
  for (Index i = 0; i < m; ++i) {
    decide(d.A.row(i).dot(k.x), d.lower[i], d.upper[i], k.y_rows[i]);
  }
  // Redundant rows: exact copies of another row, bounds and all, multiplier 0.
  std::uniform_int_distribution<Index> pick(0, m > 0 ? m - 1 : 0);
  for (Index rep = 0; rep < o.duplicated_rows && m > 1; ++rep) {
    const Index from = pick(rng), to = pick(rng);
    if (from == to) continue;
    d.A.row(to) = d.A.row(from);
    d.lower[to] = d.lower[from];
    d.upper[to] = d.upper[from];
    k.y_rows[to] = 0.0;
  }
  d.f = -(d.H * k.x + d.A.transpose() * k.y_rows + k.y_bounds);
  return k;
}

/// A sparse QP and its KKT point (the unique solution: H ≻ 0).
struct KnownSparseQp {
  qp::cholmod::Qp qp;
  VectorXd x, y_bounds, y_rows;  ///< as KnownQp
};

/// random_known_qp() with sparse data: H = BᵀB/per_column + h_shift·I with `per_column` random
/// entries per column of B (plus the diagonal), A with `per_row` random entries per row.
inline KnownSparseQp random_known_sparse_qp(std::mt19937_64& rng, Index n, Index m, Index per_row,
                                            Index per_column, const KnownQpSettings& o = {}) {
  std::uniform_real_distribution<double> usym(-1.0, 1.0);
  std::normal_distribution<double> n01(0.0, 1.0);
  std::uniform_int_distribution<Index> column(0, n - 1);
  std::vector<Eigen::Triplet<double, int>> t;
  for (Index j = 0; j < n; ++j) {
    t.emplace_back(static_cast<int>(j), static_cast<int>(j), n01(rng));
    for (Index e = 0; e < per_column; ++e)
      t.emplace_back(static_cast<int>(column(rng)), static_cast<int>(j), n01(rng));
  }
  qp::cholmod::SparseMatrix B(n, n), I(n, n);
  B.setFromTriplets(t.begin(), t.end());
  I.setIdentity();
  KnownSparseQp k;
  qp::cholmod::Qp& d = k.qp;
  d = qp::cholmod::Qp::sized(n, m);
  d.H = qp::cholmod::SparseMatrix(B.transpose() * B) / static_cast<double>(per_column + 1) +
        o.h_shift * I;
  t.clear();
  for (Index i = 0; i < m; ++i)
    for (Index e = 0; e < per_row; ++e)
      t.emplace_back(static_cast<int>(i), static_cast<int>(column(rng)), n01(rng));
  d.A.setFromTriplets(t.begin(), t.end());
  k.x.resize(n);
  for (Index i = 0; i < n; ++i) k.x[i] = usym(rng);
  k.y_bounds.setZero(n);
  k.y_rows.setZero(m);
  for (Index i = 0; i < n; ++i) decide_constraint(rng, o, k.x[i], d.lb[i], d.ub[i], k.y_bounds[i]);
  const VectorXd Ax = d.A * k.x;
  for (Index i = 0; i < m; ++i)
    decide_constraint(rng, o, Ax[i], d.lower[i], d.upper[i], k.y_rows[i]);
  d.f = -(d.H * k.x + d.A.transpose() * k.y_rows + k.y_bounds);
  return k;
}

/// Options of a random stage-structured QP.
struct RandomStageSettings {
  Index nc = 2;              ///< polytopic rows per stage (and at the terminal stage)
  bool cross_term = true;    ///< random S_i
  bool state_bounds = true;  ///< bounds on a few state components
  double tightness = 0.3;    ///< bound margins around the nominal trajectory, U(0, tightness)
};

/// Random time-varying stage QP, feasible by construction: every constraint holds with margin
/// on a nominal trajectory simulated from random inputs.
inline qp::StageQp random_stage_qp(std::mt19937_64& rng, Index nx, Index nu, Index N,
                                   const RandomStageSettings& o = {}) {
  std::uniform_real_distribution<double> u01(0.0, 1.0), usym(-1.0, 1.0);
  qp::StageQp p = qp::StageQp::sized(nx, nu, N);
  for (Index i = 0; i < nx; ++i) p.x0[i] = usym(rng);
  VectorXd x = p.x0;
  auto margin = [&] { return 0.02 + o.tightness * u01(rng); };
  for (Index i = 0; i < N; ++i) {
    qp::Stage& s = p.stages[static_cast<std::size_t>(i)];
    s.A = MatrixXd::Identity(nx, nx) + 0.15 * qp_normal_matrix(rng, nx, nx);
    s.B = qp_normal_matrix(rng, nx, nu) * 0.3;
    s.c = 0.05 * qp_normal_matrix(rng, nx, 1);
    const MatrixXd Mq = qp_normal_matrix(rng, nx, nx);
    s.Q = Mq.transpose() * Mq / static_cast<double>(nx);
    s.R = random_spd(rng, nu, 0.5);
    if (o.cross_term) s.S = 0.1 * qp_normal_matrix(rng, nu, nx);
    s.q = 0.3 * qp_normal_matrix(rng, nx, 1);
    s.r = 0.3 * qp_normal_matrix(rng, nu, 1);
    VectorXd u(nu);
    for (Index k = 0; k < nu; ++k) u[k] = 0.5 * usym(rng);
    s.D = qp_normal_matrix(rng, o.nc, nx);
    s.E = qp_normal_matrix(rng, o.nc, nu);
    const VectorXd v = s.D * x + s.E * u;
    s.lower.resize(o.nc);
    s.upper.resize(o.nc);
    for (Index k = 0; k < o.nc; ++k) {
      s.lower[k] = u01(rng) < 0.2 ? -qp_inf : v[k] - margin();
      s.upper[k] = v[k] + margin();
    }
    for (Index k = 0; k < nu; ++k) {
      s.u_lower[k] = u[k] - margin();
      s.u_upper[k] = u[k] + margin();
    }
    if (o.state_bounds && i > 0) {
      s.x_lower[0] = x[0] - margin();
      if (nx > 1) s.x_upper[nx - 1] = x[nx - 1] + margin();
    }
    x = s.A * x + s.B * u + s.c;
  }
  const MatrixXd Mq = qp_normal_matrix(rng, nx, nx);
  p.terminal.Q = Mq.transpose() * Mq / static_cast<double>(nx) + MatrixXd::Identity(nx, nx);
  p.terminal.q = 0.3 * qp_normal_matrix(rng, nx, 1);
  p.terminal.D = qp_normal_matrix(rng, o.nc, nx);
  const VectorXd v = p.terminal.D * x;
  p.terminal.lower = v.array() - 0.5;
  p.terminal.upper = v.array() + 0.5;
  if (o.state_bounds) p.terminal.x_upper[0] = x[0] + margin();
  return p;
}

/// Appends `rows` soft state rows lower ≤ d·x ≤ upper (E = 0, weights ρ1 = rho1, ρ2 = rho2) to
/// stages 1..N−1 and the terminal, narrow bands around 0 that the unconstrained plan violates,
/// the first row of a stage one-sided, the others two-sided. With `conflicting`, the terminal
/// also gets d·x ≤ −0.5 and d·x ≥ 0.5 (as two rows): the hard version is infeasible.
inline qp::StageQp with_soft_rows(qp::StageQp p, std::mt19937_64& rng, Index rows, double rho1,
                                  double rho2, bool conflicting) {
  auto append = [&](MatrixXd& D, MatrixXd* E, VectorXd& lower, VectorXd& upper, VectorXd& l1,
                    VectorXd& l2, bool terminal) {
    const Index nc = D.rows();
    const Index extra = rows + (terminal && conflicting ? 2 : 0);
    if (l1.size() == 0) l1.setZero(nc), l2.setZero(nc);
    D.conservativeResize(nc + extra, Eigen::NoChange);
    if (E) E->conservativeResize(nc + extra, Eigen::NoChange);
    lower.conservativeResize(nc + extra);
    upper.conservativeResize(nc + extra);
    l1.conservativeResize(nc + extra);
    l2.conservativeResize(nc + extra);
    const MatrixXd d = qp_normal_matrix(rng, rows + 1, D.cols());
    for (Index k = 0; k < extra; ++k) {
      const Index r = nc + k;
      D.row(r) = d.row(std::min(k, rows));
      if (E) E->row(r).setZero();
      lower[r] = k == 0 ? -qp_inf : -0.05;
      upper[r] = 0.05;
      if (k == rows) lower[r] = -qp_inf, upper[r] = -0.5;  // d·x ≤ −0.5
      if (k == rows + 1) {                                 // −d·x ≤ −0.5
        D.row(r) = -d.row(rows);
        lower[r] = -qp_inf, upper[r] = -0.5;
      }
      l1[r] = rho1;
      l2[r] = rho2;
    }
  };
  for (std::size_t i = 1; i < p.stages.size(); ++i) {
    qp::Stage& s = p.stages[i];
    append(s.D, &s.E, s.lower, s.upper, s.soft_linear, s.soft_quadratic, false);
  }
  qp::TerminalStage& t = p.terminal;
  append(t.D, nullptr, t.lower, t.upper, t.soft_linear, t.soft_quadratic, true);
  return p;
}

/// The same problem with every soft row made hard.
inline qp::StageQp hardened(qp::StageQp p) {
  for (qp::Stage& s : p.stages) s.soft_linear.resize(0), s.soft_quadratic.resize(0);
  p.terminal.soft_linear.resize(0);
  p.terminal.soft_quadratic.resize(0);
  return p;
}

/// QArm-size problem: 4 decoupled double integrators (nx = 8, nu = 4), Ts = 0.05 s, tracking
/// the origin from x0 (positions in [−1.5, 1.5] rad, zero velocity), inputs in [−10, 10];
/// A, B constant as in LPV-EM. x0 is far enough that the first inputs saturate.
inline qp::StageQp qarm_stage_qp(std::mt19937_64& rng, Index N = 50) {
  const Index nx = 8, nu = 4;
  const double Ts = 0.05;
  std::uniform_real_distribution<double> usym(-1.5, 1.5);
  qp::StageQp p = qp::StageQp::sized(nx, nu, N);
  MatrixXd A = MatrixXd::Identity(nx, nx), B = MatrixXd::Zero(nx, nu);
  for (Index j = 0; j < nu; ++j) {
    A(2 * j, 2 * j + 1) = Ts;
    B(2 * j, j) = 0.5 * Ts * Ts;
    B(2 * j + 1, j) = Ts;
  }
  MatrixXd Q = MatrixXd::Zero(nx, nx);
  for (Index j = 0; j < nu; ++j) {
    Q(2 * j, 2 * j) = 100.0;
    Q(2 * j + 1, 2 * j + 1) = 1.0;
  }
  for (Index i = 0; i < nx; i += 2) p.x0[i] = usym(rng);
  for (qp::Stage& s : p.stages) {
    s.A = A;
    s.B = B;
    s.Q = Q;
    s.R = 0.01 * MatrixXd::Identity(nu, nu);
    s.u_lower.setConstant(-10.0);
    s.u_upper.setConstant(10.0);
  }
  p.terminal.Q = 10.0 * Q;
  return p;
}

/// Van der Pol-size problem as LPV-MPC builds it for ẋ1 = x2, ẋ2 = (1 − x1²)x2 − x1 + u
/// (nx = 2, nu = 1, Ts = 0.02, x0 = (2, 0), |u| ≤ 3): every A_i is the Euler-discretised
/// Jacobian at a random scheduling point near x1 = 2, so each call gives a new A(p). Draws
/// from `n01` so that a caller's sequence continues unchanged.
inline qp::StageQp vanderpol_stage_qp(std::mt19937_64& rng, std::normal_distribution<double>& n01,
                                      Index N = 50) {
  const Index nx = 2, nu = 1;
  const double Ts = 0.02;
  qp::StageQp p = qp::StageQp::sized(nx, nu, N);
  p.x0 << 2.0, 0.0;
  for (qp::Stage& s : p.stages) {
    const double x1 = 2.0 + 0.5 * n01(rng), x2 = 0.5 * n01(rng);
    s.A << 1.0, Ts, Ts * (-2.0 * x1 * x2 - 1.0), 1.0 + Ts * (1.0 - x1 * x1);
    s.B << 0.0, Ts;
    s.c << 0.0, Ts * 0.01 * n01(rng);
    s.Q = MatrixXd::Identity(nx, nx);
    s.R = 0.1 * MatrixXd::Identity(nu, nu);
    s.u_lower.setConstant(-3.0);
    s.u_upper.setConstant(3.0);
  }
  p.terminal.Q = 10.0 * MatrixXd::Identity(nx, nx);
  return p;
}

/// Soft joint limits on a qarm_stage_qp() problem, as the QArm's `--joint-limits` builds them:
/// at stages 1..Np and the terminal the rows q_j ≤ limit and −q_j ≤ limit on the four joint
/// positions (8 one-sided soft rows, ρ1 = 10, ρ2 = 1). With the default 0.5 rad the start
/// (positions up to 1.5 rad) violates some of them over the first stages and the others are
/// inactive: Np·8 slacks, most of them 0 at the optimum.
inline void add_soft_joint_limits(qp::StageQp& p, double limit = 0.5) {
  const Index joints = 4, rows = 2 * joints;
  auto add = [&](MatrixXd& D, MatrixXd* E, VectorXd& lower, VectorXd& upper, VectorXd& l1,
                 VectorXd& l2) {
    D.setZero(rows, p.nx);
    if (E) E->setZero(rows, p.nu);
    lower.setConstant(rows, -qp::infinity);
    upper.setConstant(rows, limit);
    l1.setConstant(rows, 10.0);
    l2.setConstant(rows, 1.0);
    for (Index j = 0; j < joints; ++j) {
      D(2 * j, 2 * j) = 1.0;
      D(2 * j + 1, 2 * j) = -1.0;
    }
  };
  for (std::size_t i = 1; i < p.stages.size(); ++i) {
    qp::Stage& s = p.stages[i];
    add(s.D, &s.E, s.lower, s.upper, s.soft_linear, s.soft_quadratic);
  }
  qp::TerminalStage& t = p.terminal;
  add(t.D, nullptr, t.lower, t.upper, t.soft_linear, t.soft_quadratic);
}

/// Changes a qarm_stage_qp() problem as one LPV-EM iteration does: every c_i drawn anew
/// (c_scale·N(0, 1) per component, the frozen GP mean) and every input upper bound tightened to
/// 10 − tighten·|N(0, 1)|. Draws from `n01` so that a caller's sequence continues unchanged.
inline void perturb_lpv_vectors(std::mt19937_64& rng, std::normal_distribution<double>& n01,
                                qp::StageQp& p, double c_scale, double tighten) {
  for (qp::Stage& s : p.stages) {
    for (Index k = 0; k < p.nx; ++k) s.c[k] = c_scale * n01(rng);
    s.u_upper.setConstant(10.0 - tighten * std::abs(n01(rng)));
  }
}

}  // namespace gpmpc::test
