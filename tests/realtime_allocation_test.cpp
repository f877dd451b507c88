// The real-time path does not allocate: after setup, the moments of every
// method, one horizon propagation (12), a warm QP solve with the dense and with the sparse
// solver, and LPV-MPC iterations (Algorithm 1) make zero heap allocations. The one place that
// shows the whole path; component suites keep narrower checks of their own (moments_test:
// PSD projection and Σw = 0; qp_test / qp_sparse_test: condensing, the StageQpSolver interface).
//
// Two independent detectors guard every region (NoAllocationScope):
//  - the counting global allocators of support/allocation_counter (operator new everywhere;
//    malloc too, hence Eigen and the compiled libgpmpc, except under AddressSanitizer, which
//    owns malloc: there only operator new is counted);
//  - Eigen's EIGEN_RUNTIME_NO_MALLOC with set_is_malloc_allowed(false): any Eigen heap
//    allocation in code compiled into this test (the header-only numerics; the QP layer and
//    LPV-MPC, compiled in libgpmpc, are left to the counter) aborts, in Release
//    and under ASan alike (support/eigen_no_malloc.hpp).
// The sanity tests at the top show that both detectors fire.

// clang-format off
#include "support/eigen_no_malloc.hpp"  // must precede every Eigen include
// clang-format on

#include <gtest/gtest.h>

#include <memory>
#include <random>
#include <vector>

#include "gpmpc/model/propagation.hpp"
#include "gpmpc/moments/evaluator.hpp"
#include "gpmpc/mpc/lpv_mpc.hpp"
#include "gpmpc/parallel/thread_pool.hpp"
#include "gpmpc/qp/dense/stage_solver.hpp"
#ifdef GPMPC_WITH_CHOLMOD
#include "gpmpc/qp/cholmod/stage_solver.hpp"
#endif
#include "gpmpc/qp/sparse/stage_solver.hpp"
#include "support/allocation_counter.hpp"
#include "support/mpc_setups.hpp"
#include "support/no_allocation_scope.hpp"
#include "support/random_models.hpp"
#include "support/random_qp.hpp"

namespace gpmpc {
namespace {

using test::NoAllocationScope;

/// The allocations made by f() inside a NoAllocationScope.
template <typename F>
long realtime_allocations(F&& f) {
  NoAllocationScope scope;
  f();
  return scope.stop();
}

// ---- the detectors work (a check that cannot fail proves nothing) ---------------------------

TEST(RealTimeAllocation, CounterSeesStdAndEigenHeap) {
  const long std_heap = test::allocations_during([] {
    std::vector<double> v(100);
    v[0] = 1.0;
    volatile double sink = v[0];
    (void)sink;
  });
  EXPECT_GE(std_heap, 1);
  const long eigen_heap = test::allocations_during([] {
    MatrixXd m = MatrixXd::Constant(40, 40, 1.0);
    volatile double sink = m(3, 3);
    (void)sink;
  });
  EXPECT_GE(eigen_heap, test::allocation_counter_sees_malloc() ? 1 : 0);
  EXPECT_EQ(test::allocations_during([] {
              Eigen::Matrix<double, 4, 4> m = Eigen::Matrix<double, 4, 4>::Identity();
              volatile double sink = m(1, 1);
              (void)sink;
            }),
            0);
}

TEST(RealTimeAllocationDeathTest, EigenGuardAbortsOnAnEigenAllocation) {
  GTEST_FLAG_SET(death_test_style, "threadsafe");
  EXPECT_DEATH(
      {
        NoAllocationScope scope;
        MatrixXd m = MatrixXd::Constant(40, 40, 1.0);
        volatile double sink = m(3, 3);
        (void)sink;
      },
      "eigen_assert failed");
}

// ---- moments: exact (10), Taylor (11), mean-equivalent ---------------------------------------

// Three outputs on D = 4 with dictionaries of 37, 5 and 64 points (64 spans two panels of the
// exact moments), full-rank, rank-deficient and zero input covariances, GP noise included.
TEST(RealTimeAllocation, MomentsOfEveryMethod) {
  std::mt19937_64 rng(2026);
  const GpModel model = test::random_gp_model(rng, 4, {37, 5, 64});
  MomentEvaluator evaluator(model, Noise::include);
  Moments out = evaluator.make_result();
  const VectorXd mean = test::random_vector(rng, 4, 1.0);
  const std::vector<MatrixXd> covariances = {test::random_covariance(rng, 4, 4, 0.3),
                                             test::random_covariance(rng, 4, 2, 0.3),
                                             MatrixXd::Zero(4, 4)};
  for (std::size_t c = 0; c < covariances.size(); ++c)
    for (MomentMethod method :
         {MomentMethod::exact, MomentMethod::taylor, MomentMethod::mean_equivalent}) {
      // Warm-up: lazily initialised statics (Eigen's cache sizes) allocate once per process.
      ASSERT_EQ(evaluator.evaluate(method, mean, covariances[c], out), MomentStatus::success);
      MomentStatus status = MomentStatus::numerical_failure;
      const long n = realtime_allocations(
          [&] { status = evaluator.evaluate(method, mean, covariances[c], out); });
      EXPECT_EQ(status, MomentStatus::success);
      EXPECT_EQ(n, 0) << "method " << static_cast<int>(method) << ", covariance " << c;
      EXPECT_TRUE(out.mean.allFinite() && out.cov.allFinite());
    }
}

// The QArm-sized GP (D = 10, dictionaries of 200, 30 and 100 points) on a ThreadPool of two
// threads, every SimdPath this CPU runs: the caller and the worker allocate nothing.
TEST(RealTimeAllocation, ThreadedExactMoments) {
  std::mt19937_64 rng(2027);
  const GpModel model = test::random_gp_model(rng, 10, {200, 30, 100});
  MomentEvaluator evaluator(model, Noise::include);
  evaluator.set_thread_pool(std::make_shared<ThreadPool>(2));
  Moments out = evaluator.make_result();
  const VectorXd mean = test::random_vector(rng, 10, 1.0);
  const MatrixXd cov = test::random_covariance(rng, 10, 10, 0.3);
  for (SimdPath path : {SimdPath::baseline, SimdPath::avx2, SimdPath::avx512}) {
    if (!simd_path_supported(path)) continue;
    evaluator.set_simd_path(path);
    ASSERT_EQ(evaluator.evaluate(MomentMethod::exact, mean, cov, out), MomentStatus::success);
    MomentStatus status = MomentStatus::numerical_failure;
    const long n = realtime_allocations([&] {
      for (int k = 0; k < 20; ++k) status = evaluator.evaluate(MomentMethod::exact, mean, cov, out);
    });
    EXPECT_EQ(status, MomentStatus::success);
    EXPECT_EQ(n, 0) << to_string(path);
  }
}

// ---- one horizon propagation (12) ------------------------------------------------------------

// Van der Pol with a 2-output GP on (x2, u), feedback gain and GP noise, Np = 25, from a
// measured state and from an uncertain one.
TEST(RealTimeAllocation, HorizonPropagation) {
  test::VanDerPolSetup setup(5, 25);
  Propagator propagator(setup.system, 25);
  Trajectory trajectory = propagator.make_trajectory();
  const VectorXd x0 = (VectorXd(2) << 0.4, -0.2).finished();
  const MatrixXd cov0 = 1e-3 * MatrixXd::Identity(2, 2);
  const MatrixXd inputs = MatrixXd::Constant(1, 25, 0.3);
  for (MomentMethod method :
       {MomentMethod::exact, MomentMethod::taylor, MomentMethod::mean_equivalent}) {
    ASSERT_EQ(propagator.propagate(method, x0, inputs, trajectory), PropagationStatus::success);
    PropagationStatus measured = PropagationStatus::input_not_finite;
    PropagationStatus uncertain = PropagationStatus::input_not_finite;
    const long n = realtime_allocations([&] {
      measured = propagator.propagate(method, x0, inputs, trajectory);
      uncertain = propagator.propagate(method, x0, cov0, inputs, trajectory);
    });
    EXPECT_EQ(measured, PropagationStatus::success);
    EXPECT_EQ(uncertain, PropagationStatus::success);
    EXPECT_EQ(n, 0) << "method " << static_cast<int>(method);
    EXPECT_TRUE(trajectory.state_cov.back().allFinite());
  }
}

// ---- warm QP solves ----------------------------------------------------------------------------

/// Warm solves of `solver` on QArm-size QPs (nx = 8, nu = 4, N = 50, saturating inputs) whose
/// vectors change as in LPV-EM; the allocations of the update + warm solve of each round.
std::vector<long> warm_vector_rounds(qp::StageQpSolver& solver, int rounds) {
  std::mt19937_64 rng(141);
  std::normal_distribution<double> n01(0.0, 1.0);
  qp::StageQp p = test::qarm_stage_qp(rng);
  solver.setup(p);
  EXPECT_EQ(solver.solve(), qp::Status::optimal);
  qp::ActiveSet previous = solver.solution().active;
  std::vector<long> counts;
  for (int k = 0; k < rounds; ++k) {
    test::perturb_lpv_vectors(rng, n01, p, 1e-2, 0.3);
    qp::Status status = qp::Status::not_set_up;
    counts.push_back(realtime_allocations([&] {
      solver.update(p, qp::Change::vectors);
      status = solver.solve(previous);
    }));
    EXPECT_EQ(status, qp::Status::optimal) << "round " << k;
    EXPECT_GT(solver.solution().active.size(), 0);
    previous = solver.solution().active;
  }
  return counts;
}

/// As above with new A(p), B on every round (nonlinear f or LPV-Taylor): Van der Pol size.
std::vector<long> warm_matrix_rounds(qp::StageQpSolver& solver, int rounds) {
  std::mt19937_64 rng(2027);
  std::normal_distribution<double> n01(0.0, 1.0);
  qp::StageQp p = test::vanderpol_stage_qp(rng, n01);  // kept: solvers may refer to it
  solver.setup(p);
  EXPECT_EQ(solver.solve(), qp::Status::optimal);
  qp::ActiveSet previous = solver.solution().active;
  std::vector<long> counts;
  for (int k = 0; k < rounds; ++k) {
    p = test::vanderpol_stage_qp(rng, n01);  // allocates: outside the scope
    qp::Status status = qp::Status::not_set_up;
    counts.push_back(realtime_allocations([&] {
      solver.update(p, qp::Change::all);
      status = solver.solve(previous);
    }));
    EXPECT_EQ(status, qp::Status::optimal) << "round " << k;
    previous = solver.solution().active;
  }
  return counts;
}

TEST(RealTimeAllocation, WarmDenseQpSolve) {
  qp::CondensingSolver solver;
  EXPECT_EQ(warm_vector_rounds(solver, 4), std::vector<long>(4, 0));
}

TEST(RealTimeAllocation, WarmSparseQpSolve) {
  qp::RiccatiSolver solver;
  EXPECT_EQ(warm_vector_rounds(solver, 4), std::vector<long>(4, 0));
}

TEST(RealTimeAllocation, WarmSparseQpSolveWithNewDynamics) {
  qp::RiccatiSolver solver;
  EXPECT_EQ(warm_matrix_rounds(solver, 4), std::vector<long>(4, 0));
}

TEST(RealTimeAllocation, WarmDenseQpSolveWithNewDynamics) {
  qp::CondensingSolver solver;
  EXPECT_EQ(warm_matrix_rounds(solver, 4), std::vector<long>(4, 0));
}

// ---- LPV-MPC (Algorithm 1) -----------------------------------------------------------------

/// Steps `lpv` along a drifting state after a first (allocating: the QP solver's setup) step;
/// the allocations of each later step.
std::vector<long> lpv_steps(LpvMpc& lpv, VectorXd x, const MatrixXd& reference, int steps) {
  const LpvStatus first = lpv.step(x, reference).status;
  EXPECT_TRUE(first == LpvStatus::converged || first == LpvStatus::not_converged)
      << to_string(first);
  std::vector<long> counts;
  for (int k = 0; k < steps; ++k) {
    x[0] += 0.02;
    LpvStatus status = LpvStatus::invalid_input;
    int iterations = 0;
    counts.push_back(realtime_allocations([&] {
      const LpvResult& r = lpv.step(x, reference);
      status = r.status;
      iterations = r.iterations;
    }));
    EXPECT_TRUE(status == LpvStatus::converged || status == LpvStatus::not_converged)
        << to_string(status) << " at step " << k;
    EXPECT_GE(iterations, 1);
  }
  return counts;
}

// Linear f with a GP (LPV-EM): A and B stay constant, so a QP update takes vectors only.
struct LinearGpProblem {
  LinearGpProblem() {
    problem.set_weights(MatrixXd::Identity(2, 2) * 10, MatrixXd::Identity(1, 1) * 0.1);
    problem.set_input_constraints(
        Polytope::box(VectorXd::Constant(1, -1), VectorXd::Constant(1, 1)), 0.95);
    problem.set_state_constraints(
        Polytope::box(VectorXd::Constant(2, -3), VectorXd::Constant(2, 3)), 0.9);
    reference.row(0).setConstant(0.5);
  }
  static GpSystem make_system() {
    std::mt19937_64 rng(4);
    const MatrixXd a = (MatrixXd(2, 2) << 1.0, 0.1, 0.0, 1.0).finished();
    const MatrixXd b = (MatrixXd(2, 1) << 0.005, 0.1).finished();
    auto gp = std::make_shared<const GpModel>(test::random_gp_model(rng, 2, {25}));
    MatrixXd s = MatrixXd::Zero(2, 3);
    s(0, 1) = 1;
    s(1, 2) = 1;
    GpSystem system(test::linear_dynamics(a, b), gp, (MatrixXd(2, 1) << 0.0, 0.1).finished(), s);
    system.set_feedback_gain((MatrixXd(1, 2) << 0.5, 0.8).finished());
    return system;
  }
  GpSystem system = make_system();
  MpcProblem problem{system, 20};
  MatrixXd reference = MatrixXd::Zero(2, 20);
};

// The default dense solver only re-condenses vectors.
TEST(RealTimeAllocation, LpvIterationLinearModelDenseSolver) {
  LinearGpProblem linear;
  for (int max_iterations : {1, 10}) {  // one LPV iteration per step, and a full step
    LpvSettings settings;
    settings.max_iterations = max_iterations;
    LpvMpc lpv(linear.problem, settings);
    EXPECT_EQ(lpv_steps(lpv, (VectorXd(2) << -0.2, 0.1).finished(), linear.reference, 3),
              std::vector<long>(3, 0))
        << "max_iterations " << max_iterations;
  }
}

#ifdef GPMPC_WITH_CHOLMOD
// With input-rate limits through the multiple-shooting solver: the previous input and the
// vectors are updated in place (its Change::all, for A(p) changing, allocates in CHOLMOD).
TEST(RealTimeAllocation, LpvIterationLinearModelWithRateLimits) {
  LinearGpProblem linear;
  linear.problem.set_input_rate_limits(VectorXd::Constant(1, 0.05));
  for (int max_iterations : {1, 10}) {
    LpvSettings settings;
    settings.max_iterations = max_iterations;
    LpvMpc lpv(linear.problem, settings, std::make_unique<qp::MultipleShootingSolver>());
    EXPECT_EQ(lpv_steps(lpv, (VectorXd(2) << -0.2, 0.1).finished(), linear.reference, 3),
              std::vector<long>(3, 0))
        << "max_iterations " << max_iterations;
  }
}
#endif

// The default solver of a rate-limited problem (condensing, the rate rows on U), also on the
// nonlinear Van der Pol whose A(p) changes every iteration.
TEST(RealTimeAllocation, LpvIterationWithRateLimitsOnTheDefaultSolver) {
  LinearGpProblem linear;
  linear.problem.set_input_rate_limits(VectorXd::Constant(1, 0.05));
  test::VanDerPolSetup vdp(11, 15);
  vdp.problem.set_input_rate_limits(VectorXd::Constant(1, 0.2));
  MatrixXd vdp_reference = MatrixXd::Zero(2, 15);
  vdp_reference.row(0).setConstant(0.3);
  for (int max_iterations : {1, 10}) {
    LpvSettings settings;
    settings.max_iterations = max_iterations;
    settings.em_mean_gradient = true;
    LpvMpc lpv(linear.problem, settings);
    EXPECT_EQ(lpv_steps(lpv, (VectorXd(2) << -0.2, 0.1).finished(), linear.reference, 3),
              std::vector<long>(3, 0))
        << "linear, max_iterations " << max_iterations;
    LpvMpc nonlinear(vdp.problem, settings);
    EXPECT_EQ(lpv_steps(nonlinear, (VectorXd(2) << 0.5, -0.2).finished(), vdp_reference, 3),
              std::vector<long>(3, 0))
        << "Van der Pol, max_iterations " << max_iterations;
  }
}

// Nonlinear Van der Pol with a 2-output GP: A(p) changes every iteration (LPV-EM with the
// exact mean's gradient, LPV-EM as in the paper, LPV-Taylor), with either QP solver.
struct LpvCase {
  MomentMethod method;
  bool em_mean_gradient;
  bool sparse;
};

void expect_lpv_without_allocation(const LpvCase& c) {
  test::VanDerPolSetup setup(11, 15);
  MatrixXd reference = MatrixXd::Zero(2, 15);
  reference.row(0).setConstant(0.3);
  for (int max_iterations : {1, 10}) {
    LpvSettings settings;
    settings.method = c.method;
    settings.em_mean_gradient = c.em_mean_gradient;
    settings.max_iterations = max_iterations;
    std::unique_ptr<qp::StageQpSolver> solver;
    if (c.sparse) solver = std::make_unique<qp::RiccatiSolver>();
    LpvMpc lpv(setup.problem, settings, std::move(solver));
    EXPECT_EQ(lpv_steps(lpv, (VectorXd(2) << 0.5, -0.3).finished(), reference, 3),
              std::vector<long>(3, 0))
        << "method " << static_cast<int>(c.method) << ", em_mean_gradient " << c.em_mean_gradient
        << ", " << (c.sparse ? "sparse" : "dense") << ", max_iterations " << max_iterations;
  }
}

TEST(RealTimeAllocation, LpvIterationNonlinearModelSparseSolver) {
  for (const LpvCase& c :
       {LpvCase{MomentMethod::exact, true, true}, LpvCase{MomentMethod::exact, false, true},
        LpvCase{MomentMethod::taylor, false, true}})
    expect_lpv_without_allocation(c);
}

TEST(RealTimeAllocation, LpvIterationNonlinearModelDenseSolver) {
  for (const LpvCase& c :
       {LpvCase{MomentMethod::exact, true, false}, LpvCase{MomentMethod::taylor, false, false}})
    expect_lpv_without_allocation(c);
}

}  // namespace
}  // namespace gpmpc
