/// \file
/// The MPC-sized stage QPs the QP benchmarks run on (qp_benchmark.cpp, dense only, and
/// qp_sparse_benchmark.cpp, dense vs sparse), so both measure the same problems.
#pragma once

#include <cmath>
#include <random>
#include <vector>

#include "gpmpc/qp/stage_qp.hpp"
#include "support/random_qp.hpp"

namespace gpmpc::bench {

/// Variants of a QArm problem (nx = 8, nu = 4) as LPV-EM produces them between iterations:
/// same A, B, Q, R; perturbed affine terms c_i (the frozen GP mean) and input bounds [−10, 10]
/// tightened by a random 0–0.3 per stage.
inline std::vector<qp::StageQp> qarm_variants(Index N, int count) {
  std::mt19937_64 rng(2024);
  const qp::StageQp base = test::qarm_stage_qp(rng, N);
  std::normal_distribution<double> n01(0.0, 1.0);
  std::vector<qp::StageQp> out(static_cast<std::size_t>(count), base);
  for (qp::StageQp& p : out) {
    for (qp::Stage& s : p.stages) {
      for (Index k = 0; k < p.nx; ++k) s.c[k] = 2e-2 * n01(rng);
      const double tighten = 0.3 * std::abs(n01(rng));
      s.u_lower.setConstant(-10.0 + tighten);
      s.u_upper.setConstant(10.0 - tighten);
    }
  }
  return out;
}

/// Variants of a Van der Pol problem (nx = 2, nu = 1, Ts = 0.02, |u| ≤ 3) whose A(p) changes
/// every iteration: each stage's A is the Euler-discretised Jacobian of ẋ1 = x2,
/// ẋ2 = (1 − x1²)x2 − x1 + u at a random scheduling point near x1 = 2.
inline std::vector<qp::StageQp> vanderpol_variants(Index N, int count) {
  std::mt19937_64 rng(7);
  const Index nx = 2, nu = 1;
  const double Ts = 0.02;
  std::normal_distribution<double> n01(0.0, 1.0);
  std::vector<qp::StageQp> out;
  for (int v = 0; v < count; ++v) {
    qp::StageQp p = qp::StageQp::sized(nx, nu, N);
    p.x0 << 2.0, 0.0;
    for (qp::Stage& s : p.stages) {
      const double x1 = 2.0 + 0.5 * n01(rng), x2 = 0.5 * n01(rng);
      s.A << 1.0, Ts, Ts * (-2.0 * x1 * x2 - 1.0), 1.0 + Ts * (1.0 - x1 * x1);
      s.B << 0.0, Ts;
      s.c << 0.0, Ts * 0.01 * n01(rng);
      s.Q = MatrixXd::Identity(nx, nx);
      s.R = 0.1 * MatrixXd::Identity(nu, nu);
      s.u_lower.setConstant(-3.0);
      s.u_upper.setConstant(3.0);
    }
    p.terminal.Q = 10.0 * MatrixXd::Identity(nx, nx);
    out.push_back(p);
  }
  return out;
}

}  // namespace gpmpc::bench
