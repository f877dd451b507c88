// GpMpcNlp (include/gpmpc/mpc/nlp.hpp): the NMPC program (22) and its derivatives. The AD
// instantiations of the stage propagation (Jet, WideJet, AutoDiff) live here only.
#include "gpmpc/mpc/nlp.hpp"

#include <cmath>
#include <stdexcept>
#include <string>
#include <type_traits>
#include <variant>

#include "gpmpc/autodiff.hpp"

namespace gpmpc {
namespace {

/// The one-stage AD propagator of GpMpcNlp and its scratch, for one AD scalar type.
template <typename AD>
struct StageDifferentiator {
  using Scalar = AD;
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

}  // namespace

struct GpMpcNlp::StageDerivatives {
  explicit StageDerivatives(const GpSystem& system) : mean_block(system) {}
  StageDifferentiator<Jet> mean_block;  // (μx, μu): nx + nu ≤ kMaxJetVariables
  // vech Σx, exact moments: the smallest AD scalar for nx(nx+1)/2 variables; closed form
  // (mean equivalence, Taylor): none. The alternatives are in CovarianceDerivatives' order.
  std::variant<std::monostate, StageDifferentiator<Jet>, StageDifferentiator<WideJet>,
               StageDifferentiator<AutoDiff>>
      cov_block;
  static_assert(std::variant_size_v<decltype(cov_block)> ==
                std::size_t(CovarianceDerivatives::autodiff) + 1);
};

GpMpcNlp::GpMpcNlp(const MpcProblem& problem, MomentMethod method)
    : problem_(&problem),
      method_(method),
      propagator_(problem.system(), problem.horizon()),
      stage_derivatives_(std::make_unique<StageDerivatives>(problem.system())) {
  const GpSystem& sys = problem.system();
  nx_ = sys.state_dim();
  nu_ = sys.input_dim();
  np_ = problem.horizon();
  nsig_ = nx_ * (nx_ + 1) / 2;
  ns_ = nx_ + nsig_;
  auto& cov_block = stage_derivatives_->cov_block;
  if (method != MomentMethod::exact) {
    transform_ = feedback_transform(sys);
    covariance_map_.setZero(nx_, nx_);
    map_w_.setZero(nx_, nx_ + nu_);
  } else if (nsig_ <= kMaxJetVariables) {
    cov_block.emplace<StageDifferentiator<Jet>>(sys);
  } else if (nsig_ <= kMaxWideJetVariables) {
    cov_block.emplace<StageDifferentiator<WideJet>>(sys);
  } else {
    cov_block.emplace<StageDifferentiator<AutoDiff>>(sys);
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

GpMpcNlp::~GpMpcNlp() = default;
GpMpcNlp::GpMpcNlp(GpMpcNlp&&) noexcept = default;
GpMpcNlp& GpMpcNlp::operator=(GpMpcNlp&&) noexcept = default;

CovarianceDerivatives GpMpcNlp::covariance_derivatives() const {
  return CovarianceDerivatives(stage_derivatives_->cov_block.index());
}

void GpMpcNlp::set_data(const Eigen::Ref<const VectorXd>& x0,
                        const Eigen::Ref<const MatrixXd>& reference) {
  if (x0.size() != nx_)
    throw std::invalid_argument("NMPC: the state must have " + std::to_string(nx_) + " entries");
  if (!x0.allFinite()) throw std::invalid_argument("NMPC: the state contains NaN or Inf");
  problem_->validate_reference(reference);
  x0_ = x0;
  reference_ = reference;
}

VectorXd GpMpcNlp::constraint_upper_bounds() const {
  VectorXd upper(num_constraints());
  Index row = 0;
  for (Index i = 0; i < np_; ++i) {
    if (state_rows_)
      upper.segment(row, state_rows_) = problem_->state_constraints()->polytope().bounds;
    row += state_rows_;
    if (input_rows_)
      upper.segment(row, input_rows_) = problem_->input_constraints()->polytope().bounds;
    row += input_rows_;
  }
  return upper;
}

PropagationStatus GpMpcNlp::evaluate(const Eigen::Ref<const VectorXd>& u, double& cost,
                                     VectorXd* gradient, VectorXd* g, MatrixXd* jacobian) {
  if (u.size() != num_variables())
    throw std::invalid_argument("NMPC: U must have " + std::to_string(num_variables()) +
                                " entries");
  inputs_ = Eigen::Map<const MatrixXd>(u.data(), nu_, np_);
  const PropagationStatus status = propagator_.propagate(method_, x0_, inputs_, trajectory_);
  if (status != PropagationStatus::success) return status;
  cost = problem_->cost(trajectory_, reference_);
  if (gradient || jacobian) {
    const PropagationStatus s = sensitivities();
    if (s != PropagationStatus::success) return s;
  }
  if (gradient) cost_gradient(*gradient);
  if (g || jacobian) constraints(g, jacobian);
  return PropagationStatus::success;
}

void GpMpcNlp::gauss_newton_hessian(MatrixXd& h) const {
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

// Forward sensitivities P_i = ∂(μx(i), vech Σx(i))/∂U: P_0 = 0,
// P_{i+1} = J_s(i) P_i + J_u(i) E_i, with J(i) the Jacobian of stage i.
PropagationStatus GpMpcNlp::sensitivities() {
  sensitivity_[0].setZero();
  for (Index i = 0; i < np_; ++i) {
    PropagationStatus s = stage_block(stage_derivatives_->mean_block, i, /*mean_block=*/true);
    if (s != PropagationStatus::success) return s;
    s = std::visit(
        [this, i](auto& d) {
          if constexpr (std::is_same_v<std::decay_t<decltype(d)>, std::monostate>)
            return linear_covariance_block(i);
          else
            return stage_block(d, i, /*mean_block=*/false);
        },
        stage_derivatives_->cov_block);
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
template <typename Differentiator>
PropagationStatus GpMpcNlp::stage_block(Differentiator& d, Index i, bool mean_block) {
  using AD = typename Differentiator::Scalar;
  const auto si = std::size_t(i);
  const VectorXd& mx = trajectory_.state_mean[si];
  const MatrixXd& sx = trajectory_.state_cov[si];
  const Index nv = mean_block ? nx_ + nu_ : nsig_;  // derivative k: μx_k, μu_(k−nx) | vech_k
  for (Index k = 0; k < nx_; ++k) d.mean[k] = mean_block ? AD(mx[k], nv, k) : AD(mx[k]);
  for (Index b = 0; b < nx_; ++b)
    for (Index a = b; a < nx_; ++a)
      d.cov(a, b) = d.cov(b, a) = mean_block ? AD(sx(a, b)) : AD(sx(a, b), nv, vech_index(a, b));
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
PropagationStatus GpMpcNlp::linear_covariance_block(Index i) {
  const StageLinearization& st = trajectory_.stage[std::size_t(i)];
  const GpSystem& sys = problem_->system();
  if (sys.has_gp() && method_ == MomentMethod::taylor) {
    MatrixXd gp_jacobian;  // Gᵀ S
    mean_dynamics_jacobian(sys, st, gp_jacobian, map_w_);
  } else {
    map_w_ = st.jacobian;  // Af
  }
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
void GpMpcNlp::block_gradient(const AD& v, Index row, bool mean_block) {
  const auto& dv = v.derivatives();
  const bool constant = dv.size() == 0;
  auto jac = stage_jacobian_.row(row);
  if (mean_block) {
    if (constant)
      jac.head(nx_).setZero(), jac.tail(nu_).setZero();
    else
      jac.head(nx_) = dv.head(nx_).transpose(), jac.tail(nu_) = dv.tail(nu_).transpose();
  } else {
    if (constant)
      jac.segment(nx_, nsig_).setZero();
    else
      jac.segment(nx_, nsig_) = dv.transpose();
  }
}

// ∂/∂vech(Σ) of Tr(M Σ) for symmetric M: M_aa on the diagonal, 2 M_ab off it.
Eigen::RowVectorXd GpMpcNlp::trace_gradient(const MatrixXd& m) const {
  Eigen::RowVectorXd g(nsig_);
  for (Index b = 0; b < nx_; ++b)
    for (Index a = b; a < nx_; ++a) g[vech_index(a, b)] = a == b ? m(a, a) : m(a, b) + m(b, a);
  return g;
}

void GpMpcNlp::cost_gradient(VectorXd& grad) const {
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
    if (traces)
      ds.tail(nsig_) = dsig_x;
    else
      ds.tail(nsig_).setZero();
    grad.noalias() += (ds * sensitivity_[std::size_t(i)]).transpose();
  }
  for (Index i = 0; i < np_; ++i) {  // ‖μu(i)‖²_R + Tr(RKΣx(i)Kᵀ)
    grad.segment(i * nu_, nu_) += 2.0 * r * inputs_.col(i);
    if (traces)
      grad.noalias() += (dsig_u * sensitivity_[std::size_t(i)].bottomRows(nsig_)).transpose();
  }
}

// One back-off φ sqrt(Tᵀ Σ T), capped at `cap` (ChanceConstraint::backoff_cap), and, if
// asked, its derivative with respect to vech Σ (zero where the cap binds).
double GpMpcNlp::tightened_row(const Eigen::Ref<const Eigen::RowVectorXd>& t, const MatrixXd& sigma,
                               double factor, double cap, Eigen::RowVectorXd* dsig) const {
  const double var = quadratic_form(t, sigma);
  const double sd = std::sqrt(var);
  const bool capped = factor * sd > cap;
  if (dsig) {
    dsig->setZero(nsig_);
    // d sqrt(v) = dv / (2 sqrt v); at v = 0 (a deterministic stage) the variance cannot
    // decrease, so the one-sided derivative used is 0.
    if (sd > 1e-150 && !capped)
      for (Index b = 0; b < nx_; ++b)
        for (Index a = b; a < nx_; ++a)
          (*dsig)[vech_index(a, b)] = factor / (2 * sd) * (a == b ? t[a] * t[a] : 2 * t[a] * t[b]);
  }
  return capped ? cap : factor * sd;
}

void GpMpcNlp::constraints(VectorXd* g, MatrixXd* jac) const {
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
                         tightened_row(s, trajectory_.state_cov[si], c.factor(), c.backoff_cap(j),
                                       jac ? &dsig : nullptr);
        if (g) (*g)[row] = h;
        if (jac)
          jac->row(row) =
              s * sensitivity_[si].topRows(nx_) + dsig * sensitivity_[si].bottomRows(nsig_);
      }
    }
    if (input_rows_) {
      const ChanceConstraint& c = *problem_->input_constraints();
      const auto si = std::size_t(i);
      for (Index j = 0; j < input_rows_; ++j, ++row) {
        const auto s = c.polytope().normals.row(j);
        const Eigen::RowVectorXd t = s * k;  // Sᵀ_j K
        const double h =
            s.dot(inputs_.col(i)) + tightened_row(t, trajectory_.state_cov[si], c.factor(),
                                                  c.backoff_cap(j), jac ? &dsig : nullptr);
        if (g) (*g)[row] = h;
        if (jac) {
          jac->row(row) = dsig * sensitivity_[si].bottomRows(nsig_);
          jac->block(row, i * nu_, 1, nu_) += s;
        }
      }
    }
  }
}

}  // namespace gpmpc
