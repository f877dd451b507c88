/// \file
/// The sparse solver's view of a stage-structured QP (qp/stage_qp.hpp): the list of all its
/// inequality constraints in the active-set indexing shared with the dense solver
/// (qp/stage_solver.hpp), and their evaluation on stage trajectories (X, U) without condensing.
///
/// Constraint k ∈ [0, Np·nu) is the bound on u_i[c] with k = i·nu + c; k ∈ [Np·nu, Np·nu + m) is
/// general row k − Np·nu in the condensed order of qp/condensing.hpp: for each stage i (the
/// terminal stage last) its polytopic rows, then (i ≥ 1) one row per state component with a
/// finite x_lower or x_upper. Bounds are in stage terms (x_upper, not x_upper − x̄).
#pragma once

#include <cstdint>
#include <vector>

#include "gpmpc/qp/common.hpp"
#include "gpmpc/qp/stage_qp.hpp"

namespace gpmpc::qp::sparse {

/// What a constraint of the stage QP constrains.
enum class Kind : std::int8_t {
  input_bound,  ///< u_stage[index]
  polytope,     ///< row `index` of D x_stage + E u_stage (terminal: D_N x_N)
  state_bound,  ///< x_stage[index]
};

/// One inequality constraint lower ≤ aᵀz ≤ upper of the stage QP, a acting on stage `stage`.
struct Constraint {
  Kind kind = Kind::input_bound;  ///< What it constrains.
  Index stage = 0;                ///< 0 … Np (Np: terminal)
  Index index = 0;                ///< input component, polytopic row or state component
};

/// Constraint table of one problem structure (Np, nx, nu, nc_i, finite state bounds).
class ConstraintMap {
 public:
  /// Builds the table for the structure of `qp` (assumed validated). Allocates.
  void setup(const StageQp& qp);

  /// Whether `qp` has the structure of setup(): nx, nu, horizon, the number of polytopic rows
  /// of every stage, and no state bound that became finite (it would have no constraint; an
  /// infinite one just never becomes active). Neither allocates nor throws.
  bool has_structure_of_setup(const StageQp& qp) const;

  /// Number of input bounds Np·nu (the `bounds` part of an ActiveSet).
  Index bounds() const { return N_ * nu_; }
  /// Number of general rows m (the `rows` part of an ActiveSet).
  Index rows() const { return size() - bounds(); }
  /// Number of constraints Np·nu + m.
  Index size() const { return static_cast<Index>(list_.size()); }
  /// Constraint k < size().
  const Constraint& operator[](Index k) const { return list_[static_cast<std::size_t>(k)]; }

  /// lower/upper (size size()) of every constraint of `qp`. Does not allocate.
  void read_bounds(const StageQp& qp, VectorXd& lower, VectorXd& upper) const;

  /// aₖᵀz at the trajectory X (nx × (Np+1), column 0 = x₀), U (nu × Np). Defined here, so
  /// that it inlines: the dual iteration evaluates every constraint with it.
  double value(const StageQp& qp, Index k, const MatrixXd& X, const MatrixXd& U) const {
    const Constraint& c = (*this)[k];
    switch (c.kind) {
      case Kind::input_bound:
        return U(c.index, c.stage);
      case Kind::state_bound:
        return X(c.index, c.stage);
      case Kind::polytope:
        if (c.stage == N_) return qp.terminal.D.row(c.index).dot(X.col(N_));
        return stage(qp, c.stage).D.row(c.index).dot(X.col(c.stage)) +
               stage(qp, c.stage).E.row(c.index).dot(U.col(c.stage));
    }
    return 0.0;
  }

  /// Adds y·aₖ to the cost gradient (GX nx × (Np+1), GU nu × Np) at stage aₖ acts on. Defined
  /// here, so that it inlines: the dual iteration calls it for every active constraint.
  void add_gradient(const StageQp& qp, Index k, double y, MatrixXd& GX, MatrixXd& GU) const {
    const Constraint& c = (*this)[k];
    switch (c.kind) {
      case Kind::input_bound:
        GU(c.index, c.stage) += y;
        break;
      case Kind::state_bound:
        GX(c.index, c.stage) += y;
        break;
      case Kind::polytope:
        if (c.stage == N_) {
          GX.col(N_) += y * qp.terminal.D.row(c.index).transpose();
        } else {
          GX.col(c.stage) += y * stage(qp, c.stage).D.row(c.index).transpose();
          GU.col(c.stage) += y * stage(qp, c.stage).E.row(c.index).transpose();
        }
        break;
    }
  }

  /// Writes y·aₖ restricted to its stage: gx (nx) the state part, gu (nu) the input part (zero
  /// at the terminal stage). Defined here, as value().
  void stage_gradient(const StageQp& qp, Index k, double y, VectorXd& gx, VectorXd& gu) const {
    const Constraint& c = (*this)[k];
    gx.setZero();
    gu.setZero();
    switch (c.kind) {
      case Kind::input_bound:
        gu[c.index] = y;
        break;
      case Kind::state_bound:
        gx[c.index] = y;
        break;
      case Kind::polytope:
        if (c.stage == N_) {
          gx = y * qp.terminal.D.row(c.index).transpose();
        } else {
          gx = y * stage(qp, c.stage).D.row(c.index).transpose();
          gu = y * stage(qp, c.stage).E.row(c.index).transpose();
        }
        break;
    }
  }

 private:
  static const Stage& stage(const StageQp& qp, Index i) {
    return qp.stages[static_cast<std::size_t>(i)];
  }
  const VectorXd& x_lower(const StageQp& qp, Index i) const {
    return i == N_ ? qp.terminal.x_lower : stage(qp, i).x_lower;
  }
  const VectorXd& x_upper(const StageQp& qp, Index i) const {
    return i == N_ ? qp.terminal.x_upper : stage(qp, i).x_upper;
  }

  Index nx_ = 0, nu_ = 0, N_ = 0;
  std::vector<Index> nc_;
  std::vector<Constraint> list_;
};

}  // namespace gpmpc::qp::sparse
