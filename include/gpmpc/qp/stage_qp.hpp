/// \file
/// The stage-structured (banded) MPC QP, eq. (27) of the method with the states kept as
/// variables:
///   min  Σ_{i<Np} ½xᵢᵀQᵢxᵢ + qᵢᵀxᵢ + ½uᵢᵀRᵢuᵢ + rᵢᵀuᵢ + uᵢᵀSᵢxᵢ  +  ½x_NᵀQ_N x_N + q_Nᵀx_N
///   s.t. x_{i+1} = Aᵢxᵢ + Bᵢuᵢ + cᵢ,  x₀ given,
///        lowerᵢ ≤ Dᵢxᵢ + Eᵢuᵢ ≤ upperᵢ,  u_lowerᵢ ≤ uᵢ ≤ u_upperᵢ,  x_lowerᵢ ≤ xᵢ ≤ x_upperᵢ,
///        terminal: lower_N ≤ D_N x_N ≤ upper_N,  x_lower_N ≤ x_N ≤ x_upper_N.
/// Soft rows: a polytopic row j with soft weights (ρ1_j, ρ2_j) ≠ 0 may be violated by a slack
/// σ_j ≥ 0, lower_j − σ_j ≤ D_j x + E_j u ≤ upper_j + σ_j, which adds ρ1_j σ_j + ½ρ2_j σ_j² to
/// the cost (an exact penalty, docs/qp.md). Soft rows constrain states only (E_j = 0; input
/// constraints are physical and stay hard), at stages 1..Np, and need ρ2_j > 0. The solvers
/// take them through qp/soft_lifting.hpp.
/// Stored per stage as small matrices; nothing horizon-sized.
#pragma once

#include <vector>

#include "gpmpc/qp/common.hpp"

namespace gpmpc::qp {

/// Data of stage i (nx states, nu inputs, nc_i polytopic rows; nc_i may differ per stage).
struct Stage {
  MatrixXd A;        ///< nx×nx, dynamics x_{i+1} = A xᵢ + B uᵢ + c.
  MatrixXd B;        ///< nx×nu.
  VectorXd c;        ///< nx, affine term (the LPV c(p(i)) of eq. (23)).
  MatrixXd Q;        ///< nx×nx, symmetric PSD state weight (Q₀ only adds a constant).
  MatrixXd R;        ///< nu×nu, symmetric PD input weight.
  MatrixXd S;        ///< nu×nx cross weight (cost term uᵀS x), or 0×0 for none.
  VectorXd q;        ///< nx, linear state cost.
  VectorXd r;        ///< nu, linear input cost.
  MatrixXd D;        ///< nc×nx, polytopic rows on the state.
  MatrixXd E;        ///< nc×nu, polytopic rows on the input.
  VectorXd lower;    ///< nc, lower ≤ D x + E u (−∞ allowed).
  VectorXd upper;    ///< nc, D x + E u ≤ upper (+∞ allowed).
  VectorXd u_lower;  ///< nu, input box (±∞ allowed).
  VectorXd u_upper;  ///< nu.
  VectorXd x_lower;  ///< nx, state box; must be all −∞ at stage 0 (x₀ is given).
  VectorXd x_upper;  ///< nx; must be all +∞ at stage 0.
  /// nc or empty (no soft rows): ρ1 of each polytopic row, ≥ 0; a row with ρ1 = ρ2 = 0 is hard.
  VectorXd soft_linear;
  /// nc or empty: ρ2 of each polytopic row, ≥ 0 and > 0 on soft rows.
  VectorXd soft_quadratic;
};

/// Terminal data on x_N.
struct TerminalStage {
  MatrixXd Q;               ///< nx×nx, symmetric PSD terminal weight.
  VectorXd q;               ///< nx.
  MatrixXd D;               ///< nc_N×nx terminal polytope.
  VectorXd lower;           ///< nc_N.
  VectorXd upper;           ///< nc_N.
  VectorXd x_lower;         ///< nx terminal box.
  VectorXd x_upper;         ///< nx.
  VectorXd soft_linear;     ///< nc_N or empty, as Stage::soft_linear.
  VectorXd soft_quadratic;  ///< nc_N or empty, as Stage::soft_quadratic.
};

/// Whether row j of a stage with soft weights (linear, quadratic) (each nc or empty) is soft.
inline bool is_soft_row(const VectorXd& linear, const VectorXd& quadratic, Index j) {
  return linear.size() > 0 && (linear[j] != 0 || quadratic[j] != 0);
}

/// Stage-structured QP with horizon Np = stages.size().
///
/// Infeasibility: lower > upper in any field is not a setup error; it makes the condensed
/// problem infeasible and the solver returns Status::infeasible.
struct StageQp {
  Index nx = 0;               ///< state dimension.
  Index nu = 0;               ///< input dimension.
  VectorXd x0;                ///< nx, the given initial state.
  std::vector<Stage> stages;  ///< Np stages.
  TerminalStage terminal;     ///< The cost and constraints on x_N.

  Index horizon() const { return static_cast<Index>(stages.size()); }  ///< Np

  /// Copies the vector data of `other` — x₀, c, q, r and every bound — into this problem,
  /// which must have its sizes: what an update(qp, Change::vectors) takes. Does not allocate.
  void copy_vectors_from(const StageQp& other);

  /// A problem of the given sizes with A = I, every other matrix and vector zero except
  /// R = I, no polytopic rows (nc = 0) and infinite bounds: fill in what you need.
  static StageQp sized(Index nx, Index nu, Index horizon);

  /// Whether the sizes and values are valid (what validate() checks). Neither allocates nor
  /// throws: for the real-time updates of the solvers.
  bool is_valid() const;

  /// Checks sizes and values as is_valid() does; the message names the stage and the field,
  /// e.g. "stage QP: stage 3: B is 8×3, expected 8×4".
  /// \throws std::invalid_argument
  void validate() const;

  /// Whether any stage or the terminal has a soft row.
  bool has_soft_rows() const;
};

/// Simulates the dynamics of `qp` with inputs U = (u₀, …, u_{Np−1}) stacked (size Np·nu):
/// X (nx × (Np+1)) gets x₀ … x_N. Does not allocate if X already has that size.
void simulate(const StageQp& qp, const Eigen::Ref<const VectorXd>& U, MatrixXd& X);

/// Stage-wise cost of `qp` at inputs U (Np·nu) and the states X they produce (simulate()).
double stage_cost(const StageQp& qp, const Eigen::Ref<const VectorXd>& U, const MatrixXd& X);

}  // namespace gpmpc::qp
