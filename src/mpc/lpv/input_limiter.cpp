// The input box and the input-rate limits of the applied input.
#include "gpmpc/mpc/lpv/input_limiter.hpp"

#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

#include "gpmpc/mpc/plan.hpp"

namespace gpmpc {

InputLimiter::InputLimiter(const MpcProblem& problem) {
  const Index nu = problem.system().input_dim();
  if (problem.input_constraints()) {
    problem.input_constraints()->polytope().implied_box(lower_, upper_);
  } else {
    lower_ = VectorXd::Constant(nu, -std::numeric_limits<double>::infinity());
    upper_ = VectorXd::Constant(nu, std::numeric_limits<double>::infinity());
  }
  // The first move is free until an input has been applied; its rows stay, so the QP's
  // structure never changes.
  if (problem.has_input_rate_limits()) {
    rates_.delta = problem.input_rate_limits();
    rates_.u_previous.setZero(nu);
    rates_.first_move_free = true;
  }
}

void InputLimiter::clip(Eigen::Ref<MatrixXd> plan) const { clip_to_box(plan, lower_, upper_); }

void InputLimiter::update(qp::StageQpSolver& solver) {
  if (rates_.delta.size() == 0) return;
  rates_.first_move_free = !knows_previous_input_;
  solver.set_rate_limits(rates_);  // the rows of setup(): always taken
}

void InputLimiter::set_previous_input(const Eigen::Ref<const VectorXd>& input) {
  const Index nu = lower_.size();
  if (input.size() != nu)
    throw std::invalid_argument("LPV-MPC: the previous input must have size nu = " +
                                std::to_string(nu));
  if (!input.allFinite()) throw std::invalid_argument("LPV-MPC: the previous input is not finite");
  if (rates_.u_previous.size() != 0) rates_.u_previous = input;
  knows_previous_input_ = true;
}

double InputLimiter::rate_violation(const std::vector<VectorXd>& inputs) const {
  if (rates_.delta.size() == 0) return 0;
  double violation = 0;
  for (std::size_t i = knows_previous_input_ ? 0 : 1; i < inputs.size(); ++i) {
    const VectorXd& u = inputs[i];
    const VectorXd& before = i == 0 ? rates_.u_previous : inputs[i - 1];
    for (Index c = 0; c < u.size(); ++c)
      violation += std::max(0.0, std::abs(u[c] - before[c]) - rates_.delta[c]);
  }
  return violation;
}

void InputLimiter::limit(VectorXd& input) {
  if (rates_.delta.size() != 0 && knows_previous_input_) {
    input = input.cwiseMax(rates_.u_previous - rates_.delta);
    input = input.cwiseMin(rates_.u_previous + rates_.delta);
  }
  clip(input);
  if (rates_.u_previous.size() != 0) rates_.u_previous = input;
  knows_previous_input_ = true;
}

}  // namespace gpmpc
