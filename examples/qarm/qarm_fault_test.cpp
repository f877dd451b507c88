// Fault injection in the QArm closed loop: the example's data, GPs (the quick
// fit of qarm_test: hyperparameters on 500 points), problem, LPV-EM-acc and NL-Taylor,
// shortened, with faults injected at seeded random steps. Every step must apply a finite input
// inside the input box U = [−10, 10]⁴, report its status, and the loop must recover within
// kRecoveryWindow steps of the end of each fault. The counts are printed (docs/reliability.md).
#include <gtest/gtest.h>

#include <iostream>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "common/fault_expectations.hpp"
#include "common/fault_injection.hpp"
#include "gpmpc/qp/sparse/stage_solver.hpp"
#include "qarm/qarm.hpp"

namespace {

using namespace gpmpc;
using namespace gpmpc::examples::qarm;
using gpmpc::examples::fault::Fault;
using gpmpc::examples::fault::Kind;
namespace fault = gpmpc::examples::fault;

constexpr std::uint32_t kSeed = 7;
// Recovered: ok again and the joint tracking error ‖r − q‖∞ below kErrorBound within
// kRecoveryWindow steps (2 s, a quarter of a lap) after the fault. Ts = 0.1 s here: a fault of
// two or three steps (0.2-0.3 s) drives the arm, at |u| ≤ 10 rad/s², up to 0.75 rad off the
// path (a reference jump) and the tracking transient back takes about a second (measured:
// the counts print the worst case).
constexpr double kErrorBound = 0.05;  // rad, about 3°, twice the fault-free loop's (checked)
constexpr Index kRecoveryWindow = 20;
constexpr Index kGap = kRecoveryWindow;  // clean steps after each fault
constexpr Index kFirstFault = 20;        // after the initial transient (k0 of the example)

ClosedLoopResult run(const Settings& s, const GpSystem& system, const Controller& c) {
  ZohPlant plant = make_plant();
  ClosedLoopSettings loop;
  loop.steps = s.steps;
  loop.horizon = s.horizon;
  loop.k0 = s.k0;
  loop.output_matrix = system.output_matrix();
  return run_closed_loop(
      plant, c,
      [](Index k, Eigen::Ref<VectorXd> r) { r = reference_joints(double(k) * kSamplingPeriod); },
      initial_state(), loop);
}

TEST(QarmFaults, LpvEmAccFallsBackWithinBoundsAndRecovers) {
  const TrainingData data = generate_training_data();
  GpFitSettings fit;
  fit.training_points = 500;  // qarm_test's quick fit
  const auto gp = std::make_shared<const GpModel>(fit_gp_model(data, fit));
  Settings s;
  s.steps = 500;  // 50 s, 5.7 laps of the path (the example: 175 steps)
  // pu = 0.5, the setting the fallback counts of docs/reliability.md refer to (qarm_test runs
  // the paper's 95.45 %, where the capped tightening keeps the quick fit's QPs feasible).
  s.input_probability = 0.5;
  GpSystem system = make_system(gp);
  fault::MomentFault moment_fault;                  // gp_failure, gp_not_psd
  system.set_moment_source(moment_fault.source());  // before the controllers are built
  MpcProblem problem = make_problem(system, s);
  const VectorXd lower = VectorXd::Constant(kJoints, -s.input_bound),
                 upper = VectorXd::Constant(kJoints, s.input_bound);
  const LpvSettings base = lpv_settings(s, "LPV-EM-acc");
  LpvSettings limited = base;
  limited.qp.max_iterations = 0;

  // Fault-free first: the error bound of "recovered" is the fault-free loop's, with margin.
  double clean_error = 0;
  {
    std::vector<fault::StepAudit> audit;
    LpvMpc clean(problem, base, std::make_unique<qp::RiccatiSolver>());
    const ClosedLoopResult r =
        run(s, system,
            fault::audited([&](Index, const VectorXd& x,
                               const MatrixXd& w) { return controller_output(clean.step(x, w)); },
                           lower, upper, audit));
    const fault::Counts n = fault::count(r.log, audit, {}, lower, upper, system.output_matrix(), 0,
                                         kRecoveryWindow, fault::must_fail);
    EXPECT_TRUE(n.completed);
    EXPECT_EQ(n.fallbacks, 0);
    EXPECT_EQ(n.nan_inputs + n.bound_violations + n.crashes, 0);
    clean_error = r.metrics.tracking_error_max;
    std::cout << "fault-free LPV-EM-acc: tracking error max (k >= " << s.k0 << ") " << clean_error
              << ", max |u| " << r.log.inputs.cwiseAbs().maxCoeff() << "\n";
  }
  const double error_bound = kErrorBound;
  EXPECT_LT(2 * clean_error, error_bound);

  // `controller` in a loop of `steps` under `faults`: the counts, printed and checked.
  const auto expect_survives = [&](Index steps, const std::vector<Fault>& faults,
                                   const Controller& controller, const std::string& title) {
    Settings run_settings = s;
    run_settings.steps = steps;
    std::vector<fault::StepAudit> audit;
    const ClosedLoopResult r =
        run(run_settings, system, fault::audited(controller, lower, upper, audit));
    std::vector<Index> recovery;
    const fault::Counts n = fault::count(r.log, audit, faults, lower, upper, system.output_matrix(),
                                         error_bound, kRecoveryWindow, fault::must_fail, &recovery);
    fault::print(std::cout, title, n);
    fault::print_faults(std::cout, r.log, faults, recovery, system.output_matrix());
    fault::expect_clean(n, steps);
  };
  // LPV-EM-acc under `kinds` placed at seeded random steps. The jump: every joint to 3 rad,
  // beyond the shoulder's and elbow's limits (the data stay within 0.75 of them).
  const auto expect_lpv_survives = [&](Index steps, std::vector<Kind> kinds,
                                       const std::string& title) {
    const std::vector<Fault> faults =
        fault::random_schedule(kSeed, kFirstFault, steps, std::move(kinds), 3, kGap);
    LpvMpc main(problem, base, std::make_unique<qp::RiccatiSolver>());
    LpvMpc qp_limited(problem, limited, std::make_unique<qp::RiccatiSolver>());
    fault::LpvFaultController faulty(main, qp_limited, problem, s.input_bound, s.input_probability,
                                     3.0, faults, &moment_fault);
    expect_survives(steps, faults, std::ref(faulty), title);
    EXPECT_EQ(faulty.tightened_violations, 0);
  };
  std::vector<Kind> kinds;
  for (Kind k : {Kind::qp_iteration_limit, Kind::nan_state, Kind::inf_state, Kind::gp_failure,
                 Kind::reference_jump, Kind::infeasible_bound})
    kinds.insert(kinds.end(), 3, k);
  expect_lpv_survives(s.steps, kinds, "QArm, LPV-EM-acc, pu = 0.5, Np = 50, seed 7");
  // The kinds below run in loops of their own, so that the schedule above stays as it is.
  expect_lpv_survives(150, std::vector<Kind>(3, Kind::gp_not_psd),
                      "QArm, LPV-EM-acc, indefinite GP moments, seed 7");

  // NL-Taylor (Ipopt, the example's settings; about 0.5 s per step): Ipopt stopped after one
  // iteration, failing and indefinite GP moments, a NaN state.
  const NmpcSettings nl = nmpc_settings(s);
  NmpcSettings one = nl;
  one.max_iterations = 1;
  NmpcController main(problem, nl), stopped(problem, one);
  const Index nmpc_steps = 100;
  const std::vector<Fault> faults =
      fault::random_schedule(kSeed, kFirstFault, nmpc_steps,
                             {Kind::ipopt_failure, Kind::gp_failure, Kind::gp_not_psd}, 2, kGap);
  fault::NmpcFaultController faulty(main, stopped, faults, &moment_fault);
  expect_survives(nmpc_steps, faults, std::ref(faulty), "QArm, NL-Taylor (Ipopt), seed 7");
}

}  // namespace
