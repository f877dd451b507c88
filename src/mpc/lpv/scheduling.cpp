// The scheduling of Algorithm 1 and the model at it.
#include "gpmpc/mpc/lpv/scheduling.hpp"

#include <algorithm>

namespace gpmpc {

void Scheduling::assign_point(const Scheduling& other) {
  for (std::size_t i = 0; i < state_mean.size(); ++i) {
    state_mean[i] = other.state_mean[i];
    state_cov[i] = other.state_cov[i];
  }
  for (std::size_t i = 0; i < input_mean.size(); ++i) input_mean[i] = other.input_mean[i];
}

Scheduling make_scheduling(const Propagator& propagator) {
  const GpSystem& sys = propagator.system();
  const Index nx = sys.state_dim(), nu = sys.input_dim();
  const auto np = std::size_t(propagator.horizon());
  Scheduling p;
  p.state_mean.assign(np + 1, VectorXd::Zero(nx));
  p.input_mean.assign(np, VectorXd::Zero(nu));
  p.state_cov.assign(np + 1, MatrixXd::Zero(nx, nx));
  p.model.assign(np, propagator.make_stage());
  return p;
}

namespace {

// max over i < Np of the change from p to q, read from their state_mean, input_mean and
// state_cov (a Scheduling or a Trajectory).
template <typename From, typename To>
double max_change(const From& p, const To& q) {
  double d = 0;
  for (std::size_t i = 0; i < p.input_mean.size(); ++i) {
    d = std::max(d, (q.state_mean[i] - p.state_mean[i]).cwiseAbs().maxCoeff());
    d = std::max(d, (q.input_mean[i] - p.input_mean[i]).cwiseAbs().maxCoeff());
    d = std::max(d, (q.state_cov[i] - p.state_cov[i]).cwiseAbs().maxCoeff());
  }
  return d;
}

}  // namespace

double scheduling_change(const Scheduling& p, const Scheduling& q) { return max_change(p, q); }

double scheduling_change(const Scheduling& p, const Trajectory& simulation) {
  return max_change(p, simulation);
}

Scheduler::Scheduler(const Propagator& propagator, MomentMethod method)
    : method_(method),
      next_mean_(VectorXd::Zero(propagator.system().state_dim())),
      next_cov_(MatrixXd::Zero(next_mean_.size(), next_mean_.size())) {}

void Scheduler::at_rest(const VectorXd& x0, Propagator& propagator, Scheduling& p) {
  for (std::size_t i = 0; i < p.state_mean.size(); ++i) {
    p.state_mean[i] = x0;
    p.state_cov[i].setZero();
  }
  for (VectorXd& u : p.input_mean) u.setZero();
  evaluate_model(propagator, p);
}

void Scheduler::on_simulation(const Trajectory& simulation, Scheduling& p) const {
  for (std::size_t i = 0; i < p.state_mean.size(); ++i) {
    p.state_mean[i] = simulation.state_mean[i];
    p.state_cov[i] = simulation.state_cov[i];
  }
  for (std::size_t i = 0; i < p.input_mean.size(); ++i) {
    p.input_mean[i] = simulation.input_mean[i];
    p.model[i] = simulation.stage[i];
  }
}

void Scheduler::on_prediction(const Eigen::Ref<const MatrixXd>& predicted_states,
                              const Trajectory& simulation, Propagator& propagator, Scheduling& p) {
  for (std::size_t i = 0; i < p.state_mean.size(); ++i) {
    p.state_mean[i] = predicted_states.col(Index(i));
    p.state_cov[i] = simulation.state_cov[i];
  }
  for (std::size_t i = 0; i < p.input_mean.size(); ++i) p.input_mean[i] = simulation.input_mean[i];
  evaluate_model(propagator, p);
}

void Scheduler::evaluate_model(Propagator& propagator, Scheduling& p) {
  for (std::size_t i = 0; i < p.model.size(); ++i)
    propagator.step(method_, p.state_mean[i], p.state_cov[i], p.input_mean[i], p.model[i],
                    next_mean_, next_cov_);
}

}  // namespace gpmpc
