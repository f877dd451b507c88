// Uses the installed gpmpc::ipopt: the NMPC reference on a scalar linear system without GP.
#include <cmath>
#include <gpmpc/gpmpc.hpp>
#include <gpmpc/mpc/nmpc.hpp>
#include <iostream>

int main() {
  using namespace gpmpc;
  // x+ = x + u, written generically as users write f (the NLP differentiates it).
  const NominalDynamics integrator(
      1, 1, [](const auto& x, const auto& u, auto& xn) { xn[0] = x[0] + u[0]; });
  const GpSystem system(integrator);
  const Index horizon = 5;
  MpcProblem problem(system, horizon);
  problem.set_weights(MatrixXd::Identity(1, 1), MatrixXd::Identity(1, 1) * 0.1);

  NmpcController nmpc(problem);
  const VectorXd x0 = VectorXd::Zero(1);
  const MatrixXd reference = MatrixXd::Ones(1, horizon);
  const NmpcResult result = nmpc.step(x0, reference);
  if (result.status != NmpcStatus::success) {
    std::cerr << "NMPC failed: " << result.solver_message << "\n";
    return 1;
  }
  std::cout << "gpmpc " << version << " NMPC: first input " << result.input[0] << " in "
            << result.iterations << " Ipopt iterations\n";
  // Tracking a reference above the state asks for a positive input, below the full step.
  return result.input[0] > 0 && result.input[0] < 1 ? 0 : 1;
}
