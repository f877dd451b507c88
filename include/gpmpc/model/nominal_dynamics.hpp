/// \file
/// The known nominal model x+ = f(x, u) of the plant (1), given by the user once, generically.
#pragma once

#include <functional>
#include <stdexcept>
#include <string>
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
/// `x_next` arrives sized nx. f is instantiated for `double`, `Jet` (real-time Jacobians),
/// `Jet2`, `AutoDiff` and `AutoDiff2` (the NMPC reference's derivatives); it must not resize its
/// arguments, and allocates nothing unless it builds temporaries itself. Its Jacobian
/// [∂f/∂x  ∂f/∂u] comes from forward-mode AD with inline-stored derivatives (no allocation),
/// unless an analytic Jacobian is supplied with set_jacobian().
class NominalDynamics {
 public:
  template <typename Scalar>
  using Function = std::function<void(const VectorX<Scalar>&, const VectorX<Scalar>&,
                                      VectorX<Scalar>&)>;
  /// Analytic Jacobian: (x, u, jacobian) with jacobian nx × (nx + nu), arriving sized.
  using JacobianFunction =
      std::function<void(const VectorXd&, const VectorXd&, MatrixXd&)>;

  NominalDynamics() = default;

  /// \throws std::invalid_argument if nx < 1, nu < 0 or nx + nu > kMaxJetVariables.
  template <typename F>
  NominalDynamics(Index nx, Index nu, F f) : nx_(nx), nu_(nu) {
    if (nx < 1) throw std::invalid_argument("NominalDynamics: state dimension must be >= 1");
    if (nu < 0) throw std::invalid_argument("NominalDynamics: input dimension must be >= 0");
    if (nx + nu > kMaxJetVariables)
      throw std::invalid_argument("NominalDynamics: nx + nu = " + std::to_string(nx + nu) +
                                  " exceeds kMaxJetVariables = " +
                                  std::to_string(kMaxJetVariables));
    f_double_ = f;
    f_jet_ = f;
    f_jet2_ = f;
    f_autodiff_ = f;
    f_autodiff2_ = std::move(f);
  }

  /// Replaces automatic differentiation by an analytic Jacobian [∂f/∂x  ∂f/∂u].
  void set_jacobian(JacobianFunction jacobian) { jacobian_ = std::move(jacobian); }
  bool has_analytic_jacobian() const { return static_cast<bool>(jacobian_); }

  Index state_dim() const { return nx_; }  ///< nx
  Index input_dim() const { return nu_; }  ///< nu

  /// x_next = f(x, u) in any supported scalar (double, Jet, Jet2, AutoDiff, AutoDiff2).
  template <typename Scalar>
  void evaluate(const VectorX<Scalar>& x, const VectorX<Scalar>& u,
                VectorX<Scalar>& x_next) const {
    if constexpr (std::is_same_v<Scalar, double>) f_double_(x, u, x_next);
    else if constexpr (std::is_same_v<Scalar, Jet>) f_jet_(x, u, x_next);
    else if constexpr (std::is_same_v<Scalar, Jet2>) f_jet2_(x, u, x_next);
    else if constexpr (std::is_same_v<Scalar, AutoDiff>) f_autodiff_(x, u, x_next);
    else if constexpr (std::is_same_v<Scalar, AutoDiff2>) f_autodiff2_(x, u, x_next);
    else static_assert(sizeof(Scalar) == 0, "NominalDynamics: unsupported scalar type");
  }

 private:
  template <typename> friend class NominalLinearizationTpl;
  Index nx_ = 0, nu_ = 0;
  Function<double> f_double_;
  Function<Jet> f_jet_;
  Function<Jet2> f_jet2_;
  Function<AutoDiff> f_autodiff_;
  Function<AutoDiff2> f_autodiff2_;
  JacobianFunction jacobian_;
};

/// The workspace that evaluates f and its Jacobian at a point without allocating (for
/// Scalar = double; with Scalar = Jet or AutoDiff the Jacobian is differentiated too, through
/// Jet2 or AutoDiff2, and the analytic Jacobian, a double function, is not used).
template <typename Scalar>
class NominalLinearizationTpl {
 public:
  using Vector = VectorX<Scalar>;
  using Matrix = MatrixX<Scalar>;
  using JetType = typename JacobianScalar<Scalar>::type;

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
    for (Index k = 0; k < nx; ++k) seed(x_jet_[k], x[k], nw, k);
    for (Index k = 0; k < nu; ++k) seed(u_jet_[k], u[k], nw, nx + k);
    for (Index k = 0; k < nx; ++k) {
      next_jet_[k].value() = Scalar(0);
      next_jet_[k].derivatives().setZero(nw);
    }
    dynamics_->evaluate(x_jet_, u_jet_, next_jet_);
    for (Index r = 0; r < nx; ++r) {
      value[r] = next_jet_[r].value();
      // A component that does not depend on (x, u) may come back with an empty gradient.
      if (next_jet_[r].derivatives().size() == nw)
        jacobian.row(r) = next_jet_[r].derivatives().transpose();
      else
        jacobian.row(r).setZero();
    }
  }

 private:
  static void seed(JetType& jet, const Scalar& value, Index n, Index k) {
    jet.value() = value;
    jet.derivatives().setZero(n);
    jet.derivatives()[k] = Scalar(1);
  }

  const NominalDynamics* dynamics_;
  VectorX<JetType> x_jet_, u_jet_, next_jet_;
};

using NominalLinearization = NominalLinearizationTpl<double>;

}  // namespace gpmpc
