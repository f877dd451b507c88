// The Ipopt adapter of the NMPC reference: GpMpcNlp behind Ipopt's TNLP interface.
#include "gpmpc/mpc/nmpc.hpp"

#include <IpIpoptApplication.hpp>
#include <IpSolveStatistics.hpp>
#include <IpTNLP.hpp>
#include <chrono>
#include <cmath>
#include <limits>

#include "gpmpc/mpc/nlp.hpp"
#include "gpmpc/mpc/plan.hpp"

namespace gpmpc {

const char* to_string(NmpcStatus status) {
  switch (status) {
    case NmpcStatus::success:
      return "success";
    case NmpcStatus::acceptable:
      return "acceptable";
    case NmpcStatus::max_iterations:
      return "max_iterations";
    case NmpcStatus::infeasible:
      return "infeasible";
    case NmpcStatus::solver_failed:
      return "solver_failed";
    case NmpcStatus::invalid_input:
      return "invalid_input";
  }
  return "unknown";
}

namespace {

constexpr double kIpoptInfinity = 1e19;  // Ipopt's default nlp_upper_bound_inf

/// GpMpcNlp as an Ipopt TNLP. Everything at a point is computed once (Ipopt asks for f, ∇f,
/// g and ∂g at the same x in turn) and cached until x changes.
///
/// Soft state constraints (MpcProblem::state_penalty()) add one slack σ ≥ 0 per state row and
/// stage after U: the row reads g_r(U) − σ ≤ upper_r and the cost gains ρ1 σ + ½ρ2 σ², the
/// exact-penalty problem the LPV-MPC's QPs solve (qp/soft_lifting.hpp).
///
/// Only the structural nonzeros are declared. ∂g/∂U is block lower triangular: the rows of
/// stage block i (the state rows of stage i+1, the input rows of stage i) depend on
/// μu(0..i) alone. A slack enters its own row of g and its own diagonal entry of the Hessian.
/// Declared dense, every slack column would fill every row and the Hessian's slack block,
/// and the KKT system Ipopt factorises at each iteration would grow with their square.
class IpoptProgram : public Ipopt::TNLP {
 public:
  IpoptProgram(GpMpcNlp& nlp, const VectorXd& start, NmpcHessian hessian)
      : nlp_(nlp), hessian_(hessian) {
    upper_ = nlp.constraint_upper_bounds();
    for (Index r = 0; r < upper_.size(); ++r)
      if (!(upper_[r] < kIpoptInfinity)) upper_[r] = kIpoptInfinity;
    const MpcProblem& p = nlp.problem();
    nu_total_ = nlp.num_variables();
    stage_inputs_ = p.system().input_dim();
    stage_rows_ = nlp.num_constraints() / p.horizon();
    if (p.state_penalty() && p.state_constraints()) {
      const Index rows = p.state_constraints()->rows();
      const Index per_stage = rows + (p.input_constraints() ? p.input_constraints()->rows() : 0);
      for (Index i = 0; i < p.horizon(); ++i)
        for (Index j = 0; j < rows; ++j) {
          slack_row_.push_back(i * per_stage + j);  // row order of GpMpcNlp::evaluate()
          slack_linear_.push_back(p.state_penalty()->linear[j]);
          slack_quadratic_.push_back(p.state_penalty()->quadratic[j]);
        }
    }
    row_slack_.assign(std::size_t(nlp.num_constraints()), -1);
    for (std::size_t t = 0; t < slack_row_.size(); ++t)
      row_slack_[std::size_t(slack_row_[t])] = Index(t);
    // Slacks start at the violation of the starting point (0 where it holds).
    start_.setZero(nu_total_ + Index(slack_row_.size()));
    start_.head(nu_total_) = start;
    if (!slack_row_.empty()) {
      double cost = 0;
      VectorXd g;
      if (nlp.evaluate(start, cost, nullptr, &g) == PropagationStatus::success && g.allFinite())
        for (std::size_t t = 0; t < slack_row_.size(); ++t)
          start_[nu_total_ + Index(t)] = std::max(0.0, g[slack_row_[t]] - upper_[slack_row_[t]]);
    }
  }

  /// The largest slack of a solution (0 without soft constraints).
  double max_slack(const VectorXd& solution) const {
    double m = 0;
    for (Index t = nu_total_; t < solution.size(); ++t) m = std::max(m, solution[t]);
    return m;
  }
  Index input_variables() const { return nu_total_; }

  bool get_nlp_info(Ipopt::Index& n, Ipopt::Index& m, Ipopt::Index& nnz_jac_g,
                    Ipopt::Index& nnz_h_lag, IndexStyleEnum& index_style) override {
    const Index slacks = Index(slack_row_.size());
    n = Ipopt::Index(nu_total_ + slacks);
    m = Ipopt::Index(nlp_.num_constraints());
    Index jacobian_entries = slacks;
    for (Index r = 0; r < m; ++r) jacobian_entries += causal_columns(r);
    nnz_jac_g = Ipopt::Index(jacobian_entries);
    // Gauss–Newton: the dense lower triangle of the inputs' block and the slacks' diagonal;
    // L-BFGS: none.
    nnz_h_lag = hessian_ == NmpcHessian::gauss_newton
                    ? Ipopt::Index(nu_total_ * (nu_total_ + 1) / 2 + slacks)
                    : 0;
    index_style = C_STYLE;
    return true;
  }

  bool get_bounds_info(Ipopt::Index n, Ipopt::Number* x_l, Ipopt::Number* x_u, Ipopt::Index m,
                       Ipopt::Number* g_l, Ipopt::Number* g_u) override {
    for (Ipopt::Index k = 0; k < n; ++k)
      x_l[k] = k < nu_total_ ? -kIpoptInfinity : 0.0, x_u[k] = kIpoptInfinity;
    for (Ipopt::Index r = 0; r < m; ++r) g_l[r] = -kIpoptInfinity, g_u[r] = upper_[r];
    return true;
  }

  bool get_starting_point(Ipopt::Index n, bool init_x, Ipopt::Number* x, bool, Ipopt::Number*,
                          Ipopt::Number*, Ipopt::Index, bool, Ipopt::Number*) override {
    if (init_x)
      for (Ipopt::Index k = 0; k < n; ++k) x[k] = start_[k];
    return true;
  }

  bool eval_f(Ipopt::Index n, const Ipopt::Number* x, bool new_x, Ipopt::Number& f) override {
    if (!update(n, x, new_x)) return false;
    f = cost_;
    for (std::size_t t = 0; t < slack_row_.size(); ++t) {
      const double sigma = x[nu_total_ + Index(t)];
      f += slack_linear_[t] * sigma + 0.5 * slack_quadratic_[t] * sigma * sigma;
    }
    return true;
  }
  bool eval_grad_f(Ipopt::Index n, const Ipopt::Number* x, bool new_x,
                   Ipopt::Number* grad) override {
    if (!update(n, x, new_x, /*derivatives=*/true)) return false;
    Eigen::Map<VectorXd>(grad, nu_total_) = gradient_;
    for (std::size_t t = 0; t < slack_row_.size(); ++t)
      grad[nu_total_ + Index(t)] = slack_linear_[t] + slack_quadratic_[t] * x[nu_total_ + Index(t)];
    return true;
  }
  bool eval_g(Ipopt::Index n, const Ipopt::Number* x, bool new_x, Ipopt::Index m,
              Ipopt::Number* g) override {
    if (!update(n, x, new_x)) return false;
    Eigen::Map<VectorXd>(g, m) = g_;
    for (std::size_t t = 0; t < slack_row_.size(); ++t) g[slack_row_[t]] -= x[nu_total_ + Index(t)];
    return true;
  }
  bool eval_jac_g(Ipopt::Index n, const Ipopt::Number* x, bool new_x, Ipopt::Index m, Ipopt::Index,
                  Ipopt::Index* rows, Ipopt::Index* cols, Ipopt::Number* values) override {
    // Row by row: the causal input columns, then the row's slack if it has one.
    if (!values) {
      Ipopt::Index e = 0;
      for (Ipopt::Index r = 0; r < m; ++r) {
        for (Index c = 0; c < causal_columns(r); ++c, ++e) rows[e] = r, cols[e] = Ipopt::Index(c);
        if (const Index t = row_slack_[std::size_t(r)]; t >= 0)
          rows[e] = r, cols[e] = Ipopt::Index(nu_total_ + t), ++e;
      }
      return true;
    }
    if (!update(n, x, new_x, /*derivatives=*/true)) return false;
    Ipopt::Index e = 0;
    for (Ipopt::Index r = 0; r < m; ++r) {
      for (Index c = 0; c < causal_columns(r); ++c, ++e) values[e] = jacobian_(r, c);
      if (row_slack_[std::size_t(r)] >= 0) values[e++] = -1.0;
    }
    return true;
  }

  // obj_factor · H_GN: the constraints' curvature is left out, like the model's (the
  // multipliers λ are not used).
  bool eval_h(Ipopt::Index n, const Ipopt::Number* x, bool new_x, Ipopt::Number obj_factor,
              Ipopt::Index, const Ipopt::Number*, bool, Ipopt::Index, Ipopt::Index* rows,
              Ipopt::Index* cols, Ipopt::Number* values) override {
    if (hessian_ != NmpcHessian::gauss_newton) return false;
    // The inputs' lower triangle row by row, then the slacks' diagonal.
    if (!values) {
      Ipopt::Index e = 0;
      for (Index r = 0; r < nu_total_; ++r)
        for (Index c = 0; c <= r; ++c, ++e) rows[e] = Ipopt::Index(r), cols[e] = Ipopt::Index(c);
      for (Index r = nu_total_; r < n; ++r, ++e) rows[e] = cols[e] = Ipopt::Index(r);
      return true;
    }
    if (!update(n, x, new_x, /*derivatives=*/true)) return false;
    nlp_.gauss_newton_hessian(hessian_matrix_);
    Ipopt::Index e = 0;
    for (Index r = 0; r < nu_total_; ++r)
      for (Index c = 0; c <= r; ++c, ++e) values[e] = obj_factor * hessian_matrix_(r, c);
    for (Index r = nu_total_; r < n; ++r, ++e)
      values[e] = obj_factor * slack_quadratic_[std::size_t(r - nu_total_)];
    return true;
  }

  void finalize_solution(Ipopt::SolverReturn status, Ipopt::Index n, const Ipopt::Number* x,
                         const Ipopt::Number*, const Ipopt::Number*, Ipopt::Index,
                         const Ipopt::Number*, const Ipopt::Number*, Ipopt::Number obj,
                         const Ipopt::IpoptData*, Ipopt::IpoptCalculatedQuantities*) override {
    solution_ = Eigen::Map<const VectorXd>(x, n);
    objective_ = obj;
    solver_return_ = status;
  }

  VectorXd solution_;
  double objective_ = 0;
  Ipopt::SolverReturn solver_return_ = Ipopt::INTERNAL_ERROR;

 private:
  // The input columns row r of g depends on: those of μu(0..i) for its stage block i.
  Index causal_columns(Index r) const { return (r / stage_rows_ + 1) * stage_inputs_; }

  // Values (f, g) at a point are computed on the first request, derivatives (∇f, ∂g, and
  // with them the sensitivities the Hessian uses) only when Ipopt asks for them: a trial
  // point the line search rejects costs one propagation, not the AD sweep.
  bool update(Ipopt::Index n, const Ipopt::Number* x, bool new_x, bool derivatives = false) {
    const Eigen::Map<const VectorXd> u(x, nu_total_);
    (void)n;
    if (new_x || point_.size() != nu_total_ || u != point_) {
      point_ = u;
      has_values_ = has_derivatives_ = false;
    }
    if (has_derivatives_ || (has_values_ && !derivatives)) return valid_;
    valid_ = derivatives ? nlp_.evaluate(u, cost_, &gradient_, &g_, &jacobian_) ==
                                   PropagationStatus::success &&
                               gradient_.allFinite() && jacobian_.allFinite()
                         : nlp_.evaluate(u, cost_, nullptr, &g_) == PropagationStatus::success;
    valid_ = valid_ && std::isfinite(cost_) && g_.allFinite();
    has_values_ = true;
    has_derivatives_ = derivatives;
    return valid_;  // false: Ipopt treats it as an evaluation error and backtracks
  }

  GpMpcNlp& nlp_;
  VectorXd start_, upper_, point_, gradient_, g_;
  Index nu_total_ = 0;                        // Np·nu input variables; the slacks follow
  Index stage_inputs_ = 0, stage_rows_ = 0;   // nu; rows of g per stage block
  std::vector<Index> slack_row_, row_slack_;  // slack → its row of g, row → its slack or −1
  std::vector<double> slack_linear_, slack_quadratic_;
  NmpcHessian hessian_;
  MatrixXd jacobian_, hessian_matrix_;
  double cost_ = 0;
  bool valid_ = false, has_values_ = false, has_derivatives_ = false;
};

NmpcStatus status_of(Ipopt::ApplicationReturnStatus s) {
  switch (s) {
    case Ipopt::Solve_Succeeded:
      return NmpcStatus::success;
    case Ipopt::Solved_To_Acceptable_Level:
      return NmpcStatus::acceptable;
    case Ipopt::Maximum_Iterations_Exceeded:
    case Ipopt::Maximum_CpuTime_Exceeded:
      return NmpcStatus::max_iterations;
    case Ipopt::Infeasible_Problem_Detected:
      return NmpcStatus::infeasible;
    default:
      return NmpcStatus::solver_failed;
  }
}

const char* name_of(Ipopt::ApplicationReturnStatus s) {
  switch (s) {
    case Ipopt::Solve_Succeeded:
      return "Solve_Succeeded";
    case Ipopt::Solved_To_Acceptable_Level:
      return "Solved_To_Acceptable_Level";
    case Ipopt::Infeasible_Problem_Detected:
      return "Infeasible_Problem_Detected";
    case Ipopt::Search_Direction_Becomes_Too_Small:
      return "Search_Direction_Becomes_Too_Small";
    case Ipopt::Diverging_Iterates:
      return "Diverging_Iterates";
    case Ipopt::User_Requested_Stop:
      return "User_Requested_Stop";
    case Ipopt::Feasible_Point_Found:
      return "Feasible_Point_Found";
    case Ipopt::Maximum_Iterations_Exceeded:
      return "Maximum_Iterations_Exceeded";
    case Ipopt::Restoration_Failed:
      return "Restoration_Failed";
    case Ipopt::Error_In_Step_Computation:
      return "Error_In_Step_Computation";
    case Ipopt::Maximum_CpuTime_Exceeded:
      return "Maximum_CpuTime_Exceeded";
    case Ipopt::Not_Enough_Degrees_Of_Freedom:
      return "Not_Enough_Degrees_Of_Freedom";
    case Ipopt::Invalid_Problem_Definition:
      return "Invalid_Problem_Definition";
    case Ipopt::Invalid_Option:
      return "Invalid_Option";
    case Ipopt::Invalid_Number_Detected:
      return "Invalid_Number_Detected";
    case Ipopt::Unrecoverable_Exception:
      return "Unrecoverable_Exception";
    case Ipopt::NonIpopt_Exception_Thrown:
      return "NonIpopt_Exception_Thrown";
    case Ipopt::Insufficient_Memory:
      return "Insufficient_Memory";
    case Ipopt::Internal_Error:
      return "Internal_Error";
  }
  return "unknown Ipopt status";
}

// Per stage i = 0..Np of the plan's propagation: whether a tightened row's back-off is capped
// (ChanceConstraint::tightened_bound, the rule the LPV-MPC applies too). All false if the
// plan cannot be propagated.
std::vector<bool> capped_stages(const MpcProblem& p, GpMpcNlp& nlp, const MatrixXd& plan) {
  std::vector<bool> capped(std::size_t(p.horizon() + 1), false);
  double cost = 0;
  const VectorXd u = Eigen::Map<const VectorXd>(plan.data(), plan.size());
  if (nlp.evaluate(u, cost) != PropagationStatus::success) return capped;
  const Trajectory& t = nlp.trajectory();
  const MatrixXd& k = p.system().feedback_gain();
  bool row_capped = false;
  for (Index i = 0; i <= p.horizon(); ++i) {
    const MatrixXd& sigma = t.state_cov[std::size_t(i)];
    bool any = false;
    if (i < p.horizon() && p.input_constraints()) {
      const MatrixXd input_cov = k * sigma * k.transpose();
      for (Index j = 0; j < p.input_constraints()->rows(); ++j) {
        p.input_constraints()->tightened_bound(j, input_cov, &row_capped);
        any = any || row_capped;
      }
    }
    if (i > 0 && p.state_constraints())
      for (Index j = 0; j < p.state_constraints()->rows(); ++j) {
        p.state_constraints()->tightened_bound(j, sigma, &row_capped);
        any = any || row_capped;
      }
    capped[std::size_t(i)] = any;
  }
  return capped;
}

}  // namespace

struct NmpcController::Impl {
  Impl(const MpcProblem& p, NmpcSettings s)
      : problem(p),
        settings(std::move(s)),
        nlp(p, settings.method),
        app(IpoptApplicationFactory()) {
    // A constraint of the problem that the NLP (22) leaves out would be ignored silently.
    if (p.has_input_rate_limits())
      throw std::invalid_argument(
          "NmpcController: the problem has input-rate limits, which the NMPC reference does not "
          "take (LpvMpc does)");
    const GpSystem& sys = p.system();
    nu = sys.input_dim();
    np = p.horizon();
    plan.setZero(nu, np);
    // The box implied by the input polytope's axis-aligned rows bounds the fallback.
    if (p.input_constraints()) {
      p.input_constraints()->polytope().implied_box(input_lower, input_upper);
    } else {
      input_lower = VectorXd::Constant(nu, -std::numeric_limits<double>::infinity());
      input_upper = VectorXd::Constant(nu, std::numeric_limits<double>::infinity());
    }
    configure();
  }

  void configure() {
    if (!(settings.initial_barrier > 0 && std::isfinite(settings.initial_barrier)))
      throw std::invalid_argument("NmpcController: initial_barrier (Ipopt's mu_init) must be > 0");
    app->Options()->SetStringValue(
        "hessian_approximation",
        settings.hessian == NmpcHessian::gauss_newton ? "exact" : "limited-memory");
    app->Options()->SetStringValue("sb", "yes");  // no banner
    app->Options()->SetIntegerValue("max_iter", settings.max_iterations);
    app->Options()->SetIntegerValue("print_level", settings.print_level);
    app->Options()->SetNumericValue("tol", settings.tolerance);
    app->Options()->SetNumericValue("max_cpu_time", settings.max_cpu_time_s);
    app->Options()->SetNumericValue("mu_init", settings.initial_barrier);
    for (const auto& [k, v] : settings.string_options) app->Options()->SetStringValue(k, v);
    for (const auto& [k, v] : settings.integer_options) app->Options()->SetIntegerValue(k, v);
    for (const auto& [k, v] : settings.numeric_options) app->Options()->SetNumericValue(k, v);
    if (app->Initialize() != Ipopt::Solve_Succeeded)
      throw std::invalid_argument("NmpcController: Ipopt rejected the options");
  }

  MatrixXd clipped(const MatrixXd& m) const {
    MatrixXd c = m;
    clip_to_box(c, input_lower, input_upper);
    return c;
  }

  // (30): μu(i|k) = μu(i+1|k−1), the last input repeated.
  void shift() { shift_plan(plan); }

  void apply_fallback(NmpcResult& r) const {
    r.plan = clipped(plan);
    r.input = r.plan.col(0);
    r.used_fallback = true;
  }

  const MpcProblem& problem;
  NmpcSettings settings;
  GpMpcNlp nlp;
  Ipopt::SmartPtr<Ipopt::IpoptApplication> app;
  Index nu = 0, np = 0;
  MatrixXd plan;
  NmpcResult result;  // of the last step()
  bool shift_next = false;
  VectorXd input_lower, input_upper;
};

NmpcController::NmpcController(const MpcProblem& problem, NmpcSettings settings)
    : impl_(std::make_unique<Impl>(problem, std::move(settings))) {}

NmpcController::~NmpcController() = default;

void NmpcController::set_initial_plan(const Eigen::Ref<const MatrixXd>& plan) {
  if (plan.rows() != impl_->nu || plan.cols() != impl_->np)
    throw std::invalid_argument("NmpcController: the plan must be " + std::to_string(impl_->nu) +
                                " x " + std::to_string(impl_->np));
  if (!plan.allFinite()) throw std::invalid_argument("NmpcController: the plan is not finite");
  impl_->plan = plan;
  impl_->shift_next = false;
}

void NmpcController::reset() {
  impl_->plan.setZero();
  impl_->shift_next = false;
}

const MpcProblem& NmpcController::problem() const { return impl_->problem; }

const NmpcResult& NmpcController::step(const Eigen::Ref<const VectorXd>& state,
                                       const Eigen::Ref<const MatrixXd>& reference) {
  Impl& s = *impl_;
  const auto start = std::chrono::steady_clock::now();
  auto elapsed = [&] {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  };
  if (s.shift_next) s.shift();
  s.shift_next = true;
  s.plan = s.clipped(s.plan);

  NmpcResult& result = s.result;
  result = NmpcResult{};
  try {
    s.nlp.set_data(state, reference);
  } catch (const std::invalid_argument& e) {
    result.status = NmpcStatus::invalid_input;
    result.solver_message = e.what();
    s.apply_fallback(result);
    result.total_time_s = elapsed();
    return result;
  }

  const VectorXd start_point = Eigen::Map<const VectorXd>(s.plan.data(), s.plan.size());
  Ipopt::SmartPtr<IpoptProgram> program = new IpoptProgram(s.nlp, start_point, s.settings.hessian);
  const Ipopt::ApplicationReturnStatus ipopt_status = s.app->OptimizeTNLP(program);
  result.status = status_of(ipopt_status);
  result.solver_message = name_of(ipopt_status);
  Ipopt::SmartPtr<Ipopt::SolveStatistics> stats = s.app->Statistics();
  if (IsValid(stats)) result.iterations = stats->IterationCount();

  const bool solved =
      result.status == NmpcStatus::success || result.status == NmpcStatus::acceptable;
  if (solved && program->solution_.allFinite()) {
    s.plan = Eigen::Map<const MatrixXd>(program->solution_.data(), s.nu, s.np);
    result.plan = s.plan;
    result.max_slack = program->max_slack(program->solution_);
    result.input = s.clipped(s.plan.col(0));  // inside the box up to Ipopt's tolerance
    result.cost = program->objective_;
  } else {
    s.apply_fallback(result);
    double cost = 0;
    const VectorXd u = Eigen::Map<const VectorXd>(result.plan.data(), result.plan.size());
    if (s.nlp.evaluate(u, cost) == PropagationStatus::success && std::isfinite(cost))
      result.cost = cost;
  }
  result.chance_level_capped = capped_stages(s.problem, s.nlp, result.plan);
  result.total_time_s = elapsed();
  return result;
}

}  // namespace gpmpc
