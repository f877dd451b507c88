// Benchmarks of Algorithm 1 (LPV-EM) in closed loop: per control step the total time, the QP
// time, the simulation (12) time and the iterations, on a QArm-sized and a Van der Pol-sized
// problem. Each benchmark iteration is one control step; the state then moves on with the
// nominal model, so the controller sees a real closed loop (shifted warm starts, (30)).
// Beside them, the reference solver's unit of work on the same QArm-sized problem: one
// evaluation of the NMPC program (22) (cost, constraints, and their exact derivatives), what
// Ipopt asks for at every iteration.
// Run with --benchmark_repetitions=5 --benchmark_report_aggregates_only=true.
#include <benchmark/benchmark.h>

#include <algorithm>
#include <cmath>
#include <memory>
#include <random>
#include <stdexcept>
#include <string>

#include "gpmpc/mpc/lpv_mpc.hpp"
#include "gpmpc/mpc/lqr.hpp"
#include "gpmpc/mpc/nlp.hpp"
#ifdef GPMPC_WITH_CHOLMOD
#include "gpmpc/qp/cholmod/stage_solver.hpp"
#endif
#include "support/mpc_setups.hpp"
#include "support/random_models.hpp"

namespace {

using namespace gpmpc;

/// QArm-sized problem: 4 joints as double integrators (exact ZOH, Ts = 0.1), x = (q, q̇),
/// a random 3-output GP on w̃ = (q2, q3, q̇, u) entering the first three accelerations
/// through Bd = B(:, 1:3), dictionaries 200/30/100; Q = 10·I4 on q, R = 0.01·I4,
/// U = [−10, 10]⁴ with pu = 95.45 %, Np = 50; K = 0 or the paper's LQR gain.
struct QarmProblem {
  static constexpr double ts = 0.1;
  MatrixXd a = MatrixXd::Identity(8, 8), b = MatrixXd::Zero(8, 4);
  std::shared_ptr<const GpModel> gp;
  GpSystem system;
  MpcProblem problem;

  explicit QarmProblem(bool lqr) : system(make(lqr)), problem(system, 50) {
    problem.set_weights(10.0 * MatrixXd::Identity(4, 4), 0.01 * MatrixXd::Identity(4, 4));
    problem.set_input_constraints(
        Polytope::box(VectorXd::Constant(4, -10.0), VectorXd::Constant(4, 10.0)), 0.9545);
  }
  GpSystem make(bool lqr) {
    for (Index j = 0; j < 4; ++j) {
      a(j, 4 + j) = ts;
      b(j, j) = 0.5 * ts * ts;
      b(4 + j, j) = ts;
    }
    std::mt19937_64 rng(4242);
    gp = std::make_shared<const GpModel>(test::random_gp_model(rng, 10, {200, 30, 100}));
    MatrixXd s = MatrixXd::Zero(10, 12);  // w = (q1..q4, q̇1..q̇4, u1..u4)
    const Index picked[10] = {1, 2, 4, 5, 6, 7, 8, 9, 10, 11};
    for (Index i = 0; i < 10; ++i) s(i, picked[i]) = 1.0;
    GpSystem sys(test::linear_dynamics(a, b), gp, b.leftCols(3), s);
    MatrixXd c = MatrixXd::Zero(4, 8);
    c.leftCols(4).setIdentity();
    sys.set_output_matrix(c);
    if (lqr) {
      VectorXd qd(8);
      qd << 1, 10, 100, 0.1, 1, 1, 1, 1;
      sys.set_feedback_gain(dlqr(a, b, qd.asDiagonal(), MatrixXd::Identity(4, 4)).gain);
    }
    return sys;
  }
  static void reference(Index k, Eigen::Ref<VectorXd> r) {
    const double t = ts * double(k);
    for (Index j = 0; j < 4; ++j) r[j] = 0.3 * std::sin(0.5 * t + double(j));
  }
};

/// Van der Pol-sized problem (method.md §7): explicit Euler, Ts = 0.02, a random GP on x2
/// with m points (20 by default) entering ẋ2, Q = 10⁴·I2, R = 0.1, K = 0, no constraints,
/// horizon Np (50 by default).
struct VanDerPolProblem {
  static constexpr double ts = 0.02;
  std::shared_ptr<const GpModel> gp;
  GpSystem system;
  MpcProblem problem;

  explicit VanDerPolProblem(Index np = 50, Index m = 20) : system(make(m)), problem(system, np) {
    problem.set_weights(1e4 * MatrixXd::Identity(2, 2), MatrixXd::Constant(1, 1, 0.1));
  }
  GpSystem make(Index m) {
    std::mt19937_64 rng(77);
    gp = std::make_shared<const GpModel>(test::random_gp_model(rng, 1, {m}));
    NominalDynamics f(2, 1, [](const auto& x, const auto& u, auto& xn) {
      xn[0] = x[0] + ts * x[1];
      xn[1] = x[1] + ts * ((1.0 - x[0] * x[0]) * x[1] - x[0] + u[0]);
    });
    return GpSystem(f, gp, (MatrixXd(2, 1) << 0.0, ts).finished(),
                    (MatrixXd(1, 3) << 0.0, 1.0, 0.0).finished());
  }
  static void reference(Index k, Eigen::Ref<VectorXd> r) {
    const double t = ts * double(k);
    r << std::sin(t), std::cos(t);
  }
};

/// Runs state.iterations() closed-loop steps of LPV-EM from x0 and reports the per-step
/// means: total, QP and simulation time, iterations, and the per-iteration QP/simulation time;
/// the number of steps that ended at nloop without converging, and the largest change of the
/// applied input between steps.
/// `solver`: the QP solver (null: the default one).
template <typename P>
void closed_loop_steps(benchmark::State& state, P& p, const LpvSettings& settings, VectorXd x,
                       std::unique_ptr<qp::StageQpSolver> solver = nullptr) {
  LpvMpc lpv(p.problem, settings, std::move(solver));
  const GpSystem& sys = p.system;
  const Index np = p.problem.horizon(), ny = sys.output_dim();
  MatrixXd window(ny, np);
  VectorXd xn(sys.state_dim());
  Index k = 0;
  double total = 0, qp = 0, sim = 0, max_input_change = 0;
  VectorXd u_before = VectorXd::Zero(sys.input_dim());
  long iterations = 0, steps = 0, failures = 0, not_converged = 0;
  std::string first_failure;
  for (auto _ : state) {
    for (Index i = 0; i < np; ++i) P::reference(k + 1 + i, window.col(i));
    const LpvResult& r = lpv.step(x, window);
    if (r.status != LpvStatus::converged && r.status != LpvStatus::not_converged && failures++ == 0)
      first_failure = "step " + std::to_string(k) + ": " + to_string(r.status) + " (QP " +
                      qp::to_string(r.qp_status) + ")";
    if (r.status == LpvStatus::not_converged) ++not_converged;
    total += r.total_time_s;
    qp += r.qp_time_s;
    sim += r.simulation_time_s;
    iterations += r.iterations;
    ++steps;
    if (k > 0)
      max_input_change = std::max(max_input_change, (r.input - u_before).cwiseAbs().maxCoeff());
    u_before = r.input;
    sys.nominal().evaluate(x, r.input, xn);  // the plant: the nominal model
    x.swap(xn);
    ++k;
  }
  if (failures > 0) {
    const std::string message =
        std::to_string(failures) + " failed LPV-EM steps, first at " + first_failure;
    state.SkipWithError(message.c_str());
  }
  const double n = double(steps);
  state.counters["total_s"] = total / n;
  state.counters["qp_s"] = qp / n;
  state.counters["sim_s"] = sim / n;
  state.counters["iterations"] = double(iterations) / n;
  state.counters["not_converged"] = double(not_converged);
  state.counters["max_input_change"] = max_input_change;  // max_k ‖u(k) − u(k−1)‖∞
  state.counters["qp_per_iteration_s"] = qp / double(iterations);
  state.counters["sim_per_iteration_s"] = sim / double(iterations);
  state.counters["total_per_iteration_s"] = total / double(iterations);
}

/// QArm, LPV-EM with the paper's settings (εp = 1e-3, nloop = 20, nacc = 10); arg: 1 = LQR K.
void BM_QarmLpvEmStep(benchmark::State& state) {
  QarmProblem p(state.range(0) != 0);
  LpvSettings s;
  s.max_iterations = 20;
  s.acceleration_iterations = 10;
  VectorXd x0 = VectorXd::Zero(8);
  closed_loop_steps(state, p, s, x0);
}
BENCHMARK(BM_QarmLpvEmStep)->Arg(0)->Arg(1)->Iterations(30)->Unit(benchmark::kMillisecond);

/// Van der Pol, LPV-EM with the paper's settings (εp = 1e-3, nloop = 10, nacc = 5).
void BM_VanDerPolLpvEmStep(benchmark::State& state) {
  VanDerPolProblem p;
  LpvSettings s;
  s.max_iterations = 10;
  s.acceleration_iterations = 5;
  closed_loop_steps(state, p, s, (VectorXd(2) << 0.0, 1.0).finished());
}
BENCHMARK(BM_VanDerPolLpvEmStep)->Iterations(200)->Unit(benchmark::kMicrosecond);

/// What input-rate limits cost with the default solver of a rate-limited problem (condensing,
/// the rate rows on U): the steps of BM_VanDerPolLpvEmStep (arg 0) and BM_QarmLpvEmStep without
/// state constraints (arg 1), with |Δu| ≤ 0.3 and |Δu| ≤ 1.5 per step, against the Riccati
/// default of the same problems without limits in the plain benchmarks.
void BM_LpvEmStepRateLimited(benchmark::State& state) {
  LpvSettings s;
  if (state.range(0) == 0) {
    VanDerPolProblem p;
    p.problem.set_input_rate_limits(VectorXd::Constant(1, 0.3));
    s.max_iterations = 10;
    s.acceleration_iterations = 5;
    closed_loop_steps(state, p, s, (VectorXd(2) << 0.0, 1.0).finished());
  } else {
    QarmProblem p(false);
    p.problem.set_input_rate_limits(VectorXd::Constant(4, 1.5));
    s.max_iterations = 20;
    s.acceleration_iterations = 10;
    closed_loop_steps(state, p, s, VectorXd::Zero(8));
  }
}
BENCHMARK(BM_LpvEmStepRateLimited)->Arg(0)->Iterations(200)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_LpvEmStepRateLimited)->Arg(1)->Iterations(30)->Unit(benchmark::kMillisecond);

#ifdef GPMPC_WITH_CHOLMOD
/// What input-rate limits cost: the step of BM_VanDerPolLpvEmStep with the multiple-shooting
/// solver, the one that takes them; arg 0: without limits (the solver alone), 1: with |Δu| ≤ 0.3
/// (the unlimited loop's largest change is 0.92: see the counter max_input_change). (The QArm's
/// cost weights the joint angles only: its stage Hessians are singular, which the multiple-shooting
/// solver does not take.)
void BM_VanDerPolLpvEmStepMultipleShooting(benchmark::State& state) {
  VanDerPolProblem p;
  if (state.range(0) != 0) p.problem.set_input_rate_limits(VectorXd::Constant(1, 0.3));
  LpvSettings s;
  s.max_iterations = 10;
  s.acceleration_iterations = 5;
  closed_loop_steps(state, p, s, (VectorXd(2) << 0.0, 1.0).finished(),
                    std::make_unique<qp::MultipleShootingSolver>());
}
BENCHMARK(BM_VanDerPolLpvEmStepMultipleShooting)
    ->Arg(0)
    ->Arg(1)
    ->Iterations(200)
    ->Unit(benchmark::kMicrosecond);
#endif

/// How a step's cost grows: the Van der Pol LPV-EM step of BM_VanDerPolLpvEmStep against the
/// horizon Np (first argument, m = 20) and the dictionary size m (second argument, Np = 50).
/// Per iteration the Riccati QP is O(Np) and the exact moments O(Np·m²); the table with the
/// fitted exponents comes from benchmarks/scaling_table.py (docs/performance.md).
void BM_VanDerPolLpvEmScaling(benchmark::State& state) {
  VanDerPolProblem p(state.range(0), state.range(1));
  LpvSettings s;
  s.max_iterations = 10;
  s.acceleration_iterations = 5;
  closed_loop_steps(state, p, s, (VectorXd(2) << 0.0, 1.0).finished());
}
BENCHMARK(BM_VanDerPolLpvEmScaling)
    ->ArgsProduct({{25, 50, 100, 200, 400}, {20}})
    ->ArgsProduct({{50}, {10, 30, 100, 300}})
    ->Iterations(100)
    ->Unit(benchmark::kMillisecond);

/// QArm (LQR K), the NMPC program (22) at a fixed plan: Arg(0) the propagation (12) and the
/// cost and constraints only, Arg(1) with the gradient and the constraint Jacobian; Arg(1)'s
/// second argument: 0 = Taylor (NL-Taylor), 1 = exact moments (NL-EM).
void BM_QarmNlpEvaluate(benchmark::State& state) {
  QarmProblem p(true);
  const MomentMethod method = state.range(1) ? MomentMethod::exact : MomentMethod::taylor;
  GpMpcNlp nlp(p.problem, method);
  MatrixXd window(4, 50);
  for (Index i = 0; i < 50; ++i) QarmProblem::reference(i + 1, window.col(i));
  nlp.set_data(VectorXd::Zero(8), window);
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> u(-3.0, 3.0);
  VectorXd plan(nlp.num_variables());
  for (Index k = 0; k < plan.size(); ++k) plan[k] = u(rng);
  VectorXd gradient(nlp.num_variables()), g(nlp.num_constraints());
  MatrixXd jacobian(nlp.num_constraints(), nlp.num_variables());
  const bool derivatives = state.range(0) != 0;
  double cost = 0;
  for (auto _ : state) {
    const PropagationStatus s = derivatives ? nlp.evaluate(plan, cost, &gradient, &g, &jacobian)
                                            : nlp.evaluate(plan, cost, nullptr, &g);
    if (s != PropagationStatus::success) {
      state.SkipWithError(to_string(s));
      break;
    }
    benchmark::DoNotOptimize(cost);
  }
}
BENCHMARK(BM_QarmNlpEvaluate)
    ->Args({0, 0})
    ->Args({1, 0})
    ->Args({1, 1})
    ->Unit(benchmark::kMillisecond);

}  // namespace
