// The QArm example's prediction model, problem, reference and controllers (see
// qarm_controllers.hpp).
#include "qarm/qarm_controllers.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

#include "gpmpc/mpc/lqr.hpp"
#include "gpmpc/parallel/thread_pool.hpp"
#include "gpmpc/sim/closed_loop.hpp"
#include "gpmpc/sim/lpv_mpc_adapter.hpp"
#include "gpmpc/sim/nmpc_controller_adapter.hpp"

namespace gpmpc::examples::qarm {

namespace {

NominalDynamics double_integrators() {
  const Eigen::MatrixXd a = zoh_state_matrix(), b = zoh_input_matrix();
  return NominalDynamics(kStates, kJoints, [a, b](const auto& x, const auto& u, auto& xn) {
    using S = typename std::decay_t<decltype(x)>::Scalar;
    for (Index r = 0; r < kStates; ++r) {
      S v(0);
      for (Index c = 0; c < kStates; ++c)
        if (a(r, c) != 0) v += a(r, c) * x[c];
      for (Index c = 0; c < kJoints; ++c)
        if (b(r, c) != 0) v += b(r, c) * u[c];
      xn[r] = v;
    }
  });
}

}  // namespace

Eigen::MatrixXd ancillary_gain() {
  Eigen::VectorXd q(8);
  q << 1, 10, 100, 0.1, 1, 1, 1, 1;
  return dlqr(zoh_state_matrix(), zoh_input_matrix(), q.asDiagonal(),
              Eigen::MatrixXd::Identity(4, 4))
      .gain;
}

GpSystem make_system(std::shared_ptr<const GpModel> gp, int threads) {
  Eigen::MatrixXd c = Eigen::MatrixXd::Zero(kJoints, kStates);
  c.leftCols(4).setIdentity();
  if (!gp) {
    GpSystem system(double_integrators());
    system.set_output_matrix(c).set_feedback_gain(ancillary_gain());
    return system;
  }
  Eigen::MatrixXd selection = Eigen::MatrixXd::Zero(kGpInputs, kStates + kJoints);
  const Index picked[kGpInputs] = {1, 2, 4, 5, 6, 7, 8, 9, 10, 11};  // w = (q, q̇, u)
  for (Index i = 0; i < kGpInputs; ++i) selection(i, picked[i]) = 1;
  GpSystem system(double_integrators(), std::move(gp), zoh_input_matrix().leftCols(kGpOutputs),
                  selection);
  system.set_output_matrix(c).set_feedback_gain(ancillary_gain());
  if (threads > 1) system.set_moment_thread_pool(std::make_shared<ThreadPool>(threads));
  return system;
}

MpcProblem make_problem(const GpSystem& system, const Settings& s) {
  MpcProblem problem(system, s.horizon);
  problem.set_weights(s.state_weight * Eigen::MatrixXd::Identity(4, 4),
                      s.input_weight * Eigen::MatrixXd::Identity(4, 4));
  problem.set_input_constraints(
      Polytope::box(VectorXd::Constant(4, -s.input_bound), VectorXd::Constant(4, s.input_bound)),
      s.input_probability);
  if (s.joint_limits)
    problem.set_state_constraints(joint_limit_constraints(), s.state_probability,
                                  joint_limit_penalty());
  return problem;
}

Polytope joint_limit_constraints() {
  const JointLimits lim = joint_limits();
  Polytope p;
  p.normals = Eigen::MatrixXd::Zero(2 * kJoints, kStates);
  p.bounds.resize(2 * kJoints);
  for (Index j = 0; j < kJoints; ++j) {
    p.normals(2 * j, j) = 1;
    p.bounds[2 * j] = lim.upper[j];
    p.normals(2 * j + 1, j) = -1;
    p.bounds[2 * j + 1] = -lim.lower[j];
  }
  return p;
}

SoftPenalty joint_limit_penalty() { return SoftPenalty::uniform(2 * kJoints, 10.0, 1.0); }

JointLimitViolation joint_limit_violation(const ClosedLoopLog& log) {
  const JointLimits lim = joint_limits();
  JointLimitViolation v;
  for (Index k = 0; k < log.states.cols(); ++k) {
    const Vector4d q = log.states.col(k).head<4>();
    const double excursion = std::max((q - lim.upper).maxCoeff(), (lim.lower - q).maxCoeff());
    if (excursion > 0) {
      ++v.steps;
      v.maximum = std::max(v.maximum, excursion);
    }
  }
  return v;
}

double prediction_limit_margin(const Prediction& p, double sigmas) {
  const JointLimits lim = joint_limits();
  double margin = std::numeric_limits<double>::infinity();
  for (Index i = 0; i < p.state_mean.cols(); ++i) {
    const Vector4d q = p.state_mean.col(i).head<4>(), band = sigmas * p.state_std.col(i).head<4>();
    margin =
        std::min({margin, (q - band - lim.lower).minCoeff(), (lim.upper - q - band).minCoeff()});
  }
  return margin;
}

// ---------------------------------------------------------------------------------------------
// Reference.

Vector3d reference_end_effector(double t) {
  const double omega = 2 * kPi / 8.75;
  const Vector3d centre(0.40, 0, 0.30), e1(0, 1, 0), e2 = Vector3d(0.3, 0, 1).normalized();
  return centre + 0.15 * std::cos(omega * t) * e1 + 0.10 * std::sin(omega * t) * e2;
}

Vector4d reference_joints(double t) { return inverse_kinematics(reference_end_effector(t), 0); }

Eigen::VectorXd initial_state() { return VectorXd::Zero(kStates); }

// ---------------------------------------------------------------------------------------------
// Controllers.

const std::vector<std::string>& controller_names() {
  static const std::vector<std::string> names = {"LTI-Oracle", "LTI",        "NL-Taylor",
                                                 "LPV-EM",     "LPV-EM-acc", "LPV-EM-RTI"};
  return names;
}

namespace {

Prediction predict(const GpSystem& system, MomentMethod method, const VectorXd& x0,
                   const Eigen::MatrixXd& plan) {
  Propagator propagator(system, plan.cols());
  Trajectory t = propagator.make_trajectory();
  propagator.propagate(method, x0, plan, t);
  const Index np = plan.cols();
  const Eigen::MatrixXd& k = system.feedback_gain();
  Prediction p;
  p.state_mean.resize(kStates, np + 1);
  p.state_std.resize(kStates, np + 1);
  p.input_mean = plan;
  p.input_std.resize(kJoints, np);
  for (Index i = 0; i <= np; ++i) {
    p.state_mean.col(i) = t.state_mean[std::size_t(i)];
    p.state_std.col(i) = t.state_cov[std::size_t(i)].diagonal().cwiseMax(0).cwiseSqrt();
    if (i < np)
      p.input_std.col(i) =
          (k * t.state_cov[std::size_t(i)] * k.transpose()).diagonal().cwiseMax(0).cwiseSqrt();
  }
  return p;
}

}  // namespace

LpvSettings lpv_settings(const Settings& s, const std::string& name) {
  const bool lti = name == "LTI-Oracle" || name == "LTI";
  const bool single_qp = lti || name == "LPV-EM-RTI";
  if (!lti && name != "LPV-EM" && name != "LPV-EM-acc" && name != "LPV-EM-RTI")
    throw std::invalid_argument("lpv_settings: '" + name + "' is not an LPV controller");
  LpvSettings l;
  l.method = MomentMethod::exact;
  l.scheduling_tolerance = s.scheduling_tolerance;
  l.max_iterations = single_qp ? 1 : s.max_iterations;
  // The LTI model is linear: its first QP is its plan. The RTI's first step iterates to
  // convergence, as it has no converged plan to shift.
  l.cold_start_iterations = lti ? 1 : s.max_iterations;
  l.acceleration_iterations = name == "LPV-EM-acc" ? s.acceleration_iterations : 0;
  l.acceleration_tolerance = s.acceleration_tolerance;
  l.em_mean_gradient = !lti && s.em_mean_gradient;
  return l;
}

NmpcSettings nmpc_settings(const Settings& s) {
  NmpcSettings n;
  n.method = MomentMethod::taylor;
  n.max_iterations = s.nmpc_max_iterations;
  n.hessian = s.nmpc_hessian;
  n.print_level = s.nmpc_print_level;
  n.tolerance = 1e-6;
  return n;
}

QarmRun run_controller(const std::string& name, const GpSystem& gp_system,
                       const GpSystem& lti_system, const Settings& s,
                       const ProgressCallback& progress) {
  const auto& names = controller_names();
  if (std::find(names.begin(), names.end(), name) == names.end())
    throw std::invalid_argument("unknown QArm controller '" + name + "'");
  const bool lti = name == "LTI-Oracle" || name == "LTI";
  const GpSystem& system = lti ? lti_system : gp_system;
  const MpcProblem problem = make_problem(system, s);
  ZohPlant plant = make_plant(name == "LTI-Oracle");

  ClosedLoopSettings loop;
  loop.steps = s.steps;
  loop.horizon = s.horizon;
  loop.k0 = s.k0;
  loop.output_matrix = system.output_matrix();
  loop.progress = progress;
  const ReferenceGenerator reference = [](Index k, Eigen::Ref<VectorXd> r) {
    r = reference_joints(double(k) * kSamplingPeriod);
  };

  QarmRun out;
  out.run.name = name;
  const VectorXd x0 = initial_state();
  if (name == "NL-Taylor") {
    NmpcController nmpc(problem, nmpc_settings(s));
    const Controller controller = [&](Index k, const VectorXd& x, const Eigen::MatrixXd& r) {
      const NmpcResult result = nmpc.step(x, r);
      const ControllerOutput o = controller_output(result);
      if (k == 0) out.first_prediction = predict(system, MomentMethod::taylor, x, result.plan);
      return o;
    };
    out.run.result = run_closed_loop(plant, controller, reference, x0, loop);
    return out;
  }
  const LpvSettings lpv_options = lpv_settings(s, name);
  // The default QP solver: Riccati where the mean gradient makes A(p) change, else condensing.
  LpvMpc lpv(problem, lpv_options);
  const Controller controller = [&](Index k, const VectorXd& x, const Eigen::MatrixXd& r) {
    const LpvResult& result = lpv.step(x, r);
    const ControllerOutput o = controller_output(result);
    out.scheduling.difference.push_back(result.scheduling_difference);
    out.scheduling.accelerated.push_back(result.accelerated);
    if (k == 0 && !lti) out.first_prediction = predict(system, MomentMethod::exact, x, result.plan);
    return o;
  };
  out.run.result = run_closed_loop(plant, controller, reference, x0, loop);
  return out;
}

}  // namespace gpmpc::examples::qarm
