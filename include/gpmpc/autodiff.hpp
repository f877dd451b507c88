/// \file
/// Forward-mode automatic differentiation scalars used to differentiate through gpmpc's
/// Scalar-templated numerics (Eigen's unsupported AutoDiff module).
#pragma once

#include <Eigen/Core>
#include <unsupported/Eigen/AutoDiff>

#include "gpmpc/fwd.hpp"

namespace gpmpc {

/// A scalar carrying its value and a dynamic-size gradient (allocates; for tests and setup).
using AutoDiff = Eigen::AutoDiffScalar<VectorXd>;

/// Largest number of variables a Jet differentiates with respect to: the state–input vector
/// w = (x, u) of a stage, nx + nu ≤ 32.
inline constexpr int kMaxJetVariables = 32;

/// A scalar with a gradient of at most kMaxJetVariables entries stored inline: arithmetic on
/// Jets never allocates, so Jacobians of the nominal model are real-time safe.
using Jet = Eigen::AutoDiffScalar<Eigen::Matrix<double, Eigen::Dynamic, 1, 0, kMaxJetVariables, 1>>;

/// x as AutoDiff variables: entry k gets the unit derivative e_(offset+k) of size `total`.
inline VectorX<AutoDiff> make_autodiff_variables(const Eigen::Ref<const VectorXd>& x,
                                                 Index total = -1, Index offset = 0) {
  if (total < 0) total = x.size();
  VectorX<AutoDiff> v(x.size());
  for (Index k = 0; k < x.size(); ++k) v[k] = AutoDiff(x[k], total, offset + k);
  return v;
}

}  // namespace gpmpc
