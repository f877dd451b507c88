// The constraint table of the sparse solver (qp/sparse/model.hpp).
#include "gpmpc/qp/sparse/model.hpp"

#include <cmath>

namespace gpmpc::qp::sparse {

void ConstraintMap::setup(const StageQp& qp) {
  nx_ = qp.nx;
  nu_ = qp.nu;
  N_ = qp.horizon();
  nc_.resize(static_cast<std::size_t>(N_ + 1));
  list_.clear();
  for (Index i = 0; i < N_; ++i)
    for (Index c = 0; c < nu_; ++c) list_.push_back({Kind::input_bound, i, c});
  for (Index i = 0; i <= N_; ++i) {
    const Index nc = i == N_ ? qp.terminal.D.rows() : stage(qp, i).D.rows();
    nc_[static_cast<std::size_t>(i)] = nc;
    for (Index r = 0; r < nc; ++r) list_.push_back({Kind::polytope, i, r});
    if (i == 0) continue;
    const VectorXd& xl = x_lower(qp, i);
    const VectorXd& xu = x_upper(qp, i);
    for (Index c = 0; c < nx_; ++c)
      if (std::isfinite(xl[c]) || std::isfinite(xu[c])) list_.push_back({Kind::state_bound, i, c});
  }
}

bool ConstraintMap::has_structure_of_setup(const StageQp& qp) const {
  if (qp.nx != nx_ || qp.nu != nu_ || qp.horizon() != N_) return false;
  for (Index i = 0; i <= N_; ++i) {
    const Index nc = i == N_ ? qp.terminal.D.rows() : stage(qp, i).D.rows();
    if (nc != nc_[static_cast<std::size_t>(i)]) return false;
  }
  std::size_t t = static_cast<std::size_t>(bounds());
  for (Index i = 1; i <= N_; ++i) {
    while (t < list_.size() && list_[t].stage < i) ++t;
    while (t < list_.size() && list_[t].stage == i && list_[t].kind == Kind::polytope) ++t;
    const VectorXd& xl = x_lower(qp, i);
    const VectorXd& xu = x_upper(qp, i);
    for (Index c = 0; c < nx_; ++c) {
      const bool has = t < list_.size() && list_[t].stage == i &&
                       list_[t].kind == Kind::state_bound && list_[t].index == c;
      if (has) {
        ++t;
      } else if (std::isfinite(xl[c]) || std::isfinite(xu[c])) {
        return false;
      }
    }
  }
  return true;
}

void ConstraintMap::read_bounds(const StageQp& qp, VectorXd& lower, VectorXd& upper) const {
  for (Index k = 0; k < size(); ++k) {
    const Constraint& c = (*this)[k];
    switch (c.kind) {
      case Kind::input_bound:
        lower[k] = stage(qp, c.stage).u_lower[c.index];
        upper[k] = stage(qp, c.stage).u_upper[c.index];
        break;
      case Kind::polytope:
        lower[k] = c.stage == N_ ? qp.terminal.lower[c.index] : stage(qp, c.stage).lower[c.index];
        upper[k] = c.stage == N_ ? qp.terminal.upper[c.index] : stage(qp, c.stage).upper[c.index];
        break;
      case Kind::state_bound:
        lower[k] = x_lower(qp, c.stage)[c.index];
        upper[k] = x_upper(qp, c.stage)[c.index];
        break;
    }
  }
}

}  // namespace gpmpc::qp::sparse
