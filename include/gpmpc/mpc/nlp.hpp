/// \file
/// The NMPC problem (22) as a nonlinear program in the mean inputs, with exact first
/// derivatives through the same templated propagation the fast path runs.
#pragma once

#include <type_traits>
#include <variant>
#include <vector>

#include "gpmpc/autodiff.hpp"
#include "gpmpc/mpc/problem.hpp"

namespace gpmpc {

/// The one-stage AD propagator of GpMpcNlp and its scratch, for one AD scalar type.
template <typename AD>
struct StageDifferentiator {
  explicit StageDifferentiator(const GpSystem& system)
      : propagator(system, 1),
        stage(propagator.make_stage()),
        mean(system.state_dim()),
        input(system.input_dim()),
        mean_next(system.state_dim()),
        cov(system.state_dim(), system.state_dim()),
        cov_next(system.state_dim(), system.state_dim()) {}
  PropagatorTpl<AD> propagator;
  StageLinearizationTpl<AD> stage;
  VectorX<AD> mean, input, mean_next;
  MatrixX<AD> cov, cov_next;
};

/// NMPC (22) by single shooting: variables U = (μu(0), …, μu(Np−1)) ∈ R^{Np·nu}; cost (20);
/// constraints g(U) ≤ g_upper with one row per polytope row and stage:
///   state rows, stage i = 1..Np:    Sᵀ_j μx(i) + φx sqrt(Sᵀ_j Σx(i) S_j)       ≤ s_j,
///   input rows, stage i = 0..Np−1:  Sᵀ_j μu(i) + φu sqrt(Sᵀ_j K Σx(i) Kᵀ S_j)  ≤ s_j  (21).
///
/// Derivatives: every stage map (μx, Σx, μu) → (μx+, Σx+) of (12) is differentiated by
/// forward-mode AD through the same PropagatorTpl, in two column blocks: the mean block
/// (μx, μu), nx + nu ≤ kMaxJetVariables variables, in Jet, and the covariance block vech Σx,
/// nx(nx+1)/2 variables, in the smallest AD scalar that holds them: Jet, WideJet
/// (≤ kMaxWideJetVariables; both store derivatives inline and do not allocate per operation)
/// or the allocating AutoDiff. Forward mode costs the seeded directions times the operations
/// that depend on them, and the GP at μw̃ (its mean, gradient and variance, O(N²) per output)
/// depends on the mean block only: seeded separately, the covariance block passes it as
/// constants. (One pass over all nx + nx(nx+1)/2 + nu variables, 48 for the QArm, carried 48
/// derivatives through every N × N operation.) For mean equivalence and Taylor the stage is
/// linear in Σx at fixed (μx, μu) — μx+ does not depend on Σx, and
/// Σx+ = M Σx Mᵀ + Bd diag(σ²) Bdᵀ + Σv with M = (Af + Bd Gᵀ S) T, T = [I; −K], G = Jᵀ (0 for
/// mean equivalence) — so the covariance block is taken in closed form from the propagated
/// trajectory, without AD. The stage Jacobians are chained by forward
/// sensitivities along the horizon. Σx enters as its lower triangle, column by column
/// ("vech"), each entry standing for itself and its mirror image.
/// How GpMpcNlp differentiates a stage with respect to vech Σx (see the class comment).
enum class CovarianceDerivatives {
  closed_form,  ///< Mean equivalence, Taylor: the stage is linear in Σx.
  jet,          ///< Exact moments, nx(nx+1)/2 ≤ kMaxJetVariables.
  wide_jet,     ///< Exact moments, nx(nx+1)/2 ≤ kMaxWideJetVariables.
  autodiff,     ///< Exact moments, larger: the allocating AutoDiff.
};

class GpMpcNlp {
 public:
  /// \param problem kept by reference (must outlive the NLP).
  GpMpcNlp(const MpcProblem& problem, MomentMethod method)
      : problem_(&problem),
        method_(method),
        propagator_(problem.system(), problem.horizon()),
        mean_block_(problem.system()) {
    const GpSystem& sys = problem.system();
    nx_ = sys.state_dim();
    nu_ = sys.input_dim();
    np_ = problem.horizon();
    nsig_ = nx_ * (nx_ + 1) / 2;
    ns_ = nx_ + nsig_;
    if (method != MomentMethod::exact) {
      // closed form: cov_block_ stays empty
      const Index nw = nx_ + nu_;
      transform_.setZero(nw, nx_);
      transform_.topRows(nx_).setIdentity();
      transform_.bottomRows(nu_) = -sys.feedback_gain();
      covariance_map_.setZero(nx_, nx_);
      map_w_.setZero(nx_, nw);
    } else if (nsig_ <= kMaxJetVariables) {
      cov_block_.emplace<StageDifferentiator<Jet>>(sys);
    } else if (nsig_ <= kMaxWideJetVariables) {
      cov_block_.emplace<StageDifferentiator<WideJet>>(sys);
    } else {
      cov_block_.emplace<StageDifferentiator<AutoDiff>>(sys);
    }
    trajectory_ = propagator_.make_trajectory();
    inputs_.setZero(nu_, np_);
    x0_.setZero(nx_);
    reference_.setZero(sys.output_dim(), np_);
    state_rows_ = problem.state_constraints() ? problem.state_constraints()->rows() : 0;
    input_rows_ = problem.input_constraints() ? problem.input_constraints()->rows() : 0;
    sensitivity_.assign(std::size_t(np_ + 1), MatrixXd::Zero(ns_, num_variables()));
    stage_jacobian_.setZero(ns_, ns_ + nu_);
  }

  Index num_variables() const { return np_ * nu_; }
  /// The variables of one stage map, nx + nx(nx+1)/2 + nu.
  Index stage_variables() const { return ns_ + nu_; }
  /// How the stage derivatives with respect to vech Σx are computed (see the class comment).
  CovarianceDerivatives covariance_derivatives() const {
    return std::visit(
        [](const auto& d) {
          using D = std::decay_t<decltype(d)>;
          if constexpr (std::is_same_v<D, StageDifferentiator<Jet>>)
            return CovarianceDerivatives::jet;
          else if constexpr (std::is_same_v<D, StageDifferentiator<WideJet>>)
            return CovarianceDerivatives::wide_jet;
          else if constexpr (std::is_same_v<D, StageDifferentiator<AutoDiff>>)
            return CovarianceDerivatives::autodiff;
          else return CovarianceDerivatives::closed_form;
        },
        cov_block_);
  }
  Index num_constraints() const { return np_ * (state_rows_ + input_rows_); }
  MomentMethod method() const { return method_; }
  const MpcProblem& problem() const { return *problem_; }

  /// The measured state x(k) and the reference r(k+1..k+Np) (ny × Np).
  /// \throws std::invalid_argument on wrong sizes or non-finite entries.
  void set_data(const Eigen::Ref<const VectorXd>& x0, const Eigen::Ref<const MatrixXd>& reference) {
    if (x0.size() != nx_) throw std::invalid_argument("NMPC: the state must have " +
                                                      std::to_string(nx_) + " entries");
    if (!x0.allFinite()) throw std::invalid_argument("NMPC: the state contains NaN or Inf");
    problem_->validate_reference(reference);
    x0_ = x0;
    reference_ = reference;
  }

  /// Upper bounds s_j of g, in the row order of evaluate() (+∞ rows allowed).
  VectorXd constraint_upper_bounds() const {
    VectorXd upper(num_constraints());
    Index row = 0;
    for (Index i = 0; i < np_; ++i) {
      if (state_rows_) upper.segment(row, state_rows_) = problem_->state_constraints()->polytope().bounds;
      row += state_rows_;
      if (input_rows_) upper.segment(row, input_rows_) = problem_->input_constraints()->polytope().bounds;
      row += input_rows_;
    }
    return upper;
  }

  /// Row order of g: for i = 0..Np−1, the state rows of stage i+1, then the input rows of
  /// stage i. Returns the propagation status; only on success are the outputs written.
  /// \param u          U, size Np·nu (block i = μu(i)).
  /// \param cost       (20).
  /// \param gradient   ∂cost/∂U (optional, size Np·nu).
  /// \param g          constraint values (optional, size num_constraints()).
  /// \param jacobian   ∂g/∂U (optional, num_constraints() × Np·nu, dense).
  PropagationStatus evaluate(const Eigen::Ref<const VectorXd>& u, double& cost,
                             VectorXd* gradient = nullptr, VectorXd* g = nullptr,
                             MatrixXd* jacobian = nullptr) {
    if (u.size() != num_variables())
      throw std::invalid_argument("NMPC: U must have " + std::to_string(num_variables()) +
                                  " entries");
    inputs_ = Eigen::Map<const MatrixXd>(u.data(), nu_, np_);
    const PropagationStatus status = propagator_.propagate(method_, x0_, inputs_, trajectory_);
    if (status != PropagationStatus::success) return status;
    cost = problem_->cost(trajectory_, reference_);
    const bool derivatives = gradient || jacobian;
    if (derivatives) {
      const PropagationStatus s = sensitivities();
      if (s != PropagationStatus::success) return s;
    }
    if (gradient) cost_gradient(*gradient);
    if (g || jacobian) constraints(g, jacobian);
    return PropagationStatus::success;
  }

  /// The propagated trajectory of the last evaluate().
  const Trajectory& trajectory() const { return trajectory_; }

  /// The Gauss–Newton Hessian of the cost (20) at the point of the last evaluate() that
  /// computed derivatives: H = 2 Σ_{i=1..Np} P_iᵀ CᵀQC P_i + 2 blkdiag(R, …, R), with
  /// P_i = ∂μx(i)/∂U. It keeps the curvature of the tracking and input terms and drops the
  /// second derivatives of the model and of the trace terms, so it is positive definite
  /// (R ≻ 0) and exact when the mean dynamics are linear in U. `h` is resized to Np·nu square.
  void gauss_newton_hessian(MatrixXd& h) const {
    const MatrixXd& c = problem_->system().output_matrix();
    const MatrixXd w = 2.0 * c.transpose() * problem_->state_weight() * c;  // nx × nx
    h.setZero(num_variables(), num_variables());
    MatrixXd wp(nx_, num_variables());
    for (Index i = 1; i <= np_; ++i) {
      const auto p = sensitivity_[std::size_t(i)].topRows(nx_);
      wp.noalias() = w * p;
      h.noalias() += p.transpose() * wp;
    }
    for (Index i = 0; i < np_; ++i)
      h.block(i * nu_, i * nu_, nu_, nu_) += 2.0 * problem_->input_weight();
  }

 private:
  Index vech_index(Index a, Index b) const {  // a ≥ b: column-major lower triangle
    return b * nx_ - b * (b - 1) / 2 + (a - b);
  }

  // Forward sensitivities P_i = ∂(μx(i), vech Σx(i))/∂U: P_0 = 0,
  // P_{i+1} = J_s(i) P_i + J_u(i) E_i, with J(i) the AD Jacobian of stage i.
  PropagationStatus sensitivities() {
    sensitivity_[0].setZero();
    for (Index i = 0; i < np_; ++i) {
      PropagationStatus s = stage_block(mean_block_, i, /*mean_block=*/true);
      if (s != PropagationStatus::success) return s;
      s = std::visit(
          [this, i](auto& d) {
            if constexpr (std::is_same_v<std::decay_t<decltype(d)>, std::monostate>)
              return linear_covariance_block(i);
            else return stage_block(d, i, /*mean_block=*/false);
          },
          cov_block_);
      if (s != PropagationStatus::success) return s;
      const auto si = std::size_t(i);
      // Stage i depends on μu(0..i−1) only: the columns of later inputs stay zero.
      MatrixXd& next = sensitivity_[si + 1];
      next.leftCols(i * nu_).noalias() =
          stage_jacobian_.leftCols(ns_) * sensitivity_[si].leftCols(i * nu_);
      next.middleCols(i * nu_, nu_) = stage_jacobian_.rightCols(nu_);
    }
    return PropagationStatus::success;
  }

  // The columns of stage i's Jacobian (columns: μx, vech Σx, μu) of one block: the block's
  // variables are seeded as AD variables, the others enter as constants (no derivatives).
  template <typename AD>
  PropagationStatus stage_block(StageDifferentiator<AD>& d, Index i, bool mean_block) {
    const auto si = std::size_t(i);
    const VectorXd& mx = trajectory_.state_mean[si];
    const MatrixXd& sx = trajectory_.state_cov[si];
    const Index nv = mean_block ? nx_ + nu_ : nsig_;  // derivative k: μx_k, μu_(k−nx) | vech_k
    for (Index k = 0; k < nx_; ++k) d.mean[k] = mean_block ? AD(mx[k], nv, k) : AD(mx[k]);
    for (Index b = 0; b < nx_; ++b)
      for (Index a = b; a < nx_; ++a)
        d.cov(a, b) = d.cov(b, a) =
            mean_block ? AD(sx(a, b)) : AD(sx(a, b), nv, vech_index(a, b));
    for (Index k = 0; k < nu_; ++k)
      d.input[k] = mean_block ? AD(inputs_(k, i), nv, nx_ + k) : AD(inputs_(k, i));
    const PropagationStatus s =
        d.propagator.step(method_, d.mean, d.cov, d.input, d.stage, d.mean_next, d.cov_next);
    if (s != PropagationStatus::success) return s;
    for (Index k = 0; k < nx_; ++k) block_gradient(d.mean_next[k], k, mean_block);
    for (Index b = 0; b < nx_; ++b)
      for (Index a = b; a < nx_; ++a)
        block_gradient(d.cov_next(a, b), nx_ + vech_index(a, b), mean_block);
    return PropagationStatus::success;
  }

  // The vech Σx columns of stage i's Jacobian for a stage linear in Σx (class comment):
  // ∂μx+/∂Σx = 0 and, with each vech entry (c, d) standing for Σcd and Σdc,
  // ∂Σ+ab/∂Σcd = Mac Mbd + Mad Mbc (c ≠ d), Mac Mbc (c = d).
  PropagationStatus linear_covariance_block(Index i) {
    const StageLinearization& st = trajectory_.stage[std::size_t(i)];
    const GpSystem& sys = problem_->system();
    map_w_ = st.jacobian;  // Af
    if (sys.has_gp() && method_ == MomentMethod::taylor)
      map_w_.noalias() += sys.gp_output_matrix() * (st.gp.cross_gain.transpose() *
                                                    sys.gp_input_selection());
    covariance_map_.noalias() = map_w_ * transform_;  // M
    const MatrixXd& m = covariance_map_;
    stage_jacobian_.topRows(nx_).middleCols(nx_, nsig_).setZero();
    for (Index b = 0; b < nx_; ++b)
      for (Index a = b; a < nx_; ++a) {
        auto row = stage_jacobian_.row(nx_ + vech_index(a, b)).segment(nx_, nsig_);
        for (Index d = 0; d < nx_; ++d)
          for (Index c = d; c < nx_; ++c)
            row[vech_index(c, d)] =
                c == d ? m(a, c) * m(b, c) : m(a, c) * m(b, d) + m(a, d) * m(b, c);
      }
    return PropagationStatus::success;
  }

  // The block's part of row `row` of the stage Jacobian from the derivatives of v. A constant
  // (an output independent of the block) has an empty derivative vector: zeros.
  template <typename AD>
  void block_gradient(const AD& v, Index row, bool mean_block) {
    const auto& dv = v.derivatives();
    const bool constant = dv.size() == 0;
    auto jac = stage_jacobian_.row(row);
    if (mean_block) {
      if (constant) jac.head(nx_).setZero(), jac.tail(nu_).setZero();
      else jac.head(nx_) = dv.head(nx_).transpose(), jac.tail(nu_) = dv.tail(nu_).transpose();
    } else {
      if (constant) jac.segment(nx_, nsig_).setZero();
      else jac.segment(nx_, nsig_) = dv.transpose();
    }
  }

  // ∂/∂vech(Σ) of Tr(M Σ) for symmetric M: M_aa on the diagonal, 2 M_ab off it.
  Eigen::RowVectorXd trace_gradient(const MatrixXd& m) const {
    Eigen::RowVectorXd g(nsig_);
    for (Index b = 0; b < nx_; ++b)
      for (Index a = b; a < nx_; ++a) g[vech_index(a, b)] = a == b ? m(a, a) : m(a, b) + m(b, a);
    return g;
  }

  void cost_gradient(VectorXd& grad) const {
    const GpSystem& sys = problem_->system();
    const MatrixXd& c = sys.output_matrix();
    const MatrixXd& k = sys.feedback_gain();
    const MatrixXd& q = problem_->state_weight();
    const MatrixXd& r = problem_->input_weight();
    const bool traces = problem_->variance_cost();
    grad.setZero(num_variables());
    Eigen::RowVectorXd ds(ns_);
    const Eigen::RowVectorXd dsig_x = trace_gradient(c.transpose() * q * c);
    const Eigen::RowVectorXd dsig_u = trace_gradient(k.transpose() * r * k);
    for (Index i = 1; i <= np_; ++i) {  // ‖r(i) − Cμx(i)‖²_Q + Tr(QCΣx(i)Cᵀ)
      const VectorXd e = reference_.col(i - 1) - c * trajectory_.state_mean[std::size_t(i)];
      ds.head(nx_) = -2.0 * (c.transpose() * (q * e)).transpose();
      if (traces) ds.tail(nsig_) = dsig_x;
      else ds.tail(nsig_).setZero();
      grad.noalias() += (ds * sensitivity_[std::size_t(i)]).transpose();
    }
    for (Index i = 0; i < np_; ++i) {  // ‖μu(i)‖²_R + Tr(RKΣx(i)Kᵀ)
      grad.segment(i * nu_, nu_) += 2.0 * r * inputs_.col(i);
      if (traces)
        grad.noalias() += (dsig_u * sensitivity_[std::size_t(i)].bottomRows(nsig_)).transpose();
    }
  }

  // One tightened row h = Sᵀμ + φ sqrt(Tᵀ Σ T) and, if asked, ∂h/∂(μ-part, vech Σ).
  double tightened_row(const Eigen::Ref<const Eigen::RowVectorXd>& t, const MatrixXd& sigma,
                       double factor, Eigen::RowVectorXd* dsig) const {
    const double var = quadratic_form(t, sigma);
    const double sd = std::sqrt(var);
    if (dsig) {
      dsig->setZero(nsig_);
      // d sqrt(v) = dv / (2 sqrt v); at v = 0 (a deterministic stage) the variance cannot
      // decrease, so the one-sided derivative used is 0.
      if (sd > 1e-150)
        for (Index b = 0; b < nx_; ++b)
          for (Index a = b; a < nx_; ++a)
            (*dsig)[vech_index(a, b)] =
                factor / (2 * sd) * (a == b ? t[a] * t[a] : 2 * t[a] * t[b]);
    }
    return factor * sd;
  }

  void constraints(VectorXd* g, MatrixXd* jac) const {
    const MatrixXd& k = problem_->system().feedback_gain();
    if (g) g->setZero(num_constraints());
    if (jac) jac->setZero(num_constraints(), num_variables());
    Eigen::RowVectorXd dsig;
    Index row = 0;
    for (Index i = 0; i < np_; ++i) {
      if (state_rows_) {
        const ChanceConstraint& c = *problem_->state_constraints();
        const auto si = std::size_t(i + 1);
        for (Index j = 0; j < state_rows_; ++j, ++row) {
          const auto s = c.polytope().normals.row(j);
          const double h = s.dot(trajectory_.state_mean[si]) +
                           tightened_row(s, trajectory_.state_cov[si], c.factor(),
                                         jac ? &dsig : nullptr);
          if (g) (*g)[row] = h;
          if (jac)
            jac->row(row) = s * sensitivity_[si].topRows(nx_) +
                            dsig * sensitivity_[si].bottomRows(nsig_);
        }
      }
      if (input_rows_) {
        const ChanceConstraint& c = *problem_->input_constraints();
        const auto si = std::size_t(i);
        for (Index j = 0; j < input_rows_; ++j, ++row) {
          const auto s = c.polytope().normals.row(j);
          const Eigen::RowVectorXd t = s * k;  // Sᵀ_j K
          const double h = s.dot(inputs_.col(i)) +
                           tightened_row(t, trajectory_.state_cov[si], c.factor(),
                                         jac ? &dsig : nullptr);
          if (g) (*g)[row] = h;
          if (jac) {
            jac->row(row) = dsig * sensitivity_[si].bottomRows(nsig_);
            jac->block(row, i * nu_, 1, nu_) += s;
          }
        }
      }
    }
  }

  const MpcProblem* problem_;
  MomentMethod method_;
  Propagator propagator_;
  Index nx_ = 0, nu_ = 0, np_ = 0, nsig_ = 0, ns_ = 0, state_rows_ = 0, input_rows_ = 0;
  Trajectory trajectory_;
  MatrixXd inputs_, reference_;
  VectorXd x0_;
  StageDifferentiator<Jet> mean_block_;  // (μx, μu): nx + nu ≤ kMaxJetVariables
  std::variant<std::monostate, StageDifferentiator<Jet>, StageDifferentiator<WideJet>,
               StageDifferentiator<AutoDiff>>
      cov_block_;  // vech Σx, exact moments: the smallest AD scalar for nx(nx+1)/2 variables
  MatrixXd transform_, map_w_, covariance_map_;  // closed form: T, Af + Bd Gᵀ S, M
  std::vector<MatrixXd> sensitivity_;
  MatrixXd stage_jacobian_;
};

}  // namespace gpmpc
