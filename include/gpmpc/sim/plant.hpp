/// \file
/// A continuous-time plant ẋ = F(t, x, u) sampled under zero-order hold: the input is held
/// constant over one sampling period Ts and the state is integrated by classic RK4.
#pragma once

#include <cmath>
#include <functional>
#include <stdexcept>
#include <string>
#include <utility>

#include "gpmpc/fwd.hpp"

namespace gpmpc {

/// A continuous-time plant ẋ = F(t, x, u) under zero-order hold with sampling period Ts.
///
/// One call of step() integrates x(t) → x(t + Ts) with u held constant, by `substeps` steps of
/// the classic fourth-order Runge–Kutta method (step h = Ts / substeps, global error O(h⁴)).
/// The right-hand side is the user's callable; it receives `xdot` already sized nx and must
/// write all nx entries without resizing it:
/// \code
///   ZohPlant plant(2, 1, [](double, const VectorXd& x, const VectorXd& u, VectorXd& xdot) {
///     xdot[0] = x[1];
///     xdot[1] = (1 - x[0] * x[0]) * x[1] - x[0] + u[0];
///   }, /*ts=*/0.02, /*substeps=*/10);
/// \endcode
/// The stage vectors are allocated by the constructor; step() allocates nothing (as long as
/// the callable does not), so a closed loop can run it at every sample.
class ZohPlant {
 public:
  /// Right-hand side F(t, x, u) → ẋ; `xdot` arrives sized nx.
  using Dynamics =
      std::function<void(double t, const VectorXd& x, const VectorXd& u, VectorXd& xdot)>;

  /// \param nx, nu    state and input dimensions (nx ≥ 1, nu ≥ 0).
  /// \param dynamics  F(t, x, u) (must be callable).
  /// \param ts        sampling period Ts > 0 (finite).
  /// \param substeps  RK4 steps per period (≥ 1).
  /// \throws std::invalid_argument naming the offending argument.
  ZohPlant(Index nx, Index nu, Dynamics dynamics, double ts, int substeps = 10)
      : nx_(nx), nu_(nu), ts_(ts), substeps_(substeps), f_(std::move(dynamics)) {
    if (nx < 1) throw std::invalid_argument("ZohPlant: state dimension must be >= 1");
    if (nu < 0) throw std::invalid_argument("ZohPlant: input dimension must be >= 0");
    if (!f_) throw std::invalid_argument("ZohPlant: dynamics callable is empty");
    if (!(ts > 0) || !std::isfinite(ts))
      throw std::invalid_argument("ZohPlant: sampling period must be finite and > 0, got " +
                                  std::to_string(ts));
    if (substeps < 1)
      throw std::invalid_argument("ZohPlant: substeps must be >= 1, got " +
                                  std::to_string(substeps));
    x_.resize(nx);
    tmp_.resize(nx);
    k1_.resize(nx);
    k2_.resize(nx);
    k3_.resize(nx);
    k4_.resize(nx);
    u_.resize(nu);
  }

  Index state_dim() const { return nx_; }         ///< nx
  Index input_dim() const { return nu_; }         ///< nu
  double sampling_period() const { return ts_; }  ///< Ts
  int substeps() const { return substeps_; }      ///< RK4 steps per period

  /// x_next = x(t + Ts) from x(t) = x with u held over [t, t + Ts).
  /// `x_next` may alias `x`; it is resized to nx if needed (no allocation once sized).
  /// \throws std::invalid_argument on wrong sizes of x or u.
  void step(double t, const Eigen::Ref<const VectorXd>& x, const Eigen::Ref<const VectorXd>& u,
            VectorXd& x_next) {
    if (x.size() != nx_ || u.size() != nu_)
      throw std::invalid_argument("ZohPlant::step: x must have " + std::to_string(nx_) +
                                  " entries and u " + std::to_string(nu_) + ", got " +
                                  std::to_string(x.size()) + " and " + std::to_string(u.size()));
    x_ = x;
    u_ = u;  // the callable takes const VectorXd&: copy once into owned storage
    const double h = ts_ / substeps_;
    for (int s = 0; s < substeps_; ++s) {
      // Substep times from the index, not by accumulation, so that t + Ts is hit exactly.
      const double ts0 = t + h * s;
      eval(ts0, x_, k1_);
      tmp_ = x_ + (0.5 * h) * k1_;
      eval(ts0 + 0.5 * h, tmp_, k2_);
      tmp_ = x_ + (0.5 * h) * k2_;
      eval(ts0 + 0.5 * h, tmp_, k3_);
      tmp_ = x_ + h * k3_;
      eval(ts0 + h, tmp_, k4_);
      x_ += (h / 6.0) * (k1_ + 2.0 * k2_ + 2.0 * k3_ + k4_);
    }
    x_next = x_;
  }

 private:
  void eval(double t, const VectorXd& x, VectorXd& xdot) {
    f_(t, x, u_, xdot);
    if (xdot.size() != nx_)  // a resizing callable would silently break the stage algebra
      throw std::logic_error("ZohPlant: dynamics resized xdot to " + std::to_string(xdot.size()) +
                             " entries (expected " + std::to_string(nx_) + ")");
  }

  Index nx_, nu_;
  double ts_;
  int substeps_;
  Dynamics f_;
  VectorXd x_, tmp_, k1_, k2_, k3_, k4_, u_;
};

}  // namespace gpmpc
