/// \file
/// Iterated LPV-MPC, the paper's Algorithm 1: the GP-MPC problem solved as a short sequence
/// of QPs along a frozen scheduling trajectory, eq. (23)–(32).
#pragma once

#include <algorithm>
#include <functional>
#include <limits>
#include <memory>
#include <vector>

#include "gpmpc/mpc/lpv/input_limiter.hpp"
#include "gpmpc/mpc/lpv/line_search.hpp"
#include "gpmpc/mpc/lpv/merit.hpp"
#include "gpmpc/mpc/lpv/qp_builder.hpp"
#include "gpmpc/mpc/lpv/scheduling.hpp"
#include "gpmpc/mpc/problem.hpp"
#include "gpmpc/qp/stage_solver.hpp"

namespace gpmpc {

/// How a control step without a plan to start from (the first one, or after reset()) starts.
enum class ColdStart {
  /// The paper's (28): the scheduling p(i) = (x(0), 0, 0), the linearisation at rest.
  rest,
  /// The plan of the nominal model's LTI-MPC: one QP on f alone (no GP term), linearised at
  /// (x(0), 0) with Σx = 0 (the untightened constraints). Its plan is simulated with the GP
  /// model (12) and, if that simulation's merit is below the zero plan's, the iteration starts
  /// from it as from a warm start (scheduled on its simulation); otherwise from (28).
  nominal_plan,
};

/// Options of Algorithm 1 (names of the paper in brackets).
struct LpvSettings {
  MomentMethod method = MomentMethod::exact;  ///< LPV-EM (exact) or LPV-Taylor.
  double scheduling_tolerance = 1e-3;  ///< [εp] stop when max_i ‖p_new(i) − p(i)‖∞ < εp (29).
  /// [nloop] QPs per control step. 1 is the real-time iteration of Remark 2: one QP per step
  /// from the shifted plan, whose full step is applied and carried to the next step (with more
  /// iterations the plan of smallest merit is applied). Its plan is not simulated in the step:
  /// that simulation, from the next measured state, is the next step's initial scheduling (30),
  /// so a step propagates (12) once; prediction() and LpvResult::merit are then those of the
  /// shifted plan the QP was built on.
  int max_iterations = 10;
  int acceleration_iterations = 0;  ///< [nacc] early iterations that may schedule on μ̂x (31).
  double acceleration_tolerance = 1e-3;  ///< [εacc] accelerate while max_i ‖μx − μ̂x‖² ≥ εacc (32).
  /// LPV-EM only: add the gradient of the exact mean, ∂μEM/∂μw = Gᵀ S, to A(p). By Stein's
  /// lemma the cross gain G of Cov(w̃, z) = Σw̃ G is exactly ∂μEM/∂μw̃, so it costs nothing.
  /// The QP then carries the first-order model of the mean dynamics in μ, and a fixed point is
  /// a stationary point of (22) without trace terms up to the dependence of μEM and of (26) on
  /// Σx (frozen at the scheduling); the paper's (14) also freezes the GP's dependence on μ, so
  /// its fixed point lies farther from NL-EM's (docs/results.md). The iteration is Newton's
  /// method on the mean dynamics: it converges in fewer QPs than (14) (docs/results.md);
  /// where the GP mean bends strongly within one step's change the full step can overshoot,
  /// which the line search below catches.
  /// Off: the paper's (14), A = ∂f/∂w (then A stays constant for linear f, and the QP update
  /// only touches vectors).
  bool em_mean_gradient = false;
  /// Step lengths α = 1, ½, ¼, … tried on the input update plan + α (plan_QP − plan) before
  /// an iteration is rejected (the line search on the merit, see LpvMpc); 0: every full step
  /// is accepted (the paper's Algorithm 1, no globalisation).
  int line_search_trials = 4;
  /// ρ of the merit's ℓ1 penalty: merit = (20) of the simulated trajectory + ρ · Σ max(0,
  /// violation of a tightened constraint (21)) over stages and rows, in the cost's units per
  /// unit of violation. An exact penalty needs ρ above the constraints' multipliers.
  double constraint_penalty = 1e4;
  /// The start of a step without a plan (docs/mpc.md says when nominal_plan helps).
  ColdStart cold_start = ColdStart::rest;
  /// [nloop of a cold step] A step without a plan to shift (the first one, after reset(), or
  /// when the shifted plan's simulation fails) runs up to max(max_iterations,
  /// cold_start_iterations) QPs. Its start, (28) or the nominal plan, is not the shifted plan
  /// of a converged step, so the real-time iteration's single QP would apply the plan of the
  /// first linearisation; the cold step iterates to convergence instead.
  int cold_start_iterations = 10;
  /// A control step's time budget in seconds (∞: none). The first QP always runs; a further
  /// iteration does not start when the time spent so far plus the last iteration's duration
  /// would pass the budget: the best plan by merit is applied and the status is `deadline`.
  /// So a step ends within the budget plus about one iteration (plus the final simulation of
  /// the applied plan when that was not the last one simulated).
  double time_budget_s = std::numeric_limits<double>::infinity();
  /// The time source of the step's timers and budget, in seconds of a monotonic clock; empty:
  /// std::chrono::steady_clock. Called a few times per iteration; it must not allocate.
  std::function<double()> clock;
  qp::Settings qp;  ///< Settings of the QP solver.
};

/// How a control step of Algorithm 1 ended.
enum class LpvStatus {
  converged,  ///< The scheduling converged (29).
  /// No convergence: nloop QPs, or no trial step length decreased the merit (line search
  /// exhausted). The plan with the smallest merit seen in the step is applied.
  not_converged,
  qp_failed,  ///< A QP failed or was rejected: the best plan so far is applied (see qp_status).
  propagation_failed,  ///< The mean–variance model failed (or its linearisation overflowed):
                       ///< the best plan so far is applied.
  invalid_input,       ///< NaN/Inf or wrong size in the state or the reference.
  /// The time budget (LpvSettings::time_budget_s) left no room for another iteration: the
  /// plan with the smallest merit seen in the step is applied.
  deadline,
};

/// The enumerator's name, e.g. "qp_failed" (as every status's to_string()).
inline const char* to_string(LpvStatus s) {
  switch (s) {
    case LpvStatus::converged:
      return "converged";
    case LpvStatus::not_converged:
      return "not_converged";
    case LpvStatus::qp_failed:
      return "qp_failed";
    case LpvStatus::propagation_failed:
      return "propagation_failed";
    case LpvStatus::invalid_input:
      return "invalid_input";
    case LpvStatus::deadline:
      return "deadline";
  }
  return "unknown";
}

/// One control step's outcome. `input` is always finite and inside the input box, and with
/// input-rate limits (MpcProblem::set_input_rate_limits()) within δ of the input applied at the
/// previous step wherever the box allows it (see LpvMpc).
struct LpvResult {
  LpvStatus status = LpvStatus::invalid_input;  ///< How the step ended (see LpvStatus).
  /// Of the last QP solved (not_convex: its Hessian was not positive definite); not_set_up
  /// if no QP was solved in this step.
  qp::Status qp_status = qp::Status::not_set_up;
  VectorXd input;      ///< u(k) = μu(0), limited as said above.
  MatrixXd plan;       ///< μu(0..Np−1), nu × Np.
  int iterations = 0;  ///< QPs solved in this step.
  /// max_i ‖p_new(i) − p(i)‖∞ of each iteration that simulated its plan (a real-time
  /// iteration's QP step does not: LpvSettings::max_iterations).
  std::vector<double> scheduling_difference;
  std::vector<bool> accelerated;  ///< Whether iteration l scheduled on the QP's μ̂x.
  /// The step length α accepted at iteration l (0: every trial was rejected).
  std::vector<double> step_length;
  /// Of the applied plan's simulation (+∞ if it could not be simulated); of the shifted plan's
  /// after a real-time iteration's QP step (LpvSettings::max_iterations).
  double merit = 0;
  /// The step started from the nominal model's plan (ColdStart::nominal_plan, accepted by its
  /// merit); its QP is not counted in `iterations`.
  bool nominal_start = false;
  /// The largest slack of the soft state constraints in the last QP solved (0 when they are
  /// hard or none is violated): how far the plan's tightened constraints are violated.
  double max_slack = 0;
  /// Size Np + 1; entry i: a tightened row of stage i (its input rows, or its state rows for
  /// i ≥ 1) had its back-off capped (ChanceConstraint::backoff_cap) in the last QP built, so
  /// the chance level is not attained there. The QP stays feasible.
  std::vector<bool> chance_level_capped;
  /// Stages of the applied plan's prediction whose exact moments came back
  /// MomentStatus::inaccurate (TrajectoryTpl::inaccurate_stages): its variances, and so the
  /// tightening of its chance constraints, are not resolved in double precision there.
  Index inaccurate_stages = 0;
  double qp_time_s = 0;          ///< Building, updating and solving the QPs.
  double simulation_time_s = 0;  ///< Propagating (12) and evaluating the scheduling.
  double total_time_s = 0;       ///< The whole step, from the measured state to the input.
};

/// Whether A(p) and B(p) of (23) change with the scheduling: when the nominal model f is not
/// affine (its Jacobian differs between probe points), or when the GP's gradient enters them
/// (LPV-Taylor, or LPV-EM with em_mean_gradient, on a system with a GP).
bool scheduling_changes_dynamics(const MpcProblem& problem, const LpvSettings& settings);

/// The QP solver that suits Algorithm 1 on `problem`: the Riccati recursion on the stage form
/// (qp::RiccatiSolver) when the dynamics change with the scheduling, since it takes new A, B in
/// O(Np) where condensing costs O(Np²)–O(Np³); condensing + the dense dual active set
/// (qp::CondensingSolver) otherwise, where only vectors change between iterations. Both solve
/// the same QP; the choice is about speed (docs/qp.md). With input-rate limits, which couple
/// stages and which the Riccati recursion does not take, always the condensing solver.
std::unique_ptr<qp::StageQpSolver> default_qp_solver(const MpcProblem& problem,
                                                     const LpvSettings& settings);

/// Algorithm 1. With the scheduling p(i) = (μx(i), μu(i), Σx(i)) frozen, the mean dynamics
/// are affine, μx(i+1) = A(p(i)) [μx(i); μu(i)] + c(p(i)) (23), with
///   LPV-EM (14):     A = ∂f/∂w,                c = f(p) − A·(μx, μu) + Bd μEM(p),
///   LPV-Taylor (13): A = ∂f/∂w + Bd ∂μGP/∂w,   c = f(p) + Bd μGP(p) − A·(μx, μu),
/// the cost is (20) without the trace terms (25), and the constraints are (21) with Σx taken
/// from p (26): a QP in μu (27), solved by a StageQpSolver. Each iteration solves the QP,
/// simulates (12) with its inputs, updates p and stops on (29). The first step starts from
/// (28), p(i) = (x(0), 0, 0), or from the nominal model's plan (LpvSettings::cold_start);
/// later steps from the shifted plan (30) re-simulated at x(k).
///
/// Globalisation: the QP's plan is a direction, not an accepted iterate. The merit of a plan
/// is the cost (20) of its simulation (12) plus the ℓ1 penalty of its violations of the
/// tightened constraints (LpvSettings::constraint_penalty). The step lengths α = 1, ½, … are
/// tried on plan + α (plan_QP − plan) until the merit decreases. A full step is accepted
/// without a decrease only while the iteration contracts (its scheduling change is below the
/// previous full step's, or below εp): the fixed point freezes Σx and the GP term of c(p), so
/// it is not the merit's minimiser and close to it the merit may rise by that gap. So every
/// accepted iteration decreases the merit or contracts the fixed-point iteration. The first
/// full step of a warm-started step (the shifted plan) counts as contracting; at the cold start
/// (28) it must decrease the merit (that of the zero plan's simulation), and if no trial does,
/// the scheduling moves once to that simulation and the iteration goes on. After a shortened
/// step the reference is its change / α. When no
/// trial is accepted the step ends not_converged. A step that does not converge applies the plan of
/// smallest merit. Stopping on (29) with α < 1 needs the change below α·εp, so that a short step
/// does not pass for convergence.
///
/// Input-rate limits (MpcProblem::set_input_rate_limits()) are rows of the QP on μu, the first
/// move's relative to the input applied last (kept by the controller; unknown after reset(),
/// then the first move is free; set_previous_input() overrides it). They need a QP solver
/// that takes rows across stages (qp::CondensingSolver, the default then, or
/// qp::MultipleShootingSolver of gpmpc::cholmod). The merit's ℓ1 penalty includes
/// their violations, so line-search blends, the zero plan of a cold start and fallback plans
/// are judged with them, and the applied input is projected onto them and the input box:
/// componentwise into [u(k−1) − δ, u(k−1) + δ], then into the box. That meets both whenever
/// they intersect, which they do if u(k−1) lies in the box (δ ≥ 0). A u(k−1) set outside the
/// box farther than δ makes the QP infeasible: the step ends qp_failed (qp_status infeasible)
/// and applies the box point nearest to the rate interval — the box wins, being physical.
///
/// Setup sizes everything; step() does not allocate, with the condensing and Riccati solvers
/// whether or not A(p) changes between iterations, with MultipleShootingSolver while A(p) stays
/// constant (its Change::all refactorises inside CHOLMOD, which allocates;
/// tests/realtime_allocation_test.cpp).
class LpvMpc {
 public:
  /// \param problem  kept by reference (must outlive the controller).
  /// \param settings validated here (see LpvSettings).
  /// \param solver   the QP solver; null: default_qp_solver(problem, settings). It is given
  ///                 the problem's input-rate limits (none: it solves the problem without).
  /// \throws std::invalid_argument on invalid settings, or if the problem has input-rate limits
  ///         and the solver does not take them (qp::RiccatiSolver).
  explicit LpvMpc(const MpcProblem& problem, LpvSettings settings = {},
                  std::unique_ptr<qp::StageQpSolver> solver = nullptr);

  /// One control step at the measured state x(k), reference r(k+1..k+Np) (ny × Np).
  const LpvResult& step(const Eigen::Ref<const VectorXd>& state,
                        const Eigen::Ref<const MatrixXd>& reference);

  /// Forgets the previous plan and the input applied last: the next step starts from (28), its
  /// first move not rate-limited.
  void reset() {
    carried_plan_ = CarriedPlan::none;
    input_limiter_.forget_previous_input();
  }
  /// Sets the input u(k−1) applied last, which the next step's first move is rate-limited
  /// against (e.g. after a manual override, or the plant's input at start-up). It may lie
  /// outside the input box (see the class comment). Does not allocate.
  /// \throws std::invalid_argument on a wrong size or a non-finite entry.
  void set_previous_input(const Eigen::Ref<const VectorXd>& input);
  /// Sets the plan (nu × Np) the next step starts from, unshifted: its scheduling is the
  /// simulation of this plan from the measured state.
  /// \throws std::invalid_argument on a wrong size or a non-finite entry.
  void set_plan(const Eigen::Ref<const MatrixXd>& plan);

  /// The propagated prediction (12) of the applied plan at the last step; after a real-time
  /// iteration's QP step, of the shifted plan the QP was built on (LpvSettings::max_iterations).
  const Trajectory& prediction() const { return simulation_; }
  /// The QP of the last iteration (e.g. to write it with qp/qp_file.hpp and replay it).
  const qp::StageQp& last_qp() const { return qp_; }
  /// The settings the controller was constructed with.
  const LpvSettings& settings() const { return settings_; }
  /// The problem the controller solves (held by reference).
  const MpcProblem& problem() const { return *problem_; }
  /// The QP solver in use (the one passed in, or the default).
  const qp::StageQpSolver& solver() const { return *solver_; }

 private:
  // The plan a control step leaves to the next.
  enum class CarriedPlan {
    none,     // the first step, or after reset(): start from (28) or the nominal plan
    as_set,   // set_plan(): start from it as it is
    applied,  // the plan the last step applied: start from its shift (30)
  };
  // What one step's iteration carries from one QP to the next.
  struct Iterate {
    double current_merit = 0;         // the merit of the plan the next line search starts from
    double best_merit = 0;            // the smallest merit so far, that of best_plan_
    double previous_difference = 0;   // a full step below this change contracts
    bool simulation_is_best = false;  // simulation_ simulates best_plan_
    bool rest_scheduling = false;     // the scheduling is (28), not a simulation
    bool warm = false;                // the solver holds an active set to start from
    // One QP from the shifted plan (nloop = 1), whose plan is applied without a simulation.
    bool real_time_iteration = false;
    int max_iterations = 0;  // this step's nloop (a cold step's may be larger)
  };
  // An accepted step length (0: none), the merit and scheduling change (29) of its simulation.
  struct LineSearchStep {
    double alpha = 0, merit = 0, difference = 0;
    bool simulated_any = false;  // some trial plan's simulation succeeded
  };

  // Seconds of settings_.clock (or the steady clock): every timer of a step and its budget.
  double now() const;

  // The steps of Algorithm 1, in the order step() takes them.
  void reset_result();
  const LpvResult& hold_shifted_plan(double start);
  Iterate initial_scheduling(const Eigen::Ref<const MatrixXd>& reference);
  void start_from_nominal_plan(const Eigen::Ref<const MatrixXd>& reference, Iterate& it);
  bool solve_frozen_qp(const Eigen::Ref<const MatrixXd>& reference, Iterate& it);
  LineSearchStep line_search(const Eigen::Ref<const MatrixXd>& reference, Iterate& it);
  bool leave_rest_scheduling(const LineSearchStep& step, Iterate& it);
  void accept_step(const LineSearchStep& step, Iterate& it);
  void apply_qp_plan_unsimulated();
  double update_scheduling(const LineSearchStep& step, int iteration);
  const LpvResult& finish_step(const Eigen::Ref<const MatrixXd>& reference, const Iterate& it,
                               double start);

  // The QP (27) at scheduling_, and its solution (warm: from the last active set).
  LpvQpBuild build_qp(const Eigen::Ref<const MatrixXd>& reference, QpDynamics dynamics);
  qp::Status solve_qp(const LpvQpBuild& build, bool warm);
  // simulation_ = (12) of plan_, and its merit.
  bool simulate_plan();
  double simulation_merit(const Eigen::Ref<const MatrixXd>& reference);

  const MpcProblem* problem_;
  LpvSettings settings_;
  std::unique_ptr<qp::StageQpSolver> solver_;
  Propagator propagator_;
  Scheduler scheduler_;
  LpvQpBuilder qp_builder_;
  LpvMerit merit_;
  InputLimiter input_limiter_;
  LineSearch line_search_;
  Scheduling scheduling_, previous_scheduling_;
  Trajectory simulation_;  // of plan_
  qp::StageQp qp_;
  bool solver_set_up_ = false;
  CarriedPlan carried_plan_ = CarriedPlan::none;
  MatrixXd plan_, best_plan_, qp_plan_;  // the iterate, the best by merit, the QP's
  VectorXd x0_;
  LpvResult result_;
};

}  // namespace gpmpc
