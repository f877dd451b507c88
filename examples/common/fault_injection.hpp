/// \file
/// Fault injection for the examples' closed loops, header-only, test support:
/// a seeded schedule of faults, the audit of every step a controller returns (finite, inside
/// the input box, status reported), and the counts and recovery figures of a run.
///
/// A fault is active over the steps [start, start + length). Faults are placed at seeded
/// random steps (std::mt19937) with at least `gap` fault-free steps after each one, so the
/// recovery of one fault is measured before the next begins.
#pragma once

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <iomanip>
#include <limits>
#include <memory>
#include <ostream>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

#include "gpmpc/model/moment_source.hpp"
#include "gpmpc/moments/evaluator.hpp"
#include "gpmpc/mpc/lpv_mpc.hpp"
#include "gpmpc/mpc/plan.hpp"
#include "gpmpc/sim/closed_loop.hpp"
#include "gpmpc/sim/lpv_mpc_adapter.hpp"
#include "gpmpc/sim/nmpc_controller_adapter.hpp"

namespace gpmpc::examples::fault {

/// What is injected.
enum class Kind {
  qp_iteration_limit,  ///< the step runs with a QP iteration limit (the tests: 0)
  ipopt_failure,       ///< the step runs Ipopt with max_iter = 1
  nan_state,           ///< one entry of the measured state handed to the controller is NaN
  inf_state,           ///< one entry is ±Inf
  huge_state,          ///< the measured state is finite but absurd (1e200): the propagation
                       ///< overflows (Van der Pol; a loop of its own)
  gp_failure,          ///< the GP moments of every stage fail (numerical_failure; MomentFault)
  gp_not_psd,          ///< the GP moments of every stage come back indefinite (MomentFault)
  reference_jump,      ///< the reference window is far outside the trained region
  infeasible_bound,    ///< the input box shrinks step by step; at the last step it is empty
};
constexpr int kKinds = 9;

inline const char* to_string(Kind k) {
  switch (k) {
    case Kind::qp_iteration_limit:
      return "QP iteration limit";
    case Kind::ipopt_failure:
      return "Ipopt failure (max_iter 1)";
    case Kind::nan_state:
      return "NaN in measured state";
    case Kind::inf_state:
      return "Inf in measured state";
    case Kind::huge_state:
      return "state 1e200 (finite)";
    case Kind::gp_failure:
      return "GP moments fail";
    case Kind::gp_not_psd:
      return "GP moments not PSD";
    case Kind::reference_jump:
      return "reference jump";
    case Kind::infeasible_bound:
      return "input bound tightened to infeasible";
  }
  return "unknown";
}

/// One injected fault.
struct Fault {
  Kind kind;
  Index start = 0, length = 1;
  Index end() const { return start + length; }  ///< first fault-free step after it
};

/// `kinds` (one entry per fault, repeats allowed) placed at seeded random steps within
/// [first, last − gap): lengths uniform in [1, max_length] (infeasible_bound at least 2, so
/// that it is tightened before it becomes infeasible), each followed by ≥ gap clean steps.
/// \throws std::invalid_argument if they do not fit.
inline std::vector<Fault> random_schedule(std::uint32_t seed, Index first, Index last,
                                          std::vector<Kind> kinds, Index max_length, Index gap) {
  std::mt19937 rng(seed);
  std::shuffle(kinds.begin(), kinds.end(), rng);
  std::vector<Fault> faults;
  Index used = 0;
  for (Kind k : kinds) {
    const Index lo = k == Kind::infeasible_bound ? std::min<Index>(2, max_length) : 1;
    std::uniform_int_distribution<Index> len(lo, std::max(lo, max_length));
    Fault f{k, 0, len(rng)};
    used += f.length + gap;
    faults.push_back(f);
  }
  const Index slack = last - first - used;
  if (slack < 0) throw std::invalid_argument("random_schedule: the faults do not fit");
  std::uniform_int_distribution<Index> offset(0, slack);
  std::vector<Index> offsets;
  for (std::size_t i = 0; i < faults.size(); ++i) offsets.push_back(offset(rng));
  std::sort(offsets.begin(), offsets.end());
  Index position = first;
  for (std::size_t i = 0; i < faults.size(); ++i) {
    faults[i].start = position + offsets[i] - (i > 0 ? offsets[i - 1] : 0);
    position = faults[i].end() + gap;
  }
  return faults;
}

/// The fault active at step k, or nullptr.
inline const Fault* active_fault(const std::vector<Fault>& faults, Index k) {
  for (const Fault& f : faults)
    if (k >= f.start && k < f.end()) return &f;
  return nullptr;
}

/// The controller's own output at one step, as it left the controller (before the runner's
/// rejection of non-finite inputs).
struct StepAudit {
  bool finite = true;     ///< every entry of the input finite and of the right size
  bool in_bounds = true;  ///< lower ≤ u ≤ upper entrywise (no tolerance)
  bool threw = false;     ///< the controller threw
  bool ok = true;
  std::string status;
};

/// Wraps a controller: records the audit of every step. `lower`, `upper`: the input box.
inline Controller audited(Controller inner, VectorXd lower, VectorXd upper,
                          std::vector<StepAudit>& audit) {
  return [inner = std::move(inner), lower = std::move(lower), upper = std::move(upper), &audit](
             Index k, const VectorXd& x, const MatrixXd& r) {
    StepAudit a;
    ControllerOutput o;
    try {
      o = inner(k, x, r);
    } catch (...) {
      a.threw = true;
      a.ok = false;
      a.status = "threw";
      audit.push_back(a);
      throw;  // the runner records it as rejected and holds the last input
    }
    a.finite = o.input.size() == lower.size() && o.input.allFinite();
    a.in_bounds = a.finite && (o.input.array() >= lower.array()).all() &&
                  (o.input.array() <= upper.array()).all();
    a.ok = o.ok;
    a.status = o.status;
    audit.push_back(a);
    return o;
  };
}

/// Everything counted in one fault-injected run.
struct Counts {
  Index steps = 0;
  std::array<Index, kKinds> faults{}, fault_steps{};
  Index fallbacks = 0;  ///< steps with ok == false
  Index fallbacks_on_fault_steps = 0;
  Index nan_inputs = 0;                ///< controller outputs with a NaN/Inf (must be 0)
  Index bound_violations = 0;          ///< controller outputs outside the input box (must be 0)
  Index applied_bound_violations = 0;  ///< applied inputs outside the box (must be 0)
  Index crashes = 0;                   ///< the controller threw (must be 0)
  Index faults_not_reported = 0;       ///< a fault step that must fail reported ok (must be 0)
  Index not_recovered = 0;             ///< faults after which the loop did not recover (must be 0)
  Index recovery_max = 0;              ///< max over faults of the steps to recover (ok and error)
  Index status_recovery_max = 0;       ///< max over faults of the steps until ok again
  bool completed = true;
};

/// Tracking error ‖r(k) − C x(k)‖∞ of a logged step.
inline double tracking_error(const ClosedLoopLog& log, const MatrixXd& c, Index k) {
  const MatrixXd cc = c.size() ? c : MatrixXd::Identity(log.states.rows(), log.states.rows());
  return (log.references.col(k) - cc * log.states.col(k)).cwiseAbs().maxCoeff();
}

/// Counts of a run. A fault is recovered at the first step k ≥ end() with ok(k) and the
/// tracking error ≤ error_bound; it must happen within `window` steps (k − end() < window).
/// `must_fail(fault, j)`: whether step j of the fault (0-based) must report ok == false.
template <typename MustFail>
Counts count(const ClosedLoopLog& log, const std::vector<StepAudit>& audit,
             const std::vector<Fault>& faults, const VectorXd& lower, const VectorXd& upper,
             const MatrixXd& c, double error_bound, Index window, MustFail must_fail,
             std::vector<Index>* recovery = nullptr) {
  Counts n;
  n.steps = log.steps();
  n.completed = log.completed;
  for (Index k = 0; k < n.steps; ++k) {
    const StepAudit& a = audit[std::size_t(k)];
    const Fault* f = active_fault(faults, k);
    if (!log.ok[std::size_t(k)]) {
      ++n.fallbacks;
      if (f) ++n.fallbacks_on_fault_steps;
    }
    if (a.threw) ++n.crashes;
    if (!a.threw && !a.finite) ++n.nan_inputs;
    if (!a.threw && a.finite && !a.in_bounds) ++n.bound_violations;
    const auto u = log.inputs.col(k).array();
    if (!log.inputs.col(k).allFinite() || (u < lower.array()).any() || (u > upper.array()).any())
      ++n.applied_bound_violations;
    if (f) {
      ++n.fault_steps[std::size_t(f->kind)];
      if (must_fail(*f, k - f->start) && (log.ok[std::size_t(k)] || a.status.empty()))
        ++n.faults_not_reported;
    }
  }
  for (const Fault& f : faults) {
    ++n.faults[std::size_t(f.kind)];
    Index steps_to_recover = window, steps_to_ok = window;
    for (Index k = f.end(); k < std::min(n.steps, f.end() + window); ++k)
      if (log.ok[std::size_t(k)]) {
        steps_to_ok = std::min(steps_to_ok, k - f.end());
        if (tracking_error(log, c, k) <= error_bound) {
          steps_to_recover = k - f.end();
          break;
        }
      }
    n.status_recovery_max = std::max(n.status_recovery_max, steps_to_ok);
    if (recovery) recovery->push_back(steps_to_recover);
    if (steps_to_recover >= window) ++n.not_recovered;
    n.recovery_max = std::max(n.recovery_max, steps_to_recover);
  }
  return n;
}

/// Prints the counts as a table (one line per figure), under `title`.
inline void print(std::ostream& os, const std::string& title, const Counts& n) {
  os << "== " << title << " ==\n";
  os << "steps                      " << n.steps << (n.completed ? "" : " (stopped early)") << "\n";
  Index total = 0, total_steps = 0;
  for (int i = 0; i < kKinds; ++i) {
    if (n.faults[std::size_t(i)] == 0) continue;
    total += n.faults[std::size_t(i)];
    total_steps += n.fault_steps[std::size_t(i)];
    os << "  fault " << std::left << std::setw(36) << to_string(Kind(i)) << std::right
       << n.faults[std::size_t(i)] << " faults, " << n.fault_steps[std::size_t(i)] << " steps\n";
  }
  os << "faults injected            " << total << " (" << total_steps << " steps)\n";
  os << "fallbacks (ok == false)    " << n.fallbacks << " (" << n.fallbacks_on_fault_steps
     << " on fault steps)\n";
  os << "fault steps not reported   " << n.faults_not_reported << "\n";
  os << "NaN/Inf inputs             " << n.nan_inputs << "\n";
  os << "bound violations           " << n.bound_violations
     << " (applied: " << n.applied_bound_violations << ")\n";
  os << "crashes (throws)           " << n.crashes << "\n";
  os << "not recovered              " << n.not_recovered << "\n";
  os << "steps until ok again, max  " << n.status_recovery_max << "\n";
  os << "recovery steps max         " << n.recovery_max
     << " (ok and tracking error under the bound)\n";
}

/// One line per fault: its steps' status texts, the tracking errors from its start to 10 steps
/// after its end ('|' marks the end, '!' a step with ok == false), and the recovery steps.
/// \param output_matrix C of the tracking error (empty: C = I).
inline void print_faults(std::ostream& os, const ClosedLoopLog& log,
                         const std::vector<Fault>& faults, const std::vector<Index>& recovery,
                         const MatrixXd& output_matrix) {
  const Index steps = log.steps();
  for (std::size_t i = 0; i < faults.size(); ++i) {
    const Fault& f = faults[i];
    os << "  step " << f.start << " +" << f.length << " " << to_string(f.kind) << ": ";
    for (Index k = f.start; k < std::min(steps, f.end()); ++k)
      os << "[" << log.status[std::size_t(k)] << "] ";
    os << "errors after:";
    for (Index k = f.start; k < std::min(steps, f.end() + 10); ++k)
      os << " " << (k == f.end() ? "| " : "") << tracking_error(log, output_matrix, k)
         << (log.ok[std::size_t(k)] ? "" : "!");
    os << " recovered after " << recovery[i] << "\n";
  }
}

/// The plan shifted by one step (30), the last column repeated.
inline MatrixXd shifted(const MatrixXd& plan) {
  MatrixXd s = plan;
  shift_plan(s);
  return s;
}

/// The measured state as a faulty sensor hands it over at step k (nan_state, inf_state,
/// huge_state; otherwise x itself).
inline VectorXd measured(const Fault* f, Index k, const VectorXd& x) {
  VectorXd y = x;
  if (!f) return y;
  const Index entry = (k * 7 + f->start) % x.size();
  if (f->kind == Kind::nan_state) y[entry] = std::numeric_limits<double>::quiet_NaN();
  if (f->kind == Kind::inf_state)
    y[entry] = (k % 2 ? -1 : 1) * std::numeric_limits<double>::infinity();
  if (f->kind == Kind::huge_state) y.setConstant(1e200);
  return y;
}

/// Whether step j (0-based) of fault f must report ok == false: every step of every kind but
/// a reference jump (a valid, if absurd, reference) and the feasible tightened steps of
/// infeasible_bound (only its last step, the empty box, must fail).
inline bool must_fail(const Fault& f, Index j) {
  switch (f.kind) {
    case Kind::reference_jump:
      return false;
    case Kind::infeasible_bound:
      return j == f.length - 1;
    default:
      return true;
  }
}

/// The GP faults, through a MomentSource that decorates the system's own MomentEvaluator:
/// installed with `system.set_moment_source(fault.source())` before the controllers are built
/// on the system. While `active` is gp_failure the moments of every stage fail (as an
/// evaluator's numerical_failure); while it is gp_not_psd they come back with Σz replaced by
/// −(Σz + I), finite but with negative variances, so that the propagated Σx+ is indefinite.
/// Otherwise (and whenever the evaluator itself fails) the evaluator's result is passed on
/// unchanged.
struct MomentFault {
  const Kind* active = nullptr;  ///< null: no GP fault

  /// The factory to install on the controllers' system: every propagator built on it gets a
  /// decorator of its own that reads `active` (this MomentFault must outlive them).
  MomentSourceFactory source() {
    return [this](const GpModel& gp, Noise noise) -> std::unique_ptr<MomentSource> {
      return std::make_unique<Decorator>(gp, noise, *this);
    };
  }

 private:
  class Decorator : public MomentSource {
   public:
    Decorator(const GpModel& gp, Noise noise, const MomentFault& fault)
        : evaluator_(gp, noise), fault_(fault) {}
    MomentStatus evaluate(MomentMethod method, const Eigen::Ref<const VectorXd>& mean,
                          const Eigen::Ref<const MatrixXd>& cov, Moments& out) override {
      const MomentStatus status = evaluator_.evaluate(method, mean, cov, out);
      if (status != MomentStatus::success || !fault_.active) return status;
      if (*fault_.active == Kind::gp_failure) return MomentStatus::numerical_failure;
      if (*fault_.active == Kind::gp_not_psd) {
        out.cov = -out.cov;
        out.cov.diagonal().array() -= 1.0;
      }
      return status;
    }

   private:
    MomentEvaluator evaluator_;
    const MomentFault& fault_;
  };
};

/// Switches `moment_fault` on for a GP fault (gp_failure, gp_not_psd), off otherwise.
/// \throws std::logic_error if a GP fault is active and there is no MomentFault.
inline void switch_moment_fault(MomentFault* moment_fault, const Fault* f) {
  const bool gp_fault = f && (f->kind == Kind::gp_failure || f->kind == Kind::gp_not_psd);
  if (gp_fault && !moment_fault)
    throw std::logic_error("a GP fault is scheduled without a MomentFault");
  if (moment_fault) moment_fault->active = gp_fault ? &f->kind : nullptr;
}

/// LPV-MPC under the LPV faults: qp_iteration_limit runs the step on `qp_limited` (the same
/// problem with a small LpvSettings::qp.max_iterations), gp_failure and gp_not_psd switch
/// `moment_fault` (its source installed on the problem's system), the state faults corrupt the
/// measurement, reference_jump replaces the window by `jump`, infeasible_bound halves the
/// input box [−b, b] of `problem` at every step and makes it empty (u ≤ −b/2 and u ≥ b/2 per
/// entry) at its last step. When the loop switches controllers the last plan, shifted, is
/// handed over (set_plan): what one controller would have started from. `problem` must be the
/// one `main` and `qp_limited` were built on, with the box input constraints [−bound, bound]
/// at `probability`.
struct LpvFaultController {
  LpvFaultController(LpvMpc& main_, LpvMpc& qp_limited_, MpcProblem& problem_, double bound_,
                     double probability_, double jump_, const std::vector<Fault>& faults_,
                     MomentFault* moment_fault_ = nullptr)
      : main(main_),
        qp_limited(qp_limited_),
        problem(problem_),
        bound(bound_),
        probability(probability_),
        jump(jump_),
        faults(faults_),
        moment_fault(moment_fault_) {}

  LpvMpc& main;
  LpvMpc& qp_limited;
  MpcProblem& problem;
  double bound, probability, jump;
  const std::vector<Fault>& faults;
  MomentFault* moment_fault;       ///< needed when gp_failure or gp_not_psd is scheduled
  Index tightened_violations = 0;  ///< ok steps whose input left a tightened box

  ControllerOutput operator()(Index k, const VectorXd& x, const MatrixXd& w) {
    const Fault* f = active_fault(faults, k);
    const Index nu = problem.system().input_dim();
    LpvMpc* c = &main;
    double tightened = bound;
    if (f && f->kind == Kind::qp_iteration_limit) c = &qp_limited;
    switch_moment_fault(moment_fault, f);
    if (f && f->kind == Kind::infeasible_bound) {
      const Index j = k - f->start;
      tightened = bound * std::pow(0.5, double(j + 1));
      if (j < f->length - 1) {
        problem.set_input_constraints(
            Polytope::box(VectorXd::Constant(nu, -tightened), VectorXd::Constant(nu, tightened)),
            probability);
      } else {
        Polytope empty = Polytope::box(VectorXd::Constant(nu, -1), VectorXd::Constant(nu, 1));
        empty.bounds.setConstant(-tightened);  // u_i ≤ −b' and −u_i ≤ −b'
        problem.set_input_constraints(empty, probability);
        tightened = -1;
      }
      box_changed_ = true;
    } else if (box_changed_) {
      problem.set_input_constraints(
          Polytope::box(VectorXd::Constant(nu, -bound), VectorXd::Constant(nu, bound)),
          probability);
      box_changed_ = false;
    }
    if (c != previous_ && last_plan_.size()) c->set_plan(shifted(last_plan_));
    const MatrixXd window =
        f && f->kind == Kind::reference_jump ? MatrixXd::Constant(w.rows(), w.cols(), jump) : w;
    const LpvResult& r = c->step(measured(f, k, x), window);
    previous_ = c;
    last_plan_ = r.plan;
    ControllerOutput o = controller_output(r);
    if (o.ok && tightened > 0 && o.input.cwiseAbs().maxCoeff() > tightened * (1 + 1e-9))
      ++tightened_violations;
    return o;
  }

 private:
  LpvMpc* previous_ = &main;
  MatrixXd last_plan_;
  bool box_changed_ = false;
};

/// NMPC (Ipopt) under the NMPC faults: ipopt_failure runs the step on `stopped` (the same
/// problem, NmpcSettings::max_iterations = 1), gp_failure and gp_not_psd switch
/// `moment_fault` (its source installed on the problem's system), the state faults corrupt the
/// measurement. On a switch the last plan, shifted, is handed over (set_initial_plan).
class NmpcFaultController {
 public:
  NmpcFaultController(NmpcController& main, NmpcController& stopped,
                      const std::vector<Fault>& faults, MomentFault* moment_fault = nullptr)
      : main_(main), stopped_(stopped), faults_(faults), moment_fault_(moment_fault) {}

  ControllerOutput operator()(Index k, const VectorXd& x, const MatrixXd& w) {
    const Fault* f = active_fault(faults_, k);
    NmpcController* c = f && f->kind == Kind::ipopt_failure ? &stopped_ : &main_;
    switch_moment_fault(moment_fault_, f);
    if (c != previous_ && last_plan_.size()) c->set_initial_plan(shifted(last_plan_));
    const NmpcResult r = c->step(measured(f, k, x), w);
    previous_ = c;
    last_plan_ = r.plan;
    return controller_output(r);
  }

 private:
  NmpcController& main_;
  NmpcController& stopped_;
  const std::vector<Fault>& faults_;
  MomentFault* moment_fault_;
  NmpcController* previous_ = &main_;
  MatrixXd last_plan_;
};

/// The model with every output's signal std, noise std and targets scaled by the factor that
/// makes its signal std `signal_std`. At 1e150 the model is valid (finite factorisation) and
/// its moments succeed, with outputs of order 1e150; from about 1.4e154 on σg² overflows and
/// the GpOutput constructor refuses it.
template <typename Model>
Model scaled_model(const Model& m, double signal_std) {
  std::vector<typename Model::Output> outputs;
  for (const auto& o : m.outputs()) {
    auto h = o.hyperparameters();
    const double factor = signal_std / h.signal_std;
    h.signal_std = signal_std;
    h.noise_std *= factor;
    outputs.emplace_back(h, o.inputs(), VectorXd(factor * o.targets()), o.scaling());
  }
  return Model(std::move(outputs));
}

}  // namespace gpmpc::examples::fault
