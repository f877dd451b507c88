/// \file
/// Operations on an input plan μu(0..Np−1) (nu × Np) shared by the MPC controllers: the shift
/// (30) that warm-starts the next control step, and the clip into the input box.
#pragma once

#include <Eigen/Core>

namespace gpmpc {

/// (30) in place: μu(i) ← μu(i+1) for i < Np − 1, the last input repeated. No allocation.
inline void shift_plan(Eigen::Ref<Eigen::MatrixXd> plan) {
  for (Eigen::Index i = 0; i + 1 < plan.cols(); ++i) plan.col(i) = plan.col(i + 1);
}

/// Clips every column of `plan` (or a single input, one column) into [lower, upper] in place.
/// No allocation.
inline void clip_to_box(Eigen::Ref<Eigen::MatrixXd> plan, const Eigen::VectorXd& lower,
                        const Eigen::VectorXd& upper) {
  for (Eigen::Index i = 0; i < plan.cols(); ++i)
    plan.col(i) = plan.col(i).cwiseMax(lower).cwiseMin(upper);
}

}  // namespace gpmpc
