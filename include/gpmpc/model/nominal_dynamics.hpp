/// \file
/// The known nominal model x+ = f(x, u) of the plant (1), given by the user once, generically.
#pragma once

#include <algorithm>
#include <functional>
#include <stdexcept>
#include <string>
#include <type_traits>
#include <utility>

#include "gpmpc/autodiff.hpp"

namespace gpmpc {

/// Discrete-time nominal dynamics x+ = f(x, u), x ∈ R^nx, u ∈ R^nu.
///
/// The user writes f once, generic in the scalar type, so that derivatives come from automatic
/// differentiation of the very code that is simulated:
/// \code
///   auto f = [](const auto& x, const auto& u, auto& x_next) {   // Eigen vectors of one scalar
///     x_next[0] = x[0] + 0.02 * x[1];
///     x_next[1] = x[1] + 0.02 * ((1 - x[0] * x[0]) * x[1] - x[0] + u[0]);
///   };
///   NominalDynamics dynamics(2, 1, f);
/// \endcode
/// `x_next` arrives sized nx. f is instantiated for `double`, `Jet` (real-time Jacobians) and
/// `Jet2` (its second derivatives, from which the derivatives of the stage maps that AD
/// scalars such as WideJet or AutoDiff propagate are chained); it must not resize its
/// arguments, and allocates nothing unless it builds temporaries itself. Its Jacobian
/// [∂f/∂x  ∂f/∂u] comes from forward-mode AD with inline-stored derivatives (no allocation),
/// unless an analytic Jacobian is supplied with set_jacobian().
class NominalDynamics {
 public:
  /// f(x, u, x_next) for one scalar type (double or an AD scalar).
  template <typename Scalar>
  using Function =
      std::function<void(const VectorX<Scalar>&, const VectorX<Scalar>&, VectorX<Scalar>&)>;
  /// Analytic Jacobian: (x, u, jacobian) with jacobian nx × (nx + nu), arriving sized.
  using JacobianFunction = std::function<void(const VectorXd&, const VectorXd&, MatrixXd&)>;

  NominalDynamics() = default;

  /// \throws std::invalid_argument if nx < 1, nu < 0 or nx + nu > kMaxJetVariables.
  template <typename F>
  NominalDynamics(Index nx, Index nu, F f) : nx_(nx), nu_(nu) {
    if (nx < 1) throw std::invalid_argument("NominalDynamics: state dimension must be >= 1");
    if (nu < 0) throw std::invalid_argument("NominalDynamics: input dimension must be >= 0");
    if (nx + nu > kMaxJetVariables)
      throw std::invalid_argument(
          "NominalDynamics: nx + nu = " + std::to_string(nx + nu) +
          " exceeds kMaxJetVariables = " + std::to_string(kMaxJetVariables));
    f_double_ = f;
    f_jet_ = f;
    f_jet2_ = std::move(f);
  }

  /// Replaces automatic differentiation by an analytic Jacobian [∂f/∂x  ∂f/∂u].
  void set_jacobian(JacobianFunction jacobian) { jacobian_ = std::move(jacobian); }
  /// Whether set_jacobian() gave an analytic Jacobian.
  bool has_analytic_jacobian() const { return static_cast<bool>(jacobian_); }

  Index state_dim() const { return nx_; }  ///< nx
  Index input_dim() const { return nu_; }  ///< nu

  /// x_next = f(x, u) in any supported scalar (double, Jet, Jet2).
  template <typename Scalar>
  void evaluate(const VectorX<Scalar>& x, const VectorX<Scalar>& u, VectorX<Scalar>& x_next) const {
    if constexpr (std::is_same_v<Scalar, double>)
      f_double_(x, u, x_next);
    else if constexpr (std::is_same_v<Scalar, Jet>)
      f_jet_(x, u, x_next);
    else if constexpr (std::is_same_v<Scalar, Jet2>)
      f_jet2_(x, u, x_next);
    else
      static_assert(sizeof(Scalar) == 0, "NominalDynamics: unsupported scalar type");
  }

 private:
  template <typename>
  friend class NominalLinearizationTpl;
  Index nx_ = 0, nu_ = 0;
  Function<double> f_double_;
  Function<Jet> f_jet_;
  Function<Jet2> f_jet2_;
  JacobianFunction jacobian_;
};

/// The workspace that evaluates f and its Jacobian at a point without allocating.
///
/// Scalar = double: the Jacobian by Jet (or the analytic one). Scalar = an AD scalar (Jet,
/// WideJet, AutoDiff), whose (x, u) carry derivatives ẋ, u̇ with respect to some variables s:
/// f is run once in Jet2 at the values of (x, u), which gives f, J = ∂f/∂w and ∂²f/∂w², and
/// the chain rule gives the derivatives with respect to s exactly,
///   ∂f/∂s = J ẇ,   ∂J(r, c)/∂s = Σ_k ∂²f_r/∂w_c∂w_k ẇ_k,   ẇ = (ẋ, u̇).
/// So the cost of second order grows with nx + nu, not with the number of variables s, and f
/// is never instantiated in the (possibly wide) AD scalar. The analytic Jacobian, a double
/// function without second derivatives, is not used then.
template <typename Scalar>
class NominalLinearizationTpl {
 public:
  using Vector = VectorX<Scalar>;  ///< Vector of the scalar type.
  using Matrix = MatrixX<Scalar>;  ///< Matrix of the scalar type.
  static_assert(std::is_same_v<Scalar, double> || is_autodiff_v<Scalar>,
                "NominalLinearizationTpl: Scalar must be double or an AutoDiffScalar");
  /// Jet for the Jacobian in double, Jet2 for value, Jacobian and second derivatives.
  using Seed = std::conditional_t<std::is_same_v<Scalar, double>, Jet, Jet2>;

  /// Linearises `dynamics`, kept by reference (it must outlive this object).
  explicit NominalLinearizationTpl(const NominalDynamics& dynamics)
      : dynamics_(&dynamics),
        x_jet_(dynamics.state_dim()),
        u_jet_(dynamics.input_dim()),
        next_jet_(dynamics.state_dim()) {}

  /// value = f(x, u) (nx) and jacobian = [∂f/∂x  ∂f/∂u] (nx × (nx + nu), sized by the caller).
  void linearize(const Vector& x, const Vector& u, Vector& value, Matrix& jacobian) {
    const Index nx = dynamics_->nx_, nu = dynamics_->nu_, nw = nx + nu;
    if constexpr (std::is_same_v<Scalar, double>) {
      if (dynamics_->jacobian_) {
        dynamics_->f_double_(x, u, value);
        dynamics_->jacobian_(x, u, jacobian);
        return;
      }
    }
    for (Index k = 0; k < nx; ++k) seed(x_jet_[k], value_of(x[k]), nw, k);
    for (Index k = 0; k < nu; ++k) seed(u_jet_[k], value_of(u[k]), nw, nx + k);
    for (Index k = 0; k < nx; ++k) seed(next_jet_[k], 0.0, nw, -1);
    dynamics_->evaluate(x_jet_, u_jet_, next_jet_);
    if constexpr (std::is_same_v<Scalar, double>) {
      for (Index r = 0; r < nx; ++r) {
        value[r] = next_jet_[r].value();
        // A component that does not depend on (x, u) may come back with an empty gradient.
        if (next_jet_[r].derivatives().size() == nw)
          jacobian.row(r) = next_jet_[r].derivatives().transpose();
        else
          jacobian.row(r).setZero();
      }
    } else {
      chain(x, u, value, jacobian);
    }
  }

 private:
  // Jet: value v, derivative e_k (none for k < 0). Jet2: value (v, e_k), derivative e_k
  // with zero second derivatives; every derivative vector sized nw, so f never meets an
  // empty one.
  static void seed(Seed& jet, double v, Index n, Index k) {
    if constexpr (std::is_same_v<Seed, Jet>) {
      jet.value() = v;
      jet.derivatives().setZero(n);
      if (k >= 0) jet.derivatives()[k] = 1;
    } else {
      jet.value().value() = v;
      jet.value().derivatives().setZero(n);
      if (k >= 0) jet.value().derivatives()[k] = 1;
      jet.derivatives().resize(n);
      for (Index c = 0; c < n; ++c) {
        jet.derivatives()[c].value() = c == k ? 1.0 : 0.0;
        jet.derivatives()[c].derivatives().setZero(n);
      }
    }
  }

  // Derivatives of f(w(s)) and J(w(s)) with respect to s from J and ∂²f/∂w² (class comment).
  void chain(const Vector& x, const Vector& u, Vector& value, Matrix& jacobian) const {
    const Index nx = dynamics_->nx_, nu = dynamics_->nu_, nw = nx + nu;
    Index ns = 0;  // the number of variables s (a constant may carry none)
    for (Index k = 0; k < nx; ++k) ns = std::max(ns, Index(x[k].derivatives().size()));
    for (Index k = 0; k < nu; ++k) ns = std::max(ns, Index(u[k].derivatives().size()));
    auto w_dot = [&](Index k) -> const auto& {
      return k < nx ? x[k].derivatives() : u[k - nx].derivatives();
    };
    for (Index r = 0; r < nx; ++r) {
      const Jet2& f = next_jet_[r];
      // A component that does not depend on (x, u) may come back with empty derivatives.
      const bool depends = f.derivatives().size() == nw;
      value[r].value() = f.value().value();
      value[r].derivatives().setZero(ns);
      for (Index c = 0; c < nw; ++c) {
        Scalar& j = jacobian(r, c);
        j.value() = depends ? f.derivatives()[c].value() : 0.0;
        j.derivatives().setZero(ns);
        if (!depends) continue;
        const auto& wc = w_dot(c);
        if (j.value() != 0 && wc.size() == ns) value[r].derivatives() += j.value() * wc;
        const auto& second = f.derivatives()[c].derivatives();
        if (second.size() != nw) continue;
        for (Index k = 0; k < nw; ++k) {
          const auto& wk = w_dot(k);
          if (second[k] != 0 && wk.size() == ns) j.derivatives() += second[k] * wk;
        }
      }
    }
  }

  const NominalDynamics* dynamics_;
  VectorX<Seed> x_jet_, u_jet_, next_jet_;
};

/// The linearisation in doubles.
using NominalLinearization = NominalLinearizationTpl<double>;

}  // namespace gpmpc
