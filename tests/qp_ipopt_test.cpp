// The bundled QP solvers against a second, independent solver: Ipopt (interior point, exact
// Hessian) on the same QPs: dense ones, condensed stage-structured ones and (with CHOLMOD)
// random sparse ones with equality and inequality rows and multiple-shooting ones with
// input-rate rows.
#include <gtest/gtest.h>

#include <IpIpoptApplication.hpp>
#include <IpTNLP.hpp>
#include <random>

#include "gpmpc/qp/dense/stage_solver.hpp"
#include "gpmpc/qp/qp.hpp"
#include "gpmpc/qp/sparse/stage_solver.hpp"
#include "support/random_qp.hpp"
#ifdef GPMPC_WITH_CHOLMOD
#include "gpmpc/qp/cholmod/solver.hpp"
#include "gpmpc/qp/multiple_shooting.hpp"
#endif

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

IpoptAnswer solve_with_ipopt(const qp::dense::Qp& qp, double tol = 1e-14) {
  Ipopt::SmartPtr<Ipopt::IpoptApplication> app = IpoptApplicationFactory();
  app->Options()->SetStringValue("sb", "yes");
  app->Options()->SetIntegerValue("print_level", 0);
  // Weakly active constraints (zero multiplier) sit at distance ~sqrt(μ) from their bound in
  // an interior-point solution: the default tol 1e-14 puts that at 1e-7, below the 1e-6
  // checked below.
  app->Options()->SetNumericValue("tol", tol);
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

// The exact-penalty problem of a stage QP with soft rows, written out independently of
// qp/soft_lifting.hpp: variables (U, σ); each soft row j of the condensed hard problem becomes
// aᵀU − σ ≤ upper and lower ≤ aᵀU + σ, σ ≥ 0, with ρ1 σ + ½ρ2 σ² in the cost. Slacks in the
// order of SoftLifting::recover() (stage 1's soft rows, …, the terminal's).
qp::dense::Qp soft_reference(const qp::StageQp& soft) {
  const qp::StageQp hard = test::hardened(soft);
  qp::Condenser condenser;
  qp::dense::Qp d;
  condenser.setup(hard, d);
  struct SoftRow {
    Index row;
    double rho1, rho2;
  };
  std::vector<SoftRow> rows;
  for (Index i = 1; i <= soft.horizon(); ++i) {
    const bool terminal = i == soft.horizon();
    const VectorXd& l1 =
        terminal ? soft.terminal.soft_linear : soft.stages[std::size_t(i)].soft_linear;
    const VectorXd& l2 =
        terminal ? soft.terminal.soft_quadratic : soft.stages[std::size_t(i)].soft_quadratic;
    for (Index j = 0; j < l1.size(); ++j)
      if (l1[j] != 0 || l2[j] != 0) rows.push_back({condenser.polytope_row(i) + j, l1[j], l2[j]});
  }
  const Index n = d.n(), m = d.m(), ns = Index(rows.size());
  qp::dense::Qp out = qp::dense::Qp::sized(n + ns, m + ns);
  out.H.setZero();
  out.H.topLeftCorner(n, n) = d.H;
  out.f.head(n) = d.f;
  out.A.setZero();
  out.A.topLeftCorner(m, n) = d.A;
  out.lower.head(m) = d.lower;
  out.upper.head(m) = d.upper;
  out.lb.head(n) = d.lb;
  out.ub.head(n) = d.ub;
  for (Index t = 0; t < ns; ++t) {
    const SoftRow& r = rows[std::size_t(t)];
    out.H(n + t, n + t) = r.rho2;
    out.f[n + t] = r.rho1;
    out.lb[n + t] = 0;
    out.ub[n + t] = qp::infinity;
    out.A(r.row, n + t) = -1;  // aᵀU − σ ≤ upper
    out.lower[r.row] = -qp::infinity;
    out.A.row(m + t).head(n) = d.A.row(r.row);
    out.A(m + t, n + t) = 1;  // lower ≤ aᵀU + σ
    out.lower[m + t] = d.lower[r.row];
    out.upper[m + t] = qp::infinity;
  }
  return out;
}

// Both bundled solvers on soft stage QPs (one- and two-sided soft rows, with and without a
// hard version that is infeasible) against Ipopt on the written-out penalty problem.
TEST(QpVersusIpopt, SoftStageQpsAgree) {
  std::mt19937_64 rng(79);
  for (int trial = 0; trial < 4; ++trial) {
    const bool conflicting = trial % 2 == 1;
    const qp::StageQp soft =
        test::with_soft_rows(test::random_stage_qp(rng, 3, 2, 10), rng, 2, 2.0, 0.5, conflicting);
    const qp::dense::Qp reference = soft_reference(soft);
    const IpoptAnswer ip = solve_with_ipopt(reference);
    ASSERT_EQ(ip.status, Ipopt::Solve_Succeeded) << "trial " << trial;
    const Index n = soft.horizon() * soft.nu;
    const VectorXd ip_slack = ip.x.tail(ip.x.size() - n);
    ASSERT_GT(ip_slack.maxCoeff(), 1e-3) << "the soft rows must bind, trial " << trial;
    qp::CondensingSolver dense;
    qp::RiccatiSolver sparse;
    for (qp::StageQpSolver* solver :
         {static_cast<qp::StageQpSolver*>(&dense), static_cast<qp::StageQpSolver*>(&sparse)}) {
      solver->setup(soft);
      ASSERT_EQ(solver->solve(), qp::Status::optimal) << "trial " << trial;
      const qp::StageSolution& sol = solver->solution();
      EXPECT_LT((sol.u - ip.x.head(n)).cwiseAbs().maxCoeff(), 1e-6) << "trial " << trial;
      ASSERT_EQ(sol.slack.size(), ip_slack.size());
      EXPECT_LT((sol.slack - ip_slack).cwiseAbs().maxCoeff(), 1e-6) << "trial " << trial;
      EXPECT_NEAR(sol.max_slack, ip_slack.maxCoeff(), 1e-6);
    }
  }
}

// The hard version of a soft problem whose terminal rows contradict each other: both stage
// solvers (and Ipopt) report it infeasible, the soft one is solved.
TEST(QpVersusIpopt, StageSolversReportAnInfeasibleHardQp) {
  std::mt19937_64 rng(80);
  const qp::StageQp soft =
      test::with_soft_rows(test::random_stage_qp(rng, 3, 2, 8), rng, 1, 1.0, 1.0, true);
  const qp::StageQp hard = test::hardened(soft);
  qp::CondensingSolver dense;
  qp::RiccatiSolver sparse;
  for (qp::StageQpSolver* solver :
       {static_cast<qp::StageQpSolver*>(&dense), static_cast<qp::StageQpSolver*>(&sparse)}) {
    solver->setup(hard);
    EXPECT_EQ(solver->solve(), qp::Status::infeasible);
    solver->setup(soft);
    EXPECT_EQ(solver->solve(), qp::Status::optimal);
    EXPECT_GE(solver->solution().max_slack, 0.5 - 1e-9);  // d·x ≤ −0.5 and d·x ≥ 0.5
  }
  qp::Condenser condenser;
  qp::dense::Qp condensed;
  condenser.setup(hard, condensed);
  EXPECT_EQ(solve_with_ipopt(condensed).status, Ipopt::Infeasible_Problem_Detected);
}

#ifdef GPMPC_WITH_CHOLMOD
// Random sparse QPs with many equality rows (p_equality 0.2) besides active inequalities.
TEST(QpVersusIpopt, SparseQpsWithEqualityAndInequalityRowsAgree) {
  std::mt19937_64 rng(81);
  test::KnownQpSettings o;
  o.p_equality = 0.2;
  for (auto [n, m] : {std::pair<Index, Index>{60, 30}, {150, 80}, {300, 150}}) {
    const test::KnownSparseQp known = test::random_known_sparse_qp(rng, n, m, 4, 2, o);
    qp::cholmod::Solver solver(known.qp);
    ASSERT_EQ(solver.solve(), qp::Status::optimal) << n << "x" << m;
    const qp::dense::Qp dense = known.qp.to_dense();
    const IpoptAnswer ip = solve_with_ipopt(dense);
    ASSERT_EQ(ip.status, Ipopt::Solve_Succeeded) << n << "x" << m;
    EXPECT_LT((solver.result().x - ip.x).cwiseAbs().maxCoeff(), 1e-6) << n << "x" << m;
    EXPECT_LT((solver.result().x - known.x).cwiseAbs().maxCoeff(), 1e-8) << n << "x" << m;
    const double obj = constant_free_objective(dense, solver.result().x);
    EXPECT_NEAR(obj, ip.objective, 1e-8 * (1 + std::abs(obj)));
  }
}

// The multiple-shooting QArm problem with input-rate rows (dynamics as equalities, rows that
// couple stages): both solvers on the same sparse QP.
TEST(QpVersusIpopt, MultipleShootingWithRateRowsAgrees) {
  std::mt19937_64 rng(82);
  const qp::StageQp stage = test::qarm_stage_qp(rng, 15);
  qp::RateLimits rates;
  rates.delta = VectorXd::Constant(stage.nu, 2.0);
  rates.u_previous = VectorXd::Zero(stage.nu);
  const qp::cholmod::Qp ms = qp::multiple_shooting_qp(stage, rates);
  qp::cholmod::Solver solver(ms);
  ASSERT_EQ(solver.solve(), qp::Status::optimal);
  const qp::dense::Qp dense = ms.to_dense();
  // At tol 1e-14 Ipopt stops on a too small search direction (the QArm's weights span 1e-2 to
  // 1e3); 1e-10 is reached, and leaves weakly active constraints within ~1e-5·scale.
  const IpoptAnswer ip = solve_with_ipopt(dense, 1e-10);
  ASSERT_EQ(ip.status, Ipopt::Solve_Succeeded);
  EXPECT_LT((solver.result().x - ip.x).cwiseAbs().maxCoeff(), 1e-6);
  const double obj = constant_free_objective(dense, solver.result().x);
  EXPECT_NEAR(obj, ip.objective, 1e-8 * (1 + std::abs(obj)));
}
#endif

}  // namespace
}  // namespace gpmpc
