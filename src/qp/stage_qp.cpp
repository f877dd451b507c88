// The stage-structured QP (qp/stage_qp.hpp): its checks, and the simulation and cost of inputs.
#include "gpmpc/qp/stage_qp.hpp"

#include <cmath>
#include <stdexcept>
#include <string>

namespace gpmpc::qp {

namespace {

// What is wrong with the soft weights of a stage with nc rows (E: its input rows, or null at
// the terminal), or null if nothing. No allocation.
const char* soft_problem(const VectorXd& linear, const VectorXd& quadratic, Index nc,
                         const MatrixXd* E, bool first_stage) {
  if (linear.size() == 0 && quadratic.size() == 0) return nullptr;
  if (linear.size() != nc || quadratic.size() != nc)
    return "soft_linear and soft_quadratic must both be empty or have one entry per row";
  for (Index j = 0; j < nc; ++j) {
    if (!std::isfinite(linear[j]) || !std::isfinite(quadratic[j]) || linear[j] < 0 ||
        quadratic[j] < 0)
      return "soft weights must be finite and >= 0";
    if (!is_soft_row(linear, quadratic, j)) continue;
    if (!(quadratic[j] > 0))
      return "a soft row needs soft_quadratic > 0 (the dual active set needs a positive "
             "definite Hessian in the slacks)";
    if (first_stage) return "stage 0 cannot have soft rows (x0 is given)";
    if (E != nullptr)
      for (Index k = 0; k < E->cols(); ++k)
        if ((*E)(j, k) != 0) return "a soft row must not involve the input (E row nonzero)";
  }
  return nullptr;
}

[[noreturn]] void fail(const std::string& at, const std::string& what) {
  throw std::invalid_argument("stage QP: " + at + what);
}
// A plain loop: Eigen's allFinite() (x − x == x − x) is several times slower on the tiny
// stage blocks, and is_valid() runs on every update(Change::all).
bool matrix_ok(const MatrixXd& M, Index rows, Index cols) {
  if (M.rows() != rows || M.cols() != cols) return false;
  for (Index k = 0; k < M.size(); ++k)
    if (!std::isfinite(M.data()[k])) return false;
  return true;
}
bool vector_ok(const VectorXd& v, Index size, bool infinite_ok) {
  if (v.size() != size) return false;
  for (Index k = 0; k < size; ++k)
    if (std::isnan(v[k]) || (!infinite_ok && std::isinf(v[k]))) return false;
  return true;
}
void mat(const std::string& at, const char* name, const MatrixXd& M, Index rows, Index cols) {
  if (M.rows() != rows || M.cols() != cols)
    fail(at, std::string(name) + " is " + std::to_string(M.rows()) + "×" +
                 std::to_string(M.cols()) + ", expected " + std::to_string(rows) + "×" +
                 std::to_string(cols));
  for (Index k = 0; k < M.size(); ++k)
    if (!std::isfinite(M.data()[k])) fail(at, std::string(name) + " has a NaN or infinite entry");
}
void vec(const std::string& at, const char* name, const VectorXd& v, Index size, bool infinite_ok) {
  if (v.size() != size)
    fail(at, std::string(name) + " has size " + std::to_string(v.size()) + ", expected " +
                 std::to_string(size));
  for (Index k = 0; k < size; ++k)
    if (std::isnan(v[k]) || (!infinite_ok && std::isinf(v[k])))
      fail(at, std::string(name) + " has a " + (std::isnan(v[k]) ? "NaN" : "infinite") +
                   " entry at index " + std::to_string(k));
}

}  // namespace

void StageQp::copy_vectors_from(const StageQp& other) {
  x0 = other.x0;
  for (std::size_t i = 0; i < stages.size(); ++i) {
    const Stage& from = other.stages[i];
    Stage& to = stages[i];
    to.c = from.c;
    to.q = from.q;
    to.r = from.r;
    to.lower = from.lower;
    to.upper = from.upper;
    to.u_lower = from.u_lower;
    to.u_upper = from.u_upper;
    to.x_lower = from.x_lower;
    to.x_upper = from.x_upper;
  }
  terminal.q = other.terminal.q;
  terminal.lower = other.terminal.lower;
  terminal.upper = other.terminal.upper;
  terminal.x_lower = other.terminal.x_lower;
  terminal.x_upper = other.terminal.x_upper;
}

StageQp StageQp::sized(Index nx, Index nu, Index horizon) {
  StageQp p;
  p.nx = nx;
  p.nu = nu;
  p.x0 = VectorXd::Zero(nx);
  p.stages.resize(static_cast<std::size_t>(horizon));
  for (Stage& s : p.stages) {
    s.A = MatrixXd::Identity(nx, nx);
    s.B = MatrixXd::Zero(nx, nu);
    s.c = VectorXd::Zero(nx);
    s.Q = MatrixXd::Zero(nx, nx);
    s.R = MatrixXd::Identity(nu, nu);
    s.S.resize(0, 0);
    s.q = VectorXd::Zero(nx);
    s.r = VectorXd::Zero(nu);
    s.D.resize(0, nx);
    s.E.resize(0, nu);
    s.lower.resize(0);
    s.upper.resize(0);
    s.u_lower = VectorXd::Constant(nu, -infinity);
    s.u_upper = VectorXd::Constant(nu, infinity);
    s.x_lower = VectorXd::Constant(nx, -infinity);
    s.x_upper = VectorXd::Constant(nx, infinity);
    s.soft_linear.resize(0);
    s.soft_quadratic.resize(0);
  }
  p.terminal.Q = MatrixXd::Zero(nx, nx);
  p.terminal.q = VectorXd::Zero(nx);
  p.terminal.D.resize(0, nx);
  p.terminal.lower.resize(0);
  p.terminal.upper.resize(0);
  p.terminal.x_lower = VectorXd::Constant(nx, -infinity);
  p.terminal.x_upper = VectorXd::Constant(nx, infinity);
  return p;
}

bool StageQp::is_valid() const {
  if (nx <= 0 || nu <= 0 || stages.empty() || !vector_ok(x0, nx, false)) return false;
  for (Index i = 0; i < horizon(); ++i) {
    const Stage& s = stages[static_cast<std::size_t>(i)];
    const Index nc = s.D.rows();
    if (!matrix_ok(s.A, nx, nx) || !matrix_ok(s.B, nx, nu) || !vector_ok(s.c, nx, false) ||
        !matrix_ok(s.Q, nx, nx) || !matrix_ok(s.R, nu, nu) ||
        (s.S.size() != 0 && !matrix_ok(s.S, nu, nx)) || !vector_ok(s.q, nx, false) ||
        !vector_ok(s.r, nu, false) || !matrix_ok(s.D, nc, nx) || !matrix_ok(s.E, nc, nu) ||
        !vector_ok(s.lower, nc, true) || !vector_ok(s.upper, nc, true) ||
        !vector_ok(s.u_lower, nu, true) || !vector_ok(s.u_upper, nu, true) ||
        !vector_ok(s.x_lower, nx, true) || !vector_ok(s.x_upper, nx, true))
      return false;
    if (i == 0 && ((s.x_lower.array() > -infinity).any() || (s.x_upper.array() < infinity).any()))
      return false;
    if (soft_problem(s.soft_linear, s.soft_quadratic, s.D.rows(), &s.E, i == 0) != nullptr)
      return false;
  }
  const Index nc = terminal.D.rows();
  if (soft_problem(terminal.soft_linear, terminal.soft_quadratic, nc, nullptr, false) != nullptr)
    return false;
  return matrix_ok(terminal.Q, nx, nx) && vector_ok(terminal.q, nx, false) &&
         matrix_ok(terminal.D, nc, nx) && vector_ok(terminal.lower, nc, true) &&
         vector_ok(terminal.upper, nc, true) && vector_ok(terminal.x_lower, nx, true) &&
         vector_ok(terminal.x_upper, nx, true);
}

void StageQp::validate() const {
  if (is_valid()) return;
  if (nx <= 0 || nu <= 0) fail("", "nx and nu must be positive");
  if (stages.empty()) fail("", "horizon must be at least 1");
  vec("", "x0", x0, nx, false);
  for (Index i = 0; i < horizon(); ++i) {
    const Stage& s = stages[static_cast<std::size_t>(i)];
    const std::string at = "stage " + std::to_string(i) + ": ";
    mat(at, "A", s.A, nx, nx);
    mat(at, "B", s.B, nx, nu);
    vec(at, "c", s.c, nx, false);
    mat(at, "Q", s.Q, nx, nx);
    mat(at, "R", s.R, nu, nu);
    if (s.S.size() != 0) mat(at, "S", s.S, nu, nx);
    vec(at, "q", s.q, nx, false);
    vec(at, "r", s.r, nu, false);
    const Index nc = s.D.rows();
    mat(at, "D", s.D, nc, nx);
    mat(at, "E", s.E, nc, nu);
    vec(at, "lower", s.lower, nc, true);
    vec(at, "upper", s.upper, nc, true);
    vec(at, "u_lower", s.u_lower, nu, true);
    vec(at, "u_upper", s.u_upper, nu, true);
    vec(at, "x_lower", s.x_lower, nx, true);
    vec(at, "x_upper", s.x_upper, nx, true);
    if (i == 0 && ((s.x_lower.array() > -infinity).any() || (s.x_upper.array() < infinity).any()))
      fail(at, "x_lower/x_upper must be infinite at stage 0 (x0 is given, not a variable)");
    if (const char* why = soft_problem(s.soft_linear, s.soft_quadratic, nc, &s.E, i == 0))
      fail(at, why);
  }
  const std::string at = "terminal: ";
  mat(at, "Q", terminal.Q, nx, nx);
  vec(at, "q", terminal.q, nx, false);
  const Index nc = terminal.D.rows();
  mat(at, "D", terminal.D, nc, nx);
  vec(at, "lower", terminal.lower, nc, true);
  vec(at, "upper", terminal.upper, nc, true);
  vec(at, "x_lower", terminal.x_lower, nx, true);
  vec(at, "x_upper", terminal.x_upper, nx, true);
  if (const char* why =
          soft_problem(terminal.soft_linear, terminal.soft_quadratic, nc, nullptr, false))
    fail(at, why);
}

bool StageQp::has_soft_rows() const {
  for (const Stage& s : stages)
    for (Index j = 0; j < s.soft_linear.size(); ++j)
      if (is_soft_row(s.soft_linear, s.soft_quadratic, j)) return true;
  for (Index j = 0; j < terminal.soft_linear.size(); ++j)
    if (is_soft_row(terminal.soft_linear, terminal.soft_quadratic, j)) return true;
  return false;
}

void simulate(const StageQp& qp, const Eigen::Ref<const VectorXd>& U, MatrixXd& X) {
  const Index N = qp.horizon();
  X.resize(qp.nx, N + 1);
  X.col(0) = qp.x0;
  for (Index i = 0; i < N; ++i) {
    const Stage& s = qp.stages[static_cast<std::size_t>(i)];
    // One product per statement: a sum of two products would be evaluated via a temporary.
    X.col(i + 1) = s.c;
    X.col(i + 1).noalias() += s.A * X.col(i);
    X.col(i + 1).noalias() += s.B * U.segment(i * qp.nu, qp.nu);
  }
}

double stage_cost(const StageQp& qp, const Eigen::Ref<const VectorXd>& U, const MatrixXd& X) {
  double J = 0.0;
  for (Index i = 0; i < qp.horizon(); ++i) {
    const Stage& s = qp.stages[static_cast<std::size_t>(i)];
    const VectorXd x = X.col(i);
    const VectorXd u = U.segment(i * qp.nu, qp.nu);
    J += 0.5 * x.dot(s.Q * x) + s.q.dot(x) + 0.5 * u.dot(s.R * u) + s.r.dot(u);
    if (s.S.size() != 0) J += u.dot(s.S * x);
  }
  const VectorXd xN = X.col(qp.horizon());
  return J + 0.5 * xN.dot(qp.terminal.Q * xN) + qp.terminal.q.dot(xN);
}

}  // namespace gpmpc::qp
