/// \file
/// The NMPC reference (22) solved by Ipopt: NL-Taylor and NL-EM (library gpmpc::ipopt).
#pragma once

#include <map>
#include <memory>
#include <string>
#include <vector>

#include "gpmpc/mpc/problem.hpp"

namespace gpmpc {

/// How Ipopt gets the Hessian of the Lagrangian.
enum class NmpcHessian {
  /// Ipopt's limited-memory quasi-Newton approximation (BFGS from the gradients): learns the
  /// curvature of everything, the trace terms and the constraints included. The default.
  limited_memory,
  /// GpMpcNlp::gauss_newton_hessian(): the curvature of the tracking and input terms through
  /// the sensitivities, none of the model's, the trace terms' or the constraints'. Positive
  /// definite. The better choice when the cost is a tracking least-squares problem (no trace
  /// terms, no active nonlinear constraints): on the Van der Pol example (Q = 10⁴ I) it needs
  /// about 7 Ipopt iterations where L-BFGS stops at 200. With trace terms or active tightened
  /// constraints it converges only linearly (Ipopt may then end at its acceptable level).
  gauss_newton,
};

/// Options of NmpcController. Anything else Ipopt understands goes through the option maps
/// (they are applied last, so they override the fields).
struct NmpcSettings {
  MomentMethod method = MomentMethod::exact;  ///< exact → NL-EM, taylor → NL-Taylor.
  /// Ipopt's `max_iter`.
  int max_iterations = 200;
  double tolerance = 1e-8;                            ///< Ipopt's `tol`.
  double max_cpu_time_s = 1e6;                        ///< Ipopt's `max_cpu_time`.
  int print_level = 0;                                ///< Ipopt's `print_level` (0: silent).
  NmpcHessian hessian = NmpcHessian::limited_memory;  ///< No exact Hessian is provided.
  /// Ipopt's `mu_init`, the barrier parameter of the first iteration. Every step but the first
  /// starts from the shifted plan, close to its solution; Ipopt's default 0.1 first pushes
  /// that iterate away from the constraints it meets and then has to find them again (with
  /// the QArm's soft joint limits, hundreds of iterations and steps at the iteration limit).
  double initial_barrier = 1e-3;
  /// Further Ipopt options by name, set after those above (so they override them).
  std::map<std::string, std::string> string_options;
  std::map<std::string, int> integer_options;     ///< As string_options, integer-valued.
  std::map<std::string, double> numeric_options;  ///< As string_options, real-valued.
};

/// How an NMPC step ended.
enum class NmpcStatus {
  success,         ///< Ipopt converged to the requested tolerance.
  acceptable,      ///< Ipopt stopped at its "acceptable" tolerance.
  max_iterations,  ///< Iteration or time limit: the fallback plan is applied.
  infeasible,      ///< Ipopt found the (tightened) constraints locally infeasible: fallback.
  solver_failed,   ///< Any other Ipopt failure (restoration, evaluation errors): fallback.
  invalid_input,   ///< NaN/Inf or wrong size in the state or the reference: fallback.
};

/// The enumerator's name, e.g. "solver_failed" (as every status's to_string()).
const char* to_string(NmpcStatus status);

/// What one NMPC step produced. `input` is always finite and inside the input box.
struct NmpcResult {
  /// How the step's solve ended.
  NmpcStatus status = NmpcStatus::solver_failed;
  std::string solver_message;  ///< Ipopt's own return status, for logs.
  VectorXd input;              ///< u(k) to apply: μu(0) of the plan.
  MatrixXd plan;               ///< μu(0..Np−1), nu × Np (the fallback plan after a failure).
  double cost = 0;             ///< (20) of the plan (NaN-free; 0 if it could not be evaluated).
  int iterations = 0;          ///< Ipopt iterations.
  double total_time_s = 0;     ///< Wall time of the step.
  bool used_fallback = false;  ///< The plan is the shifted previous plan, clipped to the box.
  /// The largest slack of the soft state constraints in the solution (0 when hard, or after a
  /// fallback).
  double max_slack = 0;
  /// Size Np + 1: entry i, a tightened row of stage i of the applied plan had its back-off
  /// capped (ChanceConstraint::backoff_cap), so the chance level is not attained there.
  std::vector<bool> chance_level_capped;
};

/// NMPC (22) with Ipopt: minimises (20) over the mean inputs subject to (12) and (21), with
/// exact first derivatives (GpMpcNlp) and an L-BFGS Hessian. Between steps the previous plan
/// is shifted (30) and used as the starting point. After a failure the shifted previous plan,
/// clipped to the box of the input constraints, is applied — never NaN.
class NmpcController {
 public:
  /// \param problem kept by reference (must outlive the controller).
  /// \param settings the moments, Ipopt's options and its limits.
  /// \throws std::invalid_argument on invalid settings, or if the problem has input-rate
  ///         limits (MpcProblem::set_input_rate_limits()), which (22) does not include.
  explicit NmpcController(const MpcProblem& problem, NmpcSettings settings = {});
  ~NmpcController();
  NmpcController(const NmpcController&) = delete;
  NmpcController& operator=(const NmpcController&) = delete;

  /// One step at the measured state x(k) with the reference r(k+1..k+Np) (ny × Np). The
  /// result stays valid until the next step() (as LpvMpc::step's).
  const NmpcResult& step(const Eigen::Ref<const VectorXd>& state,
                         const Eigen::Ref<const MatrixXd>& reference);

  /// Sets the plan the next step() starts from (nu × Np); it is not shifted first.
  void set_initial_plan(const Eigen::Ref<const MatrixXd>& plan);
  /// Forgets the previous plan (the next start is zero, clipped to the input box).
  void reset();
  /// The problem this controller solves.
  const MpcProblem& problem() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace gpmpc
