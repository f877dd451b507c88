#include "vanderpol/vanderpol.hpp"

#include <cmath>
#include <random>
#include <stdexcept>

#include "gpmpc/gp/fit.hpp"
#include "gpmpc/mpc/lpv_mpc.hpp"
#include "gpmpc/mpc/nmpc.hpp"
#include "gpmpc/sim/lpv_mpc_adapter.hpp"
#include "gpmpc/sim/nmpc_controller_adapter.hpp"

namespace gpmpc::examples::vanderpol {

double friction(double v) {
  constexpr double coulomb = 1.0, stiction = 2.5, stribeck_velocity = 0.4, smoothing = 0.1,
                   viscous = 0.5;
  const double bump = std::exp(-(v / stribeck_velocity) * (v / stribeck_velocity));
  return -(coulomb + (stiction - coulomb) * bump) * std::tanh(v / smoothing) - viscous * v;
}

ZohPlant make_plant(double ts) {
  return ZohPlant(
      2, 1,
      [](double, const VectorXd& x, const VectorXd& u, VectorXd& xdot) {
        xdot[0] = x[1];
        xdot[1] = (1 - x[0] * x[0]) * x[1] - x[0] + u[0] + friction(x[1]);
      },
      ts, /*substeps=*/20);
}

TrainingData make_training_data(Index points, double noise_variance, std::uint64_t seed) {
  if (points < 2) throw std::invalid_argument("make_training_data: need at least 2 points");
  if (!(noise_variance >= 0))
    throw std::invalid_argument("make_training_data: noise variance must be >= 0");
  std::mt19937_64 rng(seed);
  // A third of the points clustered near rest (where the friction turns fastest), the rest
  // spread uniformly over |v| ≤ 3: the two groups have different distributions.
  std::normal_distribution<double> near_rest(0.0, 0.3), noise(0.0, std::sqrt(noise_variance));
  std::uniform_real_distribution<double> spread(-3.0, 3.0);
  TrainingData data{VectorXd(points), VectorXd(points)};
  for (Index j = 0; j < points; ++j) {
    const double v = 3 * j < points ? near_rest(rng) : spread(rng);
    data.velocity[j] = v;
    data.target[j] = friction(v) + noise(rng);
  }
  return data;
}

GpModel fit_friction_model(const TrainingData& data) {
  FitSettings options;
  options.training.restarts = 4;  // a 3-parameter likelihood on ~20 points: restarts are cheap
  options.dictionary.variance_threshold = 0;  // keep every training point
  const RowMatrixX<double> inputs = data.velocity;
  return fit_model(inputs, data.target, options);
}

Eigen::Vector2d reference_at(double t) {
  constexpr double period = 7.0;
  const double w = 2 * M_PI / period;
  return {1.5 * std::sin(w * t) + 0.5 * std::sin(2 * w * t),
          1.5 * w * std::cos(w * t) + 1.0 * w * std::cos(2 * w * t)};
}

GpSystem make_system(std::shared_ptr<const GpModel> gp, double ts) {
  // (48), written once for every scalar type (double and the AD types of the NMPC).
  NominalDynamics euler(2, 1, [ts](const auto& x, const auto& u, auto& xn) {
    xn[0] = x[0] + ts * x[1];
    xn[1] = x[1] + ts * ((1.0 - x[0] * x[0]) * x[1] - x[0] + u[0]);
  });
  MatrixXd selection = MatrixXd::Zero(1, 3);  // the GP sees the velocity only: w̃ = x2
  selection(0, 1) = 1;
  const MatrixXd bd = (MatrixXd(2, 1) << 0.0, ts).finished();
  // The training noise is measurement noise on the friction samples, not a process noise of
  // the plant: the propagation uses the latent GP (Noise::exclude, the GpSystem default).
  return GpSystem(std::move(euler), std::move(gp), bd, selection);
}

MpcProblem make_problem(const GpSystem& system, const Settings& settings) {
  MpcProblem problem(system, settings.horizon);
  problem.set_weights(settings.state_weight * MatrixXd::Identity(2, 2),
                      MatrixXd::Constant(1, 1, settings.input_weight));
  problem.set_variance_cost(settings.variance_cost);
  return problem;
}

const std::vector<std::string>& controller_names() {
  static const std::vector<std::string> names = {"LPV-EM",     "NL-EM",     "NL-Taylor",
                                                 "LPV-Taylor", "LPV-EM-14", "LPV-EM-RTI"};
  return names;
}

namespace {

ClosedLoopResult run_loop(const Controller& controller, const Settings& s,
                          const ProgressCallback& progress) {
  ZohPlant plant = make_plant(s.sampling_period);
  ClosedLoopSettings loop;
  loop.steps = s.steps;
  loop.horizon = s.horizon;
  loop.progress = progress;
  const double ts = s.sampling_period;
  return run_closed_loop(
      plant, controller, [ts](Index k, Eigen::Ref<VectorXd> r) { r = reference_at(ts * k); },
      reference_at(0.0), loop);
}

}  // namespace

LpvSettings lpv_settings(const Settings& s, const std::string& name) {
  LpvSettings l;
  l.method = name == "LPV-Taylor" ? MomentMethod::taylor : MomentMethod::exact;
  l.scheduling_tolerance = s.scheduling_tolerance;
  // LPV-EM-RTI is the real-time iteration (the paper's Remark 2): one QP per step, from the
  // previous step's plan shifted by one stage; the first step, without such a plan, iterates
  // to convergence.
  l.max_iterations = name == "LPV-EM-RTI" ? 1 : s.max_iterations;
  l.cold_start_iterations = s.max_iterations;
  l.acceleration_iterations = s.acceleration_iterations;
  l.acceleration_tolerance = s.acceleration_tolerance;
  // LPV-EM puts the exact mean's gradient into A(p) (Newton on the mean dynamics, 2–3 QPs);
  // LPV-EM-14 is the paper's embedding (14), A = ∂f/∂w, kept as a row for comparison.
  l.em_mean_gradient = name == "LPV-EM" || name == "LPV-EM-RTI";
  return l;
}

NmpcSettings nmpc_settings(const Settings& s, const std::string& name) {
  NmpcSettings nl;
  nl.method = name == "NL-EM" ? MomentMethod::exact : MomentMethod::taylor;
  // Without trace terms and constraints the cost is a least-squares tracking cost, where the
  // Gauss–Newton Hessian converges in a few iterations and L-BFGS crawls (Q = 10⁴ I).
  if (!s.variance_cost) nl.hessian = NmpcHessian::gauss_newton;
  return nl;
}

ControllerRun run_controller(const std::string& name, const MpcProblem& problem,
                             const Settings& settings, const ProgressCallback& progress) {
  ControllerRun run;
  run.name = name;
  if (name == "LPV-EM" || name == "LPV-Taylor" || name == "LPV-EM-14" || name == "LPV-EM-RTI") {
    const LpvSettings lpv_options = lpv_settings(settings, name);
    // f is nonlinear, so A(p) changes at every iteration: the default QP solver is then the
    // Riccati recursion (default_qp_solver()).
    LpvMpc lpv(problem, lpv_options);
    run.result = run_loop(make_controller(lpv), settings, progress);
  } else if (name == "NL-EM" || name == "NL-Taylor") {
    NmpcController nmpc(problem, nmpc_settings(settings, name));
    run.result = run_loop(make_controller(nmpc), settings, progress);
  } else {
    throw std::invalid_argument("unknown controller '" + name +
                                "' (choose from LPV-EM, NL-EM, NL-Taylor, LPV-Taylor, LPV-EM-14, "
                                "LPV-EM-RTI)");
  }
  return run;
}

}  // namespace gpmpc::examples::vanderpol
