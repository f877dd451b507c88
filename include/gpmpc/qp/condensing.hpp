/// \file
/// Condensing of the stage-structured QP (qp/stage_qp.hpp) into a dense QP in the inputs
/// U = (u₀, …, u_{Np−1}) (qp/dense/model.hpp):
///   min ½UᵀHU + fᵀU + constant  s.t.  lower ≤ A U ≤ upper,  lb ≤ U ≤ ub.
///
/// With the free response x̄ (x̄₀ = x₀, x̄_{i+1} = Aᵢx̄ᵢ + cᵢ) and the input-to-state blocks
/// Γ_{k,j} = A_{k−1}⋯A_{j+1}B_j (k > j), the states are x_k = x̄_k + Σ_{j<k} Γ_{k,j}u_j. The
/// condensing splits along what the data depend on:
///  - update_matrices(): H and A from (A, B, Q, R, S, D, E), O(Np²·nx²·nu) by a backward
///    recursion per input column j: Y ← Qᵢ Γ_{i,j} + Aᵢᵀ Y, H_{ij} = Bᵢᵀ Y_{i+1} (+ Sᵢ Γ_{i,j},
///    + Rᵢ on the diagonal);
///  - update_vectors(): f, constant and all bounds from (x₀, c, q, r, bounds) by one forward
///    pass (x̄) and one backward costate pass λᵢ = Qᵢx̄ᵢ + qᵢ + Aᵢᵀλ_{i+1}, fᵢ = rᵢ + Sᵢx̄ᵢ +
///    Bᵢᵀλ_{i+1}: O(Np·nx²), no allocation. This is all an LPV-EM iteration with constant A, B
///    needs.
///
/// Condensed row order: for each stage i the nc_i polytopic rows, then one row per state
/// component of stage i (i ≥ 1) with a finite x_lower or x_upper; then the terminal polytopic
/// rows and the finite terminal state-bound components; then the input-rate rows of setup()'s
/// RateLimits (qp/rate_limits.hpp, for_each_rate_entry()), rows on U alone. Which state bounds
/// are finite and which input components are rate-limited is part of the structure fixed by
/// setup().
#pragma once

#include <vector>

#include "gpmpc/qp/dense/model.hpp"
#include "gpmpc/qp/rate_limits.hpp"
#include "gpmpc/qp/stage_qp.hpp"

namespace gpmpc::qp {

/// Condensing workspace for one problem structure (Np, nx, nu, nc_i, finite state bounds).
class Condenser {
 public:
  /// Validates `qp` and `rates`, sizes the workspace and `out`, and condenses everything.
  /// \throws std::invalid_argument from StageQp::validate() or validate(rates, nu).
  void setup(const StageQp& qp, dense::Qp& out, const RateLimits& rates = {});

  /// Re-condenses everything (H, A, then the vectors) for data with the structure of setup();
  /// use it when A, B, Q, R, S, D or E changed. Neither allocates nor throws after setup.
  /// \returns false (and `out` is not touched, or its vectors only partly) if the structure
  ///          differs from setup(), see update_vectors().
  /// \throws std::logic_error before setup().
  bool update_matrices(const StageQp& qp, dense::Qp& out);

  /// Re-condenses the parts that depend on (x₀, c, q, r and all bounds) only: f, constant,
  /// lower, upper, lb, ub. A, B, Q, R, S, D, E must be those of the last update_matrices().
  /// O(Np·nx²); neither allocates nor throws after setup.
  /// \returns false if the structure (sizes, stage rows, finite state bounds) differs from
  ///          setup(); `out` may then be partly updated and must not be solved.
  /// \throws std::logic_error before setup().
  bool update_vectors(const StageQp& qp, dense::Qp& out);

  /// New values of setup()'s rate limits (the same rows: same_rate_rows()), which the next
  /// update_vectors() writes. Does not allocate.
  /// \returns false, keeping the limits, for limits with other rows or invalid values.
  bool set_rate_values(const RateLimits& rates);
  /// First condensed row of the rate rows (they run to rows()).
  Index rate_row() const { return rate_row_; }

  /// Number of condensed general rows m.
  Index rows() const { return m_; }
  /// Free response x̄ (nx × (Np+1)) of the last update_vectors(): the states at U = 0.
  const MatrixXd& free_response() const { return Xbar_; }
  /// Γ_{k,j} (nx×nu, k > j), the effect of u_j on x_k.
  Eigen::Block<const MatrixXd> gamma(Index k, Index j) const {
    return Gamma_.block((k - 1) * nx_, j * nu_, nx_, nu_);
  }
  /// Number of condensed state-bound rows; the t-th constrains component
  /// state_bound_component(t) of x at stage state_bound_stage(t), in row state_bound_row(t).
  std::size_t state_bound_count() const { return xrow_stage_.size(); }
  Index state_bound_row(std::size_t t) const { return xrow_row_[t]; }         ///< Its row.
  Index state_bound_stage(std::size_t t) const { return xrow_stage_[t]; }     ///< Its stage.
  Index state_bound_component(std::size_t t) const { return xrow_comp_[t]; }  ///< Its index in x.
  /// First condensed row of the polytopic rows of stage i (i = Np: terminal).
  Index polytope_row(Index i) const { return row_offset_[static_cast<std::size_t>(i)]; }

 private:
  static const Stage& stage(const StageQp& qp, Index i) {
    return qp.stages[static_cast<std::size_t>(i)];
  }
  // nx, nu, horizon and the number of polytopic rows of every stage as at setup() (the finite
  // state bounds are checked by update_vectors()).
  bool has_structure_of_setup(const StageQp& qp) const;

  Index nx_ = 0, nu_ = 0, N_ = 0, m_ = 0;
  Index rate_row_ = 0;  ///< first rate row
  RateLimits rates_;
  bool is_set_up_ = false;
  std::vector<Index> nc_, row_offset_;
  std::vector<Index> xrow_stage_, xrow_comp_, xrow_row_;
  MatrixXd Gamma_;  ///< (Np·nx)×(Np·nu), block lower triangular Γ.
  MatrixXd Y_, Ytmp_, Hij_, Xbar_;
  VectorXd lam_, lam_new_, tmp_x_, tmp_c_;
};

}  // namespace gpmpc::qp
