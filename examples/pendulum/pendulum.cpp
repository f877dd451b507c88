#include "pendulum/pendulum.hpp"

#include <cmath>
#include <fstream>
#include <iomanip>
#include <limits>
#include <random>
#include <sstream>
#include <stdexcept>

#include "gpmpc/gp/fit.hpp"
#include "gpmpc/model/residual_data.hpp"
#include "gpmpc/mpc/lpv_mpc.hpp"
#include "gpmpc/mpc/lqr.hpp"
#include "gpmpc/mpc/nmpc.hpp"
#include "gpmpc/sim/lpv_mpc_adapter.hpp"
#include "gpmpc/sim/nmpc_controller_adapter.hpp"

namespace gpmpc::examples::pendulum {

using Vector1d = Eigen::Matrix<double, 1, 1>;
using Eigen::Vector2d;

constexpr double kGravity = 9.81, kLength = 1.0, kInertia = 1.0;  // m l² = 1 kg m²

double friction_torque(double w) { return 0.6 * std::tanh(w / 0.1) + 0.3 * w; }

ZohPlant make_plant(const Settings& s) {
  auto pendulum = [](double, const VectorXd& x, const VectorXd& u, VectorXd& xdot) {
    xdot[0] = x[1];
    xdot[1] = -kGravity / kLength * std::sin(x[0]) + (u[0] - friction_torque(x[1])) / kInertia;
  };
  return ZohPlant(2, 1, pendulum, s.sampling_period, /*substeps=*/20);
}

// The nominal model f: one midpoint (RK2) step of the frictionless pendulum, written once for
// double and for the AD scalars (`using std::sin` and unqualified calls find both).
NominalDynamics nominal_model(double ts) {
  return NominalDynamics(2, 1, [ts](const auto& x, const auto& u, auto& x_next) {
    using std::sin;
    const auto acceleration = -kGravity / kLength * sin(x[0]) + u[0] / kInertia;
    const auto theta_mid = x[0] + 0.5 * ts * x[1];
    const auto omega_mid = x[1] + 0.5 * ts * acceleration;
    x_next[0] = x[0] + ts * omega_mid;
    x_next[1] = x[1] + ts * (-kGravity / kLength * sin(theta_mid) + u[0] / kInertia);
  });
}

// Bd: g is an angular acceleration, held over one period: Δθ = Ts²/2 g, Δω = Ts g.
MatrixXd gp_output_matrix(double ts) { return (MatrixXd(2, 1) << 0.5 * ts * ts, ts).finished(); }
MatrixXd gp_input_selection() { return (MatrixXd(1, 3) << 0, 1, 0).finished(); }  // w̃ = ω

void write_excitation_log(const Settings& s, const std::string& csv_path) {
  std::mt19937_64 rng(s.seed);
  std::uniform_real_distribution<double> torque(-5.0, 5.0);
  std::normal_distribution<double> noise(0.0, s.measurement_noise);
  ZohPlant plant = make_plant(s);
  VectorXd x = VectorXd::Zero(2), x_next(2), u(1);
  std::ofstream log(csv_path);
  log << "t,theta,omega,u\n" << std::setprecision(17);
  for (Index k = 0; k <= s.log_steps; ++k) {
    if (k % 4 == 0) u[0] = torque(rng);  // held for 4 samples
    const double t = double(k) * s.sampling_period;
    log << t << ',' << x[0] + noise(rng) << ',' << x[1] + noise(rng) << ',' << u[0] << '\n';
    plant.step(t, x, u, x_next);
    x = x_next;
  }
  if (!log) throw std::runtime_error("cannot write " + csv_path);
}

namespace {

// The log's states (2 × N) and inputs (1 × N) from the CSV written above.
void read_log(const std::string& path, MatrixXd& states, MatrixXd& inputs) {
  std::ifstream in(path);
  std::string line;
  if (!std::getline(in, line) || line != "t,theta,omega,u")
    throw std::runtime_error(path + ": expected the header t,theta,omega,u");
  std::vector<double> v;
  for (char comma; std::getline(in, line);) {
    std::istringstream row(line);
    double t, theta, omega, u;
    if (!(row >> t >> comma >> theta >> comma >> omega >> comma >> u))
      throw std::runtime_error(path + ": malformed line '" + line + "'");
    v.insert(v.end(), {theta, omega, u});
  }
  const Eigen::Map<const MatrixXd> table(v.data(), 3, Index(v.size() / 3));
  states = table.topRows(2);
  inputs = table.bottomRows(1);
}

}  // namespace

GpModel fit_friction_model(const Settings& s, const std::string& log_csv,
                           const std::string& training_csv) {
  MatrixXd states, inputs;
  read_log(log_csv, states, inputs);
  const Index n = inputs.cols() - 1;  // the last row has no successor
  const ResidualData data =
      residual_training_data(nominal_model(s.sampling_period), gp_output_matrix(s.sampling_period),
                             gp_input_selection(), states, inputs.leftCols(n));
  std::ofstream csv(training_csv);
  csv << "omega,z\n" << std::setprecision(17);
  for (Index k = 0; k < n; ++k) csv << data.inputs(k, 0) << ',' << data.targets(k, 0) << '\n';
  FitSettings options;
  options.dictionary.max_size = s.max_dictionary;
  return fit_model(data.inputs, data.targets, options);
}

GpSystem make_system(std::shared_ptr<const GpModel> gp, const Settings& s) {
  const double ts = s.sampling_period;
  GpSystem system(nominal_model(ts), std::move(gp), gp_output_matrix(ts), gp_input_selection());
  system.set_output_matrix((MatrixXd(1, 2) << 1, 0).finished());
  // K: the LQR of the nominal model linearised at rest, A = [1 Ts; −Ts g/l 1], B = [0; Ts].
  const MatrixXd a = (MatrixXd(2, 2) << 1, ts, -ts * kGravity / kLength, 1).finished();
  const MatrixXd b = (MatrixXd(2, 1) << 0, ts / kInertia).finished();
  system.set_feedback_gain(dlqr(a, b, Vector2d(10, 1).asDiagonal(), MatrixXd::Ones(1, 1)).gain);
  return system;
}

MpcProblem make_problem(const GpSystem& system, const Settings& s) {
  MpcProblem problem(system, s.horizon);
  problem.set_weights(MatrixXd::Constant(1, 1, 100.0), MatrixXd::Constant(1, 1, 0.01));
  problem.set_variance_cost(false);  // LPV-EM and NL-EM then minimise the same cost (22)
  const double inf = std::numeric_limits<double>::infinity();
  problem.set_input_constraints(Polytope::box(Vector1d(-8.0), Vector1d(8.0)), 0.95);
  problem.set_state_constraints(Polytope::box(Vector2d(-inf, -2.5), Vector2d(inf, 2.5)), 0.95);
  return problem;
}

double reference_at(double t) {
  return 0.6 * std::sin(2 * M_PI * t / 5) + 0.3 * std::sin(4 * M_PI * t / 5);
}

ControllerRun run_controller(const std::string& name, const MpcProblem& problem, const Settings& s,
                             const ProgressCallback& progress) {
  ControllerRun run;
  run.name = name;
  ZohPlant plant = make_plant(s);
  auto reference = [&](Index k, Eigen::Ref<VectorXd> r) {
    r[0] = reference_at(k * s.sampling_period);
  };
  ClosedLoopSettings loop;  // Np and C come from the controller
  loop.steps = s.steps;
  loop.progress = progress;
  if (name == "LPV-EM") {
    LpvSettings lpv;  // exact moments; εp = 1e-3, nloop = 10 (the defaults)
    lpv.em_mean_gradient = true;
    LpvMpc controller(problem, lpv);  // QP solver: Riccati, as f is nonlinear
    run.result =
        run_closed_loop(plant, make_controller(controller), reference, VectorXd::Zero(2), loop);
  } else if (name == "NL-EM") {
    NmpcSettings nl;  // exact moments by Ipopt; no trace terms: Gauss-Newton suits
    nl.hessian = NmpcHessian::gauss_newton;
    NmpcController controller(problem, nl);
    run.result =
        run_closed_loop(plant, make_controller(controller), reference, VectorXd::Zero(2), loop);
  } else {
    throw std::invalid_argument("unknown controller '" + name + "' (LPV-EM or NL-EM)");
  }
  return run;
}

}  // namespace gpmpc::examples::pendulum
