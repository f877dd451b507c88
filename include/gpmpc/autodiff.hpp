/// \file
/// Forward-mode automatic differentiation scalar used to differentiate through gpmpc's
/// Scalar-templated numerics (Eigen's unsupported AutoDiff module).
#pragma once

#include <Eigen/Core>
#include <unsupported/Eigen/AutoDiff>

#include "gpmpc/fwd.hpp"

namespace gpmpc {

/// A scalar carrying its value and a dynamic-size gradient.
using AutoDiff = Eigen::AutoDiffScalar<VectorXd>;

/// x as AutoDiff variables: entry k gets the unit derivative e_(offset+k) of size `total`.
inline VectorX<AutoDiff> make_autodiff_variables(const Eigen::Ref<const VectorXd>& x,
                                                 Index total = -1, Index offset = 0) {
  if (total < 0) total = x.size();
  VectorX<AutoDiff> v(x.size());
  for (Index k = 0; k < x.size(); ++k) v[k] = AutoDiff(x[k], total, offset + k);
  return v;
}

}  // namespace gpmpc
