// The multiple-shooting form of a stage QP (qp/multiple_shooting.hpp).
#include "gpmpc/qp/multiple_shooting.hpp"

#include <stdexcept>
#include <vector>

namespace gpmpc::qp {

namespace {

/// Stores every entry of the block M (zeros too: the sparsity pattern depends on the sizes
/// only, so new matrices of the same sizes keep it, as the solver's Change::all requires).
void add_block(std::vector<Eigen::Triplet<double, int>>& t, Index row, Index col, const MatrixXd& M,
               double scale = 1.0) {
  for (Index j = 0; j < M.cols(); ++j)
    for (Index i = 0; i < M.rows(); ++i)
      t.emplace_back(static_cast<int>(row + i), static_cast<int>(col + j), scale * M(i, j));
}

/// vᵀMv without a temporary.
double quadratic_form(const MatrixXd& M, const VectorXd& v) {
  double s = 0.0;
  for (Index j = 0; j < M.cols(); ++j) s += v[j] * M.col(j).dot(v);
  return s;
}

}  // namespace

Index multiple_shooting_rows(const StageQp& qp, const RateLimits& rates) {
  Index m = qp.nx * qp.horizon() + qp.terminal.D.rows() + rate_rows(rates, qp.horizon());
  for (const Stage& s : qp.stages) m += s.D.rows();
  return m;
}

void multiple_shooting_vectors(const StageQp& qp, const RateLimits& rates, cholmod::Qp& out) {
  const Index nx = qp.nx, nu = qp.nu, N = qp.horizon();
  const MultipleShootingLayout z = multiple_shooting_layout(qp);
  const VectorXd& x0 = qp.x0;
  out.constant = 0.0;
  Index row = 0;
  for (Index i = 0; i < N; ++i) {
    const Stage& s = qp.stages[static_cast<std::size_t>(i)];
    const Index u = z.input(i), x_next = z.state(i + 1);
    out.f.segment(u, nu) = s.r;
    if (i == 0) {
      // The terms in x₀ are constant or linear in u₀.
      out.constant += 0.5 * quadratic_form(s.Q, x0) + s.q.dot(x0);
      if (s.S.size() != 0) out.f.segment(u, nu).noalias() += s.S * x0;
    } else {
      out.f.segment(z.state(i), nx) = s.q;
    }
    out.lb.segment(u, nu) = s.u_lower;
    out.ub.segment(u, nu) = s.u_upper;
    const bool last = i + 1 == N;
    const Stage& next = qp.stages[static_cast<std::size_t>(last ? i : i + 1)];
    out.lb.segment(x_next, nx) = last ? qp.terminal.x_lower : next.x_lower;
    out.ub.segment(x_next, nx) = last ? qp.terminal.x_upper : next.x_upper;
    // Dynamics: x_{i+1} − A xᵢ − B uᵢ = c (+ A x₀ at i = 0).
    out.lower.segment(row, nx) = s.c;
    if (i == 0) out.lower.segment(row, nx).noalias() += s.A * x0;
    out.upper.segment(row, nx) = out.lower.segment(row, nx);
    row += nx;
    // Polytopic rows D xᵢ + E uᵢ (at i = 0, D x₀ shifts the bounds).
    const Index nc = s.D.rows();
    out.lower.segment(row, nc) = s.lower;
    out.upper.segment(row, nc) = s.upper;
    if (i == 0) {
      out.lower.segment(row, nc).noalias() -= s.D * x0;
      out.upper.segment(row, nc).noalias() -= s.D * x0;
    }
    row += nc;
  }
  out.f.segment(z.state(N), nx) = qp.terminal.q;
  const Index nt = qp.terminal.D.rows();
  out.lower.segment(row, nt) = qp.terminal.lower;
  out.upper.segment(row, nt) = qp.terminal.upper;
  row += nt;
  const Index nr = rate_rows(rates, N);
  write_rate_bounds(rates, N, out.lower.segment(row, nr), out.upper.segment(row, nr));
}

cholmod::Qp multiple_shooting_qp(const StageQp& qp, const RateLimits& rates) {
  qp.validate();
  if (qp.has_soft_rows())
    throw std::invalid_argument(
        "multiple shooting: soft rows must be lifted first "
        "(qp/soft_lifting.hpp)");
  validate(rates, qp.nu);
  const Index nx = qp.nx, N = qp.horizon();
  const MultipleShootingLayout z = multiple_shooting_layout(qp);
  const Index n = z.variables(), m = multiple_shooting_rows(qp, rates);
  std::vector<Eigen::Triplet<double, int>> h, a;
  Index row = 0;
  for (Index i = 0; i < N; ++i) {
    const Stage& s = qp.stages[static_cast<std::size_t>(i)];
    const Index u = z.input(i), x_next = z.state(i + 1);
    add_block(h, u, u, s.R);
    if (i > 0) {
      const Index x = z.state(i);
      add_block(h, x, x, s.Q);
      if (s.S.size() != 0) {
        add_block(h, u, x, s.S);
        add_block(h, x, u, s.S.transpose());
      }
    }
    for (Index k = 0; k < nx; ++k)
      a.emplace_back(static_cast<int>(row + k), static_cast<int>(x_next + k), 1.0);
    add_block(a, row, u, s.B, -1.0);
    if (i > 0) add_block(a, row, z.state(i), s.A, -1.0);
    row += nx;
    add_block(a, row, u, s.E);
    if (i > 0) add_block(a, row, z.state(i), s.D);
    row += s.D.rows();
  }
  add_block(h, z.state(N), z.state(N), qp.terminal.Q);
  add_block(a, row, z.state(N), qp.terminal.D);
  row += qp.terminal.D.rows();
  for_each_rate_entry(rates, N, [&](Index r, Index stage, Index c, double coefficient) {
    a.emplace_back(static_cast<int>(row + r), static_cast<int>(z.input(stage) + c), coefficient);
  });
  cholmod::Qp out = cholmod::Qp::sized(n, m);
  out.H.setFromTriplets(h.begin(), h.end());
  out.A.setFromTriplets(a.begin(), a.end());
  multiple_shooting_vectors(qp, rates, out);
  return out;
}

void multiple_shooting_trajectories(const StageQp& qp, const VectorXd& z, MatrixXd& X,
                                    MatrixXd& U) {
  const MultipleShootingLayout layout = multiple_shooting_layout(qp);
  X.resize(qp.nx, qp.horizon() + 1);
  U.resize(qp.nu, qp.horizon());
  X.col(0) = qp.x0;
  for (Index i = 0; i < qp.horizon(); ++i) {
    U.col(i) = z.segment(layout.input(i), qp.nu);
    X.col(i + 1) = z.segment(layout.state(i + 1), qp.nx);
  }
}

}  // namespace gpmpc::qp
