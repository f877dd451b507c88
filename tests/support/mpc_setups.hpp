/// \file
/// Small GP-MPC problems shared by the NMPC and LPV tests: a Van der Pol oscillator whose GP
/// sees (x2, u), and a discrete double-integrator-like linear system without GP (with its
/// independently built LQ solution).
#pragma once

#include <Eigen/Cholesky>
#include <memory>
#include <optional>
#include <random>

#include "gpmpc/mpc/problem.hpp"
#include "support/random_models.hpp"

namespace gpmpc::test {

/// x+ = A x + B u written generically, as users write f.
inline NominalDynamics linear_dynamics(const MatrixXd& a, const MatrixXd& b) {
  return NominalDynamics(a.rows(), b.cols(), [a, b](const auto& x, const auto& u, auto& xn) {
    using S = typename std::decay_t<decltype(x)>::Scalar;
    for (Index r = 0; r < a.rows(); ++r) {
      S v(0);
      for (Index c = 0; c < a.cols(); ++c) v += a(r, c) * x[c];
      for (Index c = 0; c < b.cols(); ++c) v += b(r, c) * u[c];
      xn[r] = v;
    }
  });
}

/// Van der Pol (explicit Euler, Ts = 0.05) with a random 2-output GP on (x2, u), feedback K,
/// GP noise included; state polytope and input box with chance levels.
struct VanDerPolSetup {
  std::shared_ptr<const GpModel> gp;
  GpSystem system;
  MpcProblem problem;

  VanDerPolSetup(std::uint64_t seed, Index horizon)
      : gp(make_gp(seed)), system(make_system(gp)), problem(system, horizon) {
    problem.set_weights(MatrixXd::Identity(2, 2) * 10.0, MatrixXd::Identity(1, 1) * 0.1);
    MatrixXd sx(2, 2);
    sx << 1, 0, 0.3, 1;
    problem.set_state_constraints({sx, VectorXd::Constant(2, 2.0)}, 0.9);
    problem.set_input_constraints(
        Polytope::box(VectorXd::Constant(1, -3), VectorXd::Constant(1, 3)), 0.95);
  }
  static std::shared_ptr<const GpModel> make_gp(std::uint64_t seed) {
    std::mt19937_64 rng(seed);
    return std::make_shared<const GpModel>(random_gp_model(rng, 2, {15, 8}));
  }
  static GpSystem make_system(const std::shared_ptr<const GpModel>& gp) {
    NominalDynamics vdp(2, 1, [](const auto& x, const auto& u, auto& xn) {
      const double ts = 0.05;
      xn[0] = x[0] + ts * x[1];
      xn[1] = x[1] + ts * ((1.0 - x[0] * x[0]) * x[1] - x[0] + u[0]);
    });
    MatrixXd s = MatrixXd::Zero(2, 3);  // the GP sees (x2, u)
    s(0, 1) = 1;
    s(1, 2) = 1;
    GpSystem sys(vdp, gp, (MatrixXd(2, 2) << 0.0, 0.02, 0.05, 0.03).finished(), s);
    sys.set_feedback_gain((MatrixXd(1, 2) << 0.4, 0.7).finished()).set_gp_noise(Noise::include);
    return sys;
  }
};

/// Batch (condensed) form of a linear system without GP: X = Φ x0 + Γ U, stacked over
/// i = 1..Np, so that tests can build the LQ solution independently of the propagation.
struct LinearBatch {
  MatrixXd phi, gamma;  // (Np·nx) × nx, (Np·nx) × (Np·nu)
  LinearBatch(const MatrixXd& a, const MatrixXd& b, Index np) {
    const Index nx = a.rows(), nu = b.cols();
    phi.setZero(np * nx, nx);
    gamma.setZero(np * nx, np * nu);
    MatrixXd power = MatrixXd::Identity(nx, nx);
    for (Index i = 0; i < np; ++i) {
      power = a * power;  // A^(i+1)
      phi.middleRows(i * nx, nx) = power;
      for (Index j = 0; j <= i; ++j) {
        MatrixXd aij = MatrixXd::Identity(nx, nx);
        for (Index p = 0; p < i - j; ++p) aij = a * aij;
        gamma.block(i * nx, j * nu, nx, nu) = aij * b;
      }
    }
  }
};

/// A double integrator-like linear system without GP, its tracking problem over Np = 15, and
/// the condensed QP of its cost built independently of the propagation (the LQ solution).
struct LinearCase {
  MatrixXd a{(MatrixXd(2, 2) << 1.0, 0.1, 0.0, 1.0).finished()};
  MatrixXd b{(MatrixXd(2, 1) << 0.005, 0.1).finished()};
  Index np = 15;
  GpSystem system{linear_dynamics(a, b)};
  MpcProblem problem{system, np};
  MatrixXd q{(MatrixXd(2, 2) << 10.0, 0.0, 0.0, 1.0).finished()};
  MatrixXd r{MatrixXd::Constant(1, 1, 0.1)};
  VectorXd x0{(VectorXd(2) << 1.0, -0.5).finished()};
  MatrixXd reference{MatrixXd::Zero(2, 15)};

  LinearCase() {
    problem.set_weights(q, r);
    for (Index i = 0; i < np; ++i) reference(0, i) = 0.5 * std::sin(0.3 * double(i));
  }
  /// The input box |u| ≤ 0.6 (pu = 0.95) and the state box |x| ≤ 0.1 (px = 0.9), which
  /// x0 = (1, −0.5) lies 0.9 outside and one step cannot reach: hard, its tightened QP is
  /// infeasible; soft with `penalty` (4 rows), the plan must violate it.
  void constrain_to_an_unreachable_state_box(std::optional<SoftPenalty> penalty = {}) {
    problem.set_input_constraints(
        Polytope::box(VectorXd::Constant(1, -0.6), VectorXd::Constant(1, 0.6)), 0.95);
    Polytope box = Polytope::box(VectorXd::Constant(2, -0.1), VectorXd::Constant(2, 0.1));
    if (penalty)
      problem.set_state_constraints(std::move(box), 0.9, *penalty);
    else
      problem.set_state_constraints(std::move(box), 0.9);
  }
  /// The cost (20) as ½UᵀHU − linᵀU + const, from the batch form.
  void condensed(MatrixXd& h, VectorXd& lin) const {
    const LinearBatch batch(a, b, np);
    MatrixXd qbar = MatrixXd::Zero(2 * np, 2 * np), rbar = MatrixXd::Zero(np, np);
    for (Index i = 0; i < np; ++i) {
      qbar.block(2 * i, 2 * i, 2, 2) = q;
      rbar.block(i, i, 1, 1) = r;
    }
    const VectorXd ref = Eigen::Map<const VectorXd>(reference.data(), 2 * np);
    h = 2 * (batch.gamma.transpose() * qbar * batch.gamma + rbar);
    lin = 2 * batch.gamma.transpose() * qbar * (ref - batch.phi * x0);
  }
  /// The unconstrained LTI-MPC solution U* = H⁻¹ lin.
  VectorXd lq_solution() const {
    MatrixXd h;
    VectorXd lin;
    condensed(h, lin);
    return h.llt().solve(lin);
  }
};

}  // namespace gpmpc::test
