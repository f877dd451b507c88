// Fault injection in the Van der Pol closed loop: the example's GP, problem and
// controllers, shortened, with faults injected at seeded random steps. Every step must apply a
// finite input inside the input box, report its status, and the loop must recover within
// kRecoveryWindow steps of the end of each fault. The counts are printed (docs/reliability.md).
#include <gtest/gtest.h>

#include <iostream>
#include <memory>
#include <stdexcept>
#include <string>

#include "common/fault_expectations.hpp"
#include "common/fault_injection.hpp"
#include "gpmpc/mpc/lpv_mpc.hpp"
#include "gpmpc/mpc/nmpc.hpp"
#include "gpmpc/qp/dense/stage_solver.hpp"
#include "gpmpc/qp/sparse/stage_solver.hpp"
#include "gpmpc/sim/nmpc_controller_adapter.hpp"
#include "vanderpol/vanderpol.hpp"

namespace gpmpc::examples::vanderpol {
namespace {

using fault::expect_clean;
using fault::Fault;
using fault::Kind;
using fault::must_fail;

constexpr std::uint32_t kSeed = 7;
// The example has no input constraints; the fault test bounds |u| ≤ kInputBound, above the
// largest input of the fault-free loop (checked below), so that the box is the fallback's box
// and can be tightened.
constexpr double kInputBound = 20;
// Recovered: ok again and the tracking error ‖r − x‖∞ below kErrorBound within
// kRecoveryWindow steps (0.1 s) after the fault. kErrorBound is the bound of the fault-free
// short loop in vanderpol_test (0.1, ten times the GP-error estimate there).
constexpr double kErrorBound = 0.1;
constexpr Index kRecoveryWindow = 5;
constexpr Index kGap = 10;  // clean steps after each fault

struct VdpSetup {
  Settings settings;
  std::shared_ptr<const GpModel> gp;
  GpSystem system;
  MpcProblem problem;
  Polytope box;

  static Settings shortened() {
    Settings s;  // the example's (Np = 50); the loops are shortened instead
    return s;
  }
  VdpSetup()
      : settings(shortened()),
        gp(std::make_shared<const GpModel>(fit_friction_model(
            make_training_data(settings.training_points, settings.noise_variance, settings.seed)))),
        system(make_system(gp, settings.sampling_period)),
        problem(make_problem(system, settings)),
        box(Polytope::box(VectorXd::Constant(1, -kInputBound),
                          VectorXd::Constant(1, kInputBound))) {
    problem.set_input_constraints(box, 0.5);
  }
  VectorXd lower() const { return VectorXd::Constant(1, -kInputBound); }
  VectorXd upper() const { return VectorXd::Constant(1, kInputBound); }
};

ClosedLoopResult run(const VdpSetup& s, const Controller& c, Index steps) {
  ZohPlant plant = make_plant(s.settings.sampling_period);
  ClosedLoopSettings loop;
  loop.steps = steps;
  loop.horizon = s.settings.horizon;
  const double ts = s.settings.sampling_period;
  return run_closed_loop(
      plant, c, [ts](Index k, Eigen::Ref<VectorXd> r) { r = reference_at(ts * double(k)); },
      reference_at(0.0), loop);
}

// `controller` in a loop of `steps` under `faults`: the counts, printed and checked.
void expect_survives(const VdpSetup& s, Index steps, const std::vector<Fault>& faults,
                     const Controller& controller, const std::string& title) {
  std::vector<fault::StepAudit> audit;
  const ClosedLoopResult r = run(s, fault::audited(controller, s.lower(), s.upper(), audit), steps);
  std::vector<Index> recovery;
  const fault::Counts n = fault::count(r.log, audit, faults, s.lower(), s.upper(), MatrixXd(),
                                       kErrorBound, kRecoveryWindow, must_fail, &recovery);
  fault::print(std::cout, title, n);
  fault::print_faults(std::cout, r.log, faults, recovery, MatrixXd());
  expect_clean(n, steps);
  EXPECT_EQ(n.fallbacks, n.fallbacks_on_fault_steps);
}

// The model the earlier gp_failure fault was made of (signal std 2e154: σg² overflows) was
// accepted by the GpOutput constructor, its factorisation not finite; it is refused now, with
// a message that names the problem. (gp_failure goes through fault::MomentFault's moment source.)
TEST(VanDerPolFaults, OverflowingGpIsRefusedAtSetup) {
  const VdpSetup s;
  try {
    (void)fault::scaled_model(*s.gp, 2e154);
    ADD_FAILURE() << "a GP whose signal variance overflows was accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("overflows"), std::string::npos) << e.what();
  }
  EXPECT_NO_THROW((void)fault::scaled_model(*s.gp, 1e150));
}

// Found by fault injection: a valid GP whose outputs are of order 1e150 (signal std 1e150,
// finite factorisation, moments succeed) makes the QP's data overflow: a Riccati pivot
// R + BᵀPB is not positive definite, the condensed H has an Inf. step() must return a status
// (qp_failed, the QP's not_convex or invalid_data) with a finite, in-box fallback input, not
// throw.
TEST(VanDerPolFaults, HugeGpOutputsGiveAStatusNotAThrow) {
  const VdpSetup s;
  const auto huge = std::make_shared<const GpModel>(fault::scaled_model(*s.gp, 1e150));
  const GpSystem system = make_system(huge, s.settings.sampling_period);
  const MpcProblem problem = make_problem(system, s.settings);
  MatrixXd window(2, s.settings.horizon);
  for (Index i = 0; i < window.cols(); ++i)
    window.col(i) = reference_at(s.settings.sampling_period * double(i + 1));
  for (bool sparse : {true, false}) {  // both bundled solvers
    SCOPED_TRACE(sparse ? "RiccatiSolver" : "CondensingSolver");
    std::unique_ptr<qp::StageQpSolver> solver;
    if (sparse)
      solver = std::make_unique<qp::RiccatiSolver>();
    else
      solver = std::make_unique<qp::CondensingSolver>();
    LpvMpc lpv(problem, lpv_settings(s.settings, "LPV-EM"), std::move(solver));
    LpvStatus status = LpvStatus::converged;
    qp::Status qp_status = qp::Status::optimal;
    VectorXd input;
    EXPECT_NO_THROW({
      const LpvResult& r = lpv.step(reference_at(0.0), window);
      status = r.status;
      qp_status = r.qp_status;
      input = r.input;
    });
    EXPECT_EQ(status, LpvStatus::qp_failed);
    // The Riccati pivots lose definiteness; the condensed H overflows to Inf (not finite data).
    EXPECT_EQ(qp_status, sparse ? qp::Status::not_convex : qp::Status::invalid_data)
        << qp::to_string(qp_status);
    ASSERT_EQ(input.size(), 1);
    EXPECT_TRUE(input.allFinite());
  }
}

// Found by fault injection (fixed in LpvMpc::step): a finite but absurd measured state,
// x = (1e200, 1e200), passes the finiteness check; (1 − x1²)x2 in the Euler model overflows and
// the linearisation of the fallback scheduling (28) at x(0) carried ±inf into A, so step()
// threw ("stage QP: stage 0: A has a NaN or infinite entry"). It must report
// propagation_failed and apply its shifted plan (finite).
TEST(VanDerPolFaults, HugeFiniteStateGivesAStatusNotAThrow) {
  const VdpSetup s;
  LpvMpc lpv(s.problem, lpv_settings(s.settings, "LPV-EM"), std::make_unique<qp::RiccatiSolver>());
  MatrixXd window(2, s.settings.horizon);
  for (Index i = 0; i < window.cols(); ++i)
    window.col(i) = reference_at(s.settings.sampling_period * double(i + 1));
  ASSERT_EQ(lpv.step(reference_at(0.0), window).status, LpvStatus::converged);
  LpvStatus status = LpvStatus::converged;
  VectorXd input;
  EXPECT_NO_THROW({
    const LpvResult& r = lpv.step(VectorXd::Constant(2, 1e200), window);
    status = r.status;
    input = r.input;
  });
  EXPECT_EQ(status, LpvStatus::propagation_failed);
  ASSERT_EQ(input.size(), 1);
  EXPECT_TRUE(input.allFinite());
  // and it recovers at the next normal state
  EXPECT_EQ(lpv.step(reference_at(0.0), window).status, LpvStatus::converged);
}

// LPV-EM (the example's first controller) in a loop of `steps` under `kinds` placed at seeded
// random steps: one controller per configuration, the step's plan handed over when the loop
// switches (set_plan of the shifted plan, what a single controller would start from); the GP
// moment faults through fault::MomentFault's source on the example's own system.
void expect_lpv_em_survives(Index steps, std::vector<Kind> kinds, const std::string& title) {
  VdpSetup s;
  fault::MomentFault moment_fault;
  s.system.set_moment_source(moment_fault.source());  // before the controllers are built
  const LpvSettings base = lpv_settings(s.settings, "LPV-EM");
  LpvSettings limited = base;
  limited.qp.max_iterations = 0;
  LpvMpc main(s.problem, base, std::make_unique<qp::RiccatiSolver>());
  LpvMpc qp_limited(s.problem, limited, std::make_unique<qp::RiccatiSolver>());
  const std::vector<Fault> faults = fault::random_schedule(kSeed, 20, steps, kinds, 3, kGap);
  fault::LpvFaultController faulty(main, qp_limited, s.problem, kInputBound, 0.5, 50.0, faults,
                                   &moment_fault);
  expect_survives(s, steps, faults, std::ref(faulty), title);
  EXPECT_EQ(faulty.tightened_violations, 0);
}

// QP iteration limit, NaN/Inf states, failing GP moments, reference jumps (far outside the
// trained region: the data cover |v| ≤ 3, the loop |x1| ≤ 2) and an input bound tightened to
// infeasibility.
TEST(VanDerPolFaults, LpvEmFallsBackWithinBoundsAndRecovers) {
  const Index steps = 300;  // 6 s
  {  // Fault-free first: the reference loop has no fallback and stays inside the box.
    const VdpSetup s;
    std::vector<fault::StepAudit> audit;
    LpvMpc clean(s.problem, lpv_settings(s.settings, "LPV-EM"),
                 std::make_unique<qp::RiccatiSolver>());
    const ClosedLoopResult r =
        run(s,
            fault::audited([&](Index, const VectorXd& x,
                               const MatrixXd& w) { return controller_output(clean.step(x, w)); },
                           s.lower(), s.upper(), audit),
            steps);
    const fault::Counts n = fault::count(r.log, audit, {}, s.lower(), s.upper(), MatrixXd(),
                                         kErrorBound, kRecoveryWindow, must_fail);
    expect_clean(n, steps);
    EXPECT_EQ(n.fallbacks, 0);
    EXPECT_LT(r.metrics.tracking_error_max, kErrorBound);
    EXPECT_LT(r.log.inputs.cwiseAbs().maxCoeff(), kInputBound);
    std::cout << "fault-free LPV-EM: max |u| " << r.log.inputs.cwiseAbs().maxCoeff()
              << ", tracking error max " << r.metrics.tracking_error_max << "\n";
  }
  std::vector<Kind> kinds;
  for (Kind k : {Kind::qp_iteration_limit, Kind::nan_state, Kind::inf_state, Kind::gp_failure,
                 Kind::reference_jump, Kind::infeasible_bound})
    kinds.insert(kinds.end(), 3, k);
  expect_lpv_em_survives(steps, kinds, "Van der Pol, LPV-EM, Np = 50, seed 7");
}

// The kinds below run in loops of their own, so that the seeded schedule above stays as it is.
// GP moments that come back indefinite: Σz → −(Σz + I) at every stage of the faulty steps.
TEST(VanDerPolFaults, LpvEmSurvivesIndefiniteGpMoments) {
  expect_lpv_em_survives(150, std::vector<Kind>(4, Kind::gp_not_psd),
                         "Van der Pol, LPV-EM, indefinite GP moments, seed 7");
}

// A finite but absurd measured state, 1e200 (finding 1 of docs/reliability.md) in the loop.
TEST(VanDerPolFaults, LpvEmSurvivesAHugeFiniteState) {
  expect_lpv_em_survives(120, std::vector<Kind>(3, Kind::huge_state),
                         "Van der Pol, LPV-EM, state 1e200, seed 7");
}

// NL-EM (Ipopt, the example's second controller) in a loop of `steps` under `kinds`: Ipopt
// stopped after one iteration, NaN/Inf states, GP moment faults (fault::MomentFault's source on the
// system).
void expect_nl_em_survives(VdpSetup& s, Index steps, std::vector<Kind> kinds,
                           const std::string& title) {
  const NmpcSettings nl = nmpc_settings(s.settings, "NL-EM");
  NmpcSettings one = nl;
  one.max_iterations = 1;
  fault::MomentFault moment_fault;
  s.system.set_moment_source(moment_fault.source());  // before the controllers are built
  NmpcController main(s.problem, nl), stopped(s.problem, one);

  const std::vector<Fault> faults = fault::random_schedule(kSeed, 10, steps, kinds, 2, kGap);
  fault::NmpcFaultController faulty(main, stopped, faults, &moment_fault);
  expect_survives(s, steps, faults, std::ref(faulty), title);
}

// Ipopt steps are slow: shorter loops with few faults.
TEST(VanDerPolFaults, NlEmFallsBackWithinBoundsAndRecovers) {
  VdpSetup s;
  expect_nl_em_survives(s, 80,
                        {Kind::ipopt_failure, Kind::ipopt_failure, Kind::ipopt_failure,
                         Kind::nan_state, Kind::inf_state},
                        "Van der Pol, NL-EM (Ipopt), Np = 50, seed 7");
}

TEST(VanDerPolFaults, NlEmSurvivesGpMomentFaults) {
  VdpSetup s;
  expect_nl_em_survives(s, 60,
                        {Kind::gp_failure, Kind::gp_failure, Kind::gp_not_psd, Kind::gp_not_psd},
                        "Van der Pol, NL-EM (Ipopt), GP moment faults, seed 7");
}

}  // namespace
}  // namespace gpmpc::examples::vanderpol
