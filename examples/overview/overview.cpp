// GP-MPC of a pendulum with an unknown friction, the whole library at a glance.
#include <gpmpc/gpmpc.hpp>
#include <iostream>
using namespace gpmpc;

int main() {
  const double ts = 0.05;
  NominalDynamics f(2, 1, [ts](const auto& x, const auto& u, auto& x_next) {  // no friction
    using std::sin;
    x_next[0] = x[0] + ts * x[1];
    x_next[1] = x[1] + ts * (-9.81 * sin(x[0]) + u[0]);
  });
  auto friction = [](double w) { return -0.5 * std::tanh(w / 0.1) - 0.3 * w; };
  ZohPlant plant(
      2, 1,
      [&](double, const VectorXd& x, const VectorXd& u, VectorXd& dx) {
        dx << x[1], -9.81 * std::sin(x[0]) + u[0] + friction(x[1]);
      },
      ts);
  RowMatrixX<double> w = VectorXd::LinSpaced(30, -3, 3);  // friction samples on ω
  VectorXd z = w.col(0).unaryExpr(friction);
  auto gp = std::make_shared<const GpModel>(fit_model(w, z));
  GpSystem system(f, gp, (MatrixXd(2, 1) << 0, ts).finished(),    // Bd: g enters ω
                  (MatrixXd(1, 3) << 0, 1, 0).finished());        // S: the GP sees ω
  system.set_output_matrix((MatrixXd(1, 2) << 1, 0).finished());  // C: track θ
  MpcProblem problem(system, /*horizon=*/25);
  problem.set_weights(MatrixXd::Constant(1, 1, 100), MatrixXd::Constant(1, 1, 0.01));
  problem.set_input_constraints(Polytope::box(VectorXd::Constant(1, -8), VectorXd::Constant(1, 8)),
                                /*probability=*/0.95);
  LpvMpc mpc(problem);  // LPV-EM: Algorithm 1 with exact moments
  ClosedLoopSettings loop;
  loop.steps = 100;
  auto reference = [&](Index k, Eigen::Ref<VectorXd> r) { r[0] = 0.5 * std::sin(k * ts); };
  auto run = run_closed_loop(plant, make_controller(mpc), reference, VectorXd::Zero(2), loop);
  std::cout << "max |θ − r| = " << run.metrics.tracking_error_max << " rad, "
            << 1e3 * run.metrics.cycle_time_mean_s << " ms per step\n";
  return run.metrics.controller_failures == 0 ? 0 : 1;
}
