// The bundled QP solver against a second, independent solver: Ipopt (interior point, exact
// Hessian) on the same dense QPs, including condensed stage-structured ones.
#include <gtest/gtest.h>

#include <IpIpoptApplication.hpp>
#include <IpTNLP.hpp>
#include <random>

#include "gpmpc/qp/qp.hpp"
#include "support/random_qp.hpp"

namespace gpmpc {
namespace {

/// min ½xᵀHx + fᵀx s.t. lower ≤ Ax ≤ upper, lb ≤ x ≤ ub, as an Ipopt TNLP.
class QpProgram : public Ipopt::TNLP {
 public:
  explicit QpProgram(const qp::dense::Qp& qp) : qp_(qp) {}
  bool get_nlp_info(Ipopt::Index& n, Ipopt::Index& m, Ipopt::Index& nnz_jac, Ipopt::Index& nnz_h,
                    IndexStyleEnum& style) override {
    n = Ipopt::Index(qp_.n());
    m = Ipopt::Index(qp_.m());
    nnz_jac = n * m;
    nnz_h = n * (n + 1) / 2;
    style = C_STYLE;
    return true;
  }
  bool get_bounds_info(Ipopt::Index n, Ipopt::Number* xl, Ipopt::Number* xu, Ipopt::Index m,
                       Ipopt::Number* gl, Ipopt::Number* gu) override {
    auto cap = [](double v) { return std::max(-1e19, std::min(1e19, v)); };
    for (Ipopt::Index k = 0; k < n; ++k) xl[k] = cap(qp_.lb[k]), xu[k] = cap(qp_.ub[k]);
    for (Ipopt::Index r = 0; r < m; ++r) gl[r] = cap(qp_.lower[r]), gu[r] = cap(qp_.upper[r]);
    return true;
  }
  bool get_starting_point(Ipopt::Index n, bool, Ipopt::Number* x, bool, Ipopt::Number*,
                          Ipopt::Number*, Ipopt::Index, bool, Ipopt::Number*) override {
    for (Ipopt::Index k = 0; k < n; ++k) x[k] = 0;
    return true;
  }
  bool eval_f(Ipopt::Index n, const Ipopt::Number* x, bool, Ipopt::Number& f) override {
    const Eigen::Map<const VectorXd> v(x, n);
    f = 0.5 * v.dot(qp_.H * v) + qp_.f.dot(v);
    return true;
  }
  bool eval_grad_f(Ipopt::Index n, const Ipopt::Number* x, bool, Ipopt::Number* g) override {
    Eigen::Map<VectorXd>(g, n) = qp_.H * Eigen::Map<const VectorXd>(x, n) + qp_.f;
    return true;
  }
  bool eval_g(Ipopt::Index n, const Ipopt::Number* x, bool, Ipopt::Index m,
              Ipopt::Number* g) override {
    Eigen::Map<VectorXd>(g, m) = qp_.A * Eigen::Map<const VectorXd>(x, n);
    return true;
  }
  bool eval_jac_g(Ipopt::Index n, const Ipopt::Number*, bool, Ipopt::Index m, Ipopt::Index,
                  Ipopt::Index* rows, Ipopt::Index* cols, Ipopt::Number* values) override {
    Ipopt::Index e = 0;
    for (Ipopt::Index r = 0; r < m; ++r)
      for (Ipopt::Index c = 0; c < n; ++c, ++e) {
        if (values)
          values[e] = qp_.A(r, c);
        else
          rows[e] = r, cols[e] = c;
      }
    return true;
  }
  bool eval_h(Ipopt::Index n, const Ipopt::Number*, bool, Ipopt::Number sigma, Ipopt::Index,
              const Ipopt::Number*, bool, Ipopt::Index, Ipopt::Index* rows, Ipopt::Index* cols,
              Ipopt::Number* values) override {
    Ipopt::Index e = 0;
    for (Ipopt::Index r = 0; r < n; ++r)
      for (Ipopt::Index c = 0; c <= r; ++c, ++e) {
        if (values)
          values[e] = sigma * qp_.H(r, c);
        else
          rows[e] = r, cols[e] = c;
      }
    return true;
  }
  void finalize_solution(Ipopt::SolverReturn, Ipopt::Index n, const Ipopt::Number* x,
                         const Ipopt::Number*, const Ipopt::Number*, Ipopt::Index,
                         const Ipopt::Number*, const Ipopt::Number*, Ipopt::Number obj,
                         const Ipopt::IpoptData*, Ipopt::IpoptCalculatedQuantities*) override {
    solution = Eigen::Map<const VectorXd>(x, n);
    objective = obj;
  }
  VectorXd solution;
  double objective = 0;

 private:
  const qp::dense::Qp& qp_;
};

struct IpoptAnswer {
  Ipopt::ApplicationReturnStatus status;
  VectorXd x;
  double objective;
};

IpoptAnswer solve_with_ipopt(const qp::dense::Qp& qp) {
  Ipopt::SmartPtr<Ipopt::IpoptApplication> app = IpoptApplicationFactory();
  app->Options()->SetStringValue("sb", "yes");
  app->Options()->SetIntegerValue("print_level", 0);
  // Weakly active constraints (zero multiplier) sit at distance ~sqrt(μ) from their bound in
  // an interior-point solution: tol 1e-14 puts that at 1e-7, below the 1e-6 checked below.
  app->Options()->SetNumericValue("tol", 1e-14);
  // Ipopt relaxes bounds by 1e-8 and accepts 1e-4 constraint violation by default: an
  // objective below the true optimum. Solve the original problem to full accuracy.
  app->Options()->SetNumericValue("bound_relax_factor", 0.0);
  app->Options()->SetNumericValue("constr_viol_tol", 1e-11);
  app->Options()->SetStringValue("hessian_constant", "yes");
  app->Options()->SetStringValue("jac_c_constant", "yes");
  app->Options()->SetStringValue("jac_d_constant", "yes");
  app->Initialize();
  Ipopt::SmartPtr<QpProgram> program = new QpProgram(qp);
  const auto status = app->OptimizeTNLP(program);
  return {status, program->solution, program->objective};
}

double constant_free_objective(const qp::dense::Qp& qp, const VectorXd& x) {
  return 0.5 * x.dot(qp.H * x) + qp.f.dot(x);
}

TEST(QpVersusIpopt, RandomQpsAgree) {
  std::mt19937_64 rng(77);
  for (auto [n, m] : {std::pair<Index, Index>{8, 5}, {20, 30}, {40, 20}, {60, 60}}) {
    const test::KnownQp known = test::random_known_qp(rng, n, m);
    qp::dense::Solver solver;
    solver.setup(known.qp);
    ASSERT_EQ(solver.solve(), qp::Status::optimal);
    const IpoptAnswer ip = solve_with_ipopt(known.qp);
    ASSERT_EQ(ip.status, Ipopt::Solve_Succeeded) << n << "x" << m;
    // Interior-point accuracy at tol 1e-14: ~1e-7 in x at weakly active constraints;
    // the QP was built backwards from its solution, so both are also checked against it.
    EXPECT_LT((solver.result().x - ip.x).cwiseAbs().maxCoeff(), 1e-6) << n << "x" << m;
    EXPECT_LT((ip.x - known.x).cwiseAbs().maxCoeff(), 1e-6) << n << "x" << m;
    EXPECT_LT((solver.result().x - known.x).cwiseAbs().maxCoeff(), 1e-8) << n << "x" << m;
    const double obj = constant_free_objective(known.qp, solver.result().x);
    EXPECT_NEAR(obj, ip.objective, 1e-8 * (1 + std::abs(obj)));
  }
}

TEST(QpVersusIpopt, CondensedStageQpsAgree) {
  std::mt19937_64 rng(78);
  for (int trial = 0; trial < 3; ++trial) {
    const qp::StageQp stage = test::random_stage_qp(rng, 3, 2, 12);
    qp::CondensingSolver solver;
    solver.setup(stage);
    ASSERT_EQ(solver.solve(), qp::Status::optimal);
    const IpoptAnswer ip = solve_with_ipopt(solver.condensed());
    ASSERT_EQ(ip.status, Ipopt::Solve_Succeeded);
    EXPECT_LT((solver.solution().u - ip.x).cwiseAbs().maxCoeff(), 1e-6) << "trial " << trial;
  }
}

TEST(QpVersusIpopt, BothReportAnInfeasibleQp) {
  qp::dense::Qp qp = qp::dense::Qp::sized(2, 2);
  qp.A << 1, 1, 1, 1;
  qp.upper[0] = -1;  // x1 + x2 ≤ −1
  qp.lower[1] = 1;   // x1 + x2 ≥ 1
  qp::dense::Solver solver;
  solver.setup(qp);
  EXPECT_EQ(solver.solve(), qp::Status::infeasible);
  EXPECT_EQ(solve_with_ipopt(qp).status, Ipopt::Infeasible_Problem_Detected);
}

}  // namespace
}  // namespace gpmpc
