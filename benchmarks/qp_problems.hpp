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

/// qarm_variants() with the QArm's soft joint limits (test::add_soft_joint_limits(), |q_j| ≤
/// 0.5 rad): Np·8 slacks, most of them 0 at the optimum.
inline std::vector<qp::StageQp> qarm_soft_variants(Index N, int count) {
  std::vector<qp::StageQp> out = qarm_variants(N, count);
  for (qp::StageQp& p : out) test::add_soft_joint_limits(p);
  return out;
}

/// Variants of the Van der Pol problem of test::vanderpol_stage_qp (nx = 2, nu = 1): A(p)
/// differs between all of them, as when the scheduling moves every LPV iteration.
inline std::vector<qp::StageQp> vanderpol_variants(Index N, int count) {
  std::mt19937_64 rng(7);
  std::normal_distribution<double> n01(0.0, 1.0);
  std::vector<qp::StageQp> out;
  for (int v = 0; v < count; ++v) out.push_back(test::vanderpol_stage_qp(rng, n01, N));
  return out;
}

}  // namespace gpmpc::bench
