/// \file
/// The multiple-shooting form of a stage-structured QP (qp/stage_qp.hpp) as a general sparse QP
/// (qp/cholmod/model.hpp): states and inputs are the variables, the dynamics are equality rows,
/// and rows may couple any stages, such as input-rate limits |u_{i+1} − u_i| ≤ δ, which the
/// condensing and Riccati solvers do not take.
///
/// Variables, stage-major: z = (u₀, x₁, u₁, x₂, …, u_{Np−1}, x_N) (x₀ is given, not a
/// variable). Rows, in this order: for each stage i the nx dynamics rows
/// x_{i+1} − Aᵢxᵢ − Bᵢuᵢ = cᵢ (at i = 0 the right-hand side is c₀ + A₀x₀) and its polytopic rows
/// (at i = 0 with D₀x₀ moved into the bounds); the terminal polytope; then the rate rows
/// (qp/rate_limits.hpp), for each limited component its first-move row (with u_previous; ±∞
/// bounds when the first move is free, which the dual active set never activates) and its
/// Np − 1 rows on consecutive stages.
/// Input and state bounds are the bounds of the variables. The cost keeps its stage terms; the
/// terms in x₀ alone go into the constant, so the objective is the stage-wise cost of
/// StageSolution::objective.
///
/// The dual active-set solver needs H ≻ 0: every stage block [Qᵢ Sᵢᵀ; Sᵢ Rᵢ] (i ≥ 1), R₀ and
/// Q_N positive definite. That is stronger than the condensed Hessian being positive definite
/// (Q ⪰ 0 suffices there): with a singular Qᵢ the solver reports not_convex.
#pragma once

#include "gpmpc/qp/cholmod/model.hpp"
#include "gpmpc/qp/common.hpp"
#include "gpmpc/qp/rate_limits.hpp"
#include "gpmpc/qp/stage_qp.hpp"

namespace gpmpc::qp {

/// Where the variables and rows of a stage QP (nx, nu, Np) sit in its multiple-shooting form.
struct MultipleShootingLayout {
  Index nx = 0;       ///< States per stage.
  Index nu = 0;       ///< Inputs per stage.
  Index horizon = 0;  ///< Np

  /// Offset of u_i in z, i < Np.
  Index input(Index i) const { return i * (nx + nu); }
  /// Offset of x_i in z, 1 ≤ i ≤ Np.
  Index state(Index i) const { return (i - 1) * (nx + nu) + nu; }
  /// Number of variables Np·(nx + nu).
  Index variables() const { return horizon * (nx + nu); }
};

/// The layout of qp's multiple-shooting form.
inline MultipleShootingLayout multiple_shooting_layout(const StageQp& qp) {
  return {qp.nx, qp.nu, qp.horizon()};
}

/// Number of rows of qp's multiple-shooting form with the rate rows of `rates`.
Index multiple_shooting_rows(const StageQp& qp, const RateLimits& rates);

/// Writes the vector data of qp's multiple-shooting form (f, constant, the row and variable
/// bounds) into `out`, which has its sizes (from multiple_shooting_qp()). Does not allocate or
/// throw; qp and rates must have the structure `out` was built for.
void multiple_shooting_vectors(const StageQp& qp, const RateLimits& rates, cholmod::Qp& out);

/// The multiple-shooting form of `qp` with the rate rows of `rates` (see the file comment).
/// Allocates. \throws std::invalid_argument if qp is invalid (StageQp::validate()), has soft
/// rows (lift them first: qp/soft_lifting.hpp), or `rates` is malformed (validate()).
cholmod::Qp multiple_shooting_qp(const StageQp& qp, const RateLimits& rates = {});

/// The stage trajectories of a multiple-shooting solution z: X (nx × (Np+1), column 0 = x₀),
/// U (nu × Np). Does not allocate if X and U have those sizes.
void multiple_shooting_trajectories(const StageQp& qp, const VectorXd& z, MatrixXd& X, MatrixXd& U);

}  // namespace gpmpc::qp
