// The merit of a plan: (20) of its simulation plus the ℓ1 penalty of (21) and the rate limits.
#include "gpmpc/mpc/lpv/merit.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace gpmpc {

LpvMerit::LpvMerit(const MpcProblem& problem, double constraint_penalty)
    : problem_(&problem), constraint_penalty_(constraint_penalty) {
  const GpSystem& sys = problem.system();
  const Index nx = sys.state_dim(), nu = sys.input_dim();
  const MatrixXd& c = sys.output_matrix();
  const MatrixXd& k = sys.feedback_gain();
  output_weight_ = c.transpose() * problem.state_weight() * c;
  input_weight_ = k.transpose() * problem.input_weight() * k;
  output_error_.setZero(c.rows());
  weighted_error_.setZero(c.rows());
  weighted_input_.setZero(nu);
  k_sigma_.setZero(nu, nx);
  input_cov_.setZero(nu, nu);
}

double LpvMerit::operator()(const Trajectory& simulation,
                            const Eigen::Ref<const MatrixXd>& reference,
                            const InputLimiter& limits) {
  double m = tracking_cost(simulation, reference);
  if (constraint_penalty_ > 0)
    m += constraint_penalty_ *
         (constraint_violation(simulation) + limits.rate_violation(simulation.input_mean));
  return std::isfinite(m) ? m : std::numeric_limits<double>::infinity();
}

double LpvMerit::tracking_cost(const Trajectory& simulation,
                               const Eigen::Ref<const MatrixXd>& reference) {
  const Index np = problem_->horizon();
  const MatrixXd& c = problem_->system().output_matrix();
  const bool traces = problem_->variance_cost();
  double cost = 0;
  for (Index i = 1; i <= np; ++i) {
    const auto si = std::size_t(i);
    output_error_ = reference.col(i - 1);
    output_error_.noalias() -= c * simulation.state_mean[si];
    weighted_error_.noalias() = problem_->state_weight() * output_error_;
    cost += output_error_.dot(weighted_error_);
    if (traces) cost += output_weight_.cwiseProduct(simulation.state_cov[si]).sum();
  }
  for (Index i = 0; i < np; ++i) {
    const auto si = std::size_t(i);
    weighted_input_.noalias() = problem_->input_weight() * simulation.input_mean[si];
    cost += simulation.input_mean[si].dot(weighted_input_);
    if (traces) cost += input_weight_.cwiseProduct(simulation.state_cov[si]).sum();
  }
  return cost;
}

double LpvMerit::constraint_violation(const Trajectory& simulation) {
  const Index np = problem_->horizon();
  const MatrixXd& k = problem_->system().feedback_gain();
  double violation = 0;
  if (const auto& st = problem_->state_constraints())
    for (Index i = 1; i <= np; ++i) {
      const auto si = std::size_t(i);
      for (Index j = 0; j < st->rows(); ++j)
        violation += std::max(0.0, st->polytope().normals.row(j).dot(simulation.state_mean[si]) -
                                       st->tightened_bound(j, simulation.state_cov[si]));
    }
  if (const auto& in = problem_->input_constraints())
    for (Index i = 0; i < np; ++i) {
      const auto si = std::size_t(i);
      k_sigma_.noalias() = k * simulation.state_cov[si];
      input_cov_.noalias() = k_sigma_ * k.transpose();  // K Σx Kᵀ
      for (Index j = 0; j < in->rows(); ++j)
        violation += std::max(0.0, in->polytope().normals.row(j).dot(simulation.input_mean[si]) -
                                       in->tightened_bound(j, input_cov_));
    }
  return violation;
}

}  // namespace gpmpc
