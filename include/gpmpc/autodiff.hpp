/// \file
/// Forward-mode automatic differentiation scalars used to differentiate through gpmpc's
/// Scalar-templated numerics (Eigen's unsupported AutoDiff module).
#pragma once

#include <Eigen/Core>
#include <type_traits>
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

/// Second-order scalar: a Jet-like scalar whose entries are AutoDiff. Used where a Jacobian
/// (of the nominal model) must itself be differentiated, as in the NMPC reference.
using AutoDiff2 = Eigen::AutoDiffScalar<VectorX<AutoDiff>>;

/// Second-order scalar with inline storage: a Jet whose entries are Jets. It differentiates
/// the nominal model's Jacobian when the propagation itself runs in Jet (the NMPC's stage
/// derivatives when a stage has at most kMaxJetVariables variables), without allocating.
using Jet2 =
    Eigen::AutoDiffScalar<Eigen::Matrix<Jet, Eigen::Dynamic, 1, 0, kMaxJetVariables, 1>>;

/// The scalar in which the Jacobian of f is taken when the propagation runs in `Scalar`.
template <typename Scalar> struct JacobianScalar;
template <> struct JacobianScalar<double> { using type = Jet; };
template <> struct JacobianScalar<Jet> { using type = Jet2; };
template <> struct JacobianScalar<AutoDiff> { using type = AutoDiff2; };

/// The double value behind a scalar: identity for arithmetic types, `.value()` (recursively)
/// for automatic-differentiation scalars.
template <typename S>
double value_of(const S& s) {
  if constexpr (std::is_arithmetic_v<S>) return static_cast<double>(s);
  else return value_of(s.value());
}

/// x as AutoDiff variables: entry k gets the unit derivative e_(offset+k) of size `total`.
inline VectorX<AutoDiff> make_autodiff_variables(const Eigen::Ref<const VectorXd>& x,
                                                 Index total = -1, Index offset = 0) {
  if (total < 0) total = x.size();
  VectorX<AutoDiff> v(x.size());
  for (Index k = 0; k < x.size(); ++k) v[k] = AutoDiff(x[k], total, offset + k);
  return v;
}

}  // namespace gpmpc
