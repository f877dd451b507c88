/// \file
/// Forward-mode automatic differentiation scalars used to differentiate through gpmpc's
/// Scalar-templated numerics (Eigen's unsupported AutoDiff module), and value_of(), the double
/// behind any of them. It depends on nothing of gpmpc but fwd.hpp, so every layer may use it.
#pragma once

#include <Eigen/Core>
#include <type_traits>
#include <unsupported/Eigen/AutoDiff>

#include "gpmpc/fwd.hpp"

namespace gpmpc {

/// A scalar carrying its value and a dynamic-size gradient (allocates; for tests and setup,
/// and for NMPC stages wider than kMaxWideJetVariables).
using AutoDiff = Eigen::AutoDiffScalar<VectorXd>;

/// A scalar with a gradient of at most N entries stored inline: arithmetic on it never
/// allocates, and copies move only the entries in use. N bounds the stack size of every
/// temporary (8N + 16 bytes), so pick the smallest capacity that fits.
template <int N>
using JetN = Eigen::AutoDiffScalar<Eigen::Matrix<double, Eigen::Dynamic, 1, 0, N, 1>>;

/// Largest number of variables a Jet differentiates with respect to: the state–input vector
/// w = (x, u) of a stage, nx + nu ≤ 32.
inline constexpr int kMaxJetVariables = 32;

/// The Jet of the nominal model's Jacobian (nx + nu ≤ kMaxJetVariables) and of the NMPC stages
/// with at most kMaxJetVariables variables: real-time safe.
using Jet = JetN<kMaxJetVariables>;

/// Largest number of variables a WideJet holds: an NMPC stage (μx, vech Σx, μu) has
/// nx + nx(nx+1)/2 + nu of them, 48 for the QArm (nx = 8, nu = 4).
inline constexpr int kMaxWideJetVariables = 64;

/// The Jet of the NMPC stages with kMaxJetVariables < nvars ≤ kMaxWideJetVariables.
using WideJet = JetN<kMaxWideJetVariables>;

/// Second-order scalar with inline storage: a Jet whose entries are Jets. It gives the nominal
/// model's value, Jacobian and second derivatives in w = (x, u) in one pass, without
/// allocating (NominalLinearizationTpl for automatic-differentiation scalars).
using Jet2 = Eigen::AutoDiffScalar<Eigen::Matrix<Jet, Eigen::Dynamic, 1, 0, kMaxJetVariables, 1>>;

/// Whether S is one of Eigen's AutoDiffScalar types.
template <typename S>
struct is_autodiff : std::false_type {};
template <typename D>
struct is_autodiff<Eigen::AutoDiffScalar<D>> : std::true_type {};
/// is_autodiff<S>::value.
template <typename S>
inline constexpr bool is_autodiff_v = is_autodiff<S>::value;

/// The double value behind a scalar: identity for arithmetic types, `.value()` (recursively)
/// for automatic-differentiation scalars. Checks of finiteness, signs and sizes on Scalar data
/// look at this value, so they mean the same for double and for AD.
template <typename S>
double value_of(const S& s) {
  if constexpr (std::is_arithmetic_v<S>)
    return static_cast<double>(s);
  else
    return value_of(s.value());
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
