// NominalDynamics from Python callables, GpSystem and MpcProblem.
#include <pybind11/functional.h>
#include <pybind11/stl.h>

#include <cmath>
#include <limits>

#include "common.hpp"
#include "gpmpc/mpc/problem.hpp"

namespace gpmpc::python {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// f(x, u) → x+ and jac(x, u) → [∂f/∂x ∂f/∂u] of Python, called with the GIL held (every
// binding that runs them keeps it). A callback that raises, or returns the wrong shape, leaves
// its exception pending (CallbackError) and hands C++ NaN, which a control step reports as a
// failed propagation; the binding then raises the exception.
class PythonDynamics {
 public:
  PythonDynamics(Index nx, Index nu, py::function f, py::object jacobian)
      : nx_(nx), nu_(nu), f_(std::move(f)), jacobian_(std::move(jacobian)) {
    w_.resize(nx + nu);
    x_.resize(nx);
    u_.resize(nu);
    plus_.resize(nx);
    minus_.resize(nx);
  }

  bool has_jacobian() const { return !jacobian_.is_none(); }

  void value(const VectorXd& x, const VectorXd& u, VectorXd& x_next) const {
    if (CallbackError::pending() || !call_f(x, u, x_next)) x_next.setConstant(kNaN);
  }

  void jacobian(const VectorXd& x, const VectorXd& u, MatrixXd& jacobian) const {
    if (CallbackError::pending()) {
      jacobian.setConstant(kNaN);
    } else if (has_jacobian()) {
      if (!call_jacobian(x, u, jacobian)) jacobian.setConstant(kNaN);
    } else {
      central_differences(x, u, jacobian);
    }
  }

 private:
  bool call_f(const VectorXd& x, const VectorXd& u, VectorXd& x_next) const {
    try {
      const py::object result = f_(copy_to_array(x), copy_to_array(u));
      return read_vector_result(result, nx_, "f(x, u)", x_next);
    } catch (py::error_already_set& error) {
      CallbackError::store(error);
      return false;
    }
  }

  bool call_jacobian(const VectorXd& x, const VectorXd& u, MatrixXd& jacobian) const {
    try {
      const py::object result = jacobian_(copy_to_array(x), copy_to_array(u));
      return read_matrix_result(result, nx_, nx_ + nu_, "jac(x, u)", jacobian);
    } catch (py::error_already_set& error) {
      CallbackError::store(error);
      return false;
    }
  }

  // Column k by (f(w + h e_k) − f(w − h e_k)) / 2h with h = ε^⅓ max(1, |w_k|): the step
  // that balances the O(h²) truncation against the O(ε/h) rounding.
  void central_differences(const VectorXd& x, const VectorXd& u, MatrixXd& jacobian) const {
    const double cbrt_eps = std::cbrt(std::numeric_limits<double>::epsilon());
    w_ << x, u;
    for (Index k = 0; k < nx_ + nu_; ++k) {
      const double h = cbrt_eps * std::max(1.0, std::abs(w_[k]));
      for (const double sign : {1.0, -1.0}) {
        x_ = w_.head(nx_);
        u_ = w_.tail(nu_);
        (k < nx_ ? x_[k] : u_[k - nx_]) += sign * h;
        value(x_, u_, sign > 0 ? plus_ : minus_);
      }
      jacobian.col(k) = (plus_ - minus_) / (2 * h);
    }
  }

  Index nx_, nu_;
  py::function f_;
  py::object jacobian_;  // None: central differences of f
  mutable VectorXd w_, x_, u_, plus_, minus_;
};

// NominalDynamics's generic function: f in double from Python; the AD scalars (the NMPC's,
// which Python does not offer) have no Python code to differentiate.
struct PythonFunction {
  std::shared_ptr<const PythonDynamics> dynamics;
  void operator()(const VectorXd& x, const VectorXd& u, VectorXd& x_next) const {
    dynamics->value(x, u, x_next);
  }
  template <typename Scalar>
  void operator()(const VectorX<Scalar>&, const VectorX<Scalar>&, VectorX<Scalar>&) const {
    throw std::logic_error(
        "NominalDynamics from Python callables has no automatic derivatives (the NMPC needs f "
        "compiled in C++)");
  }
};

NominalDynamics make_dynamics(Index nx, Index nu, py::function f, py::object jacobian) {
  if (!jacobian.is_none() && !PyCallable_Check(jacobian.ptr()))
    throw py::type_error("jac must be callable or None");
  auto python = std::make_shared<const PythonDynamics>(nx, nu, std::move(f), std::move(jacobian));
  NominalDynamics dynamics(nx, nu, PythonFunction{python});
  // Set in every case: the Jet path (automatic differentiation) cannot run Python code.
  dynamics.set_jacobian([python](const VectorXd& x, const VectorXd& u, MatrixXd& jacobian) {
    python->jacobian(x, u, jacobian);
  });
  return dynamics;
}

// The state and input of a linearisation call from Python.
std::pair<VectorXd, VectorXd> state_and_input(const NominalDynamics& d, const Array& x,
                                              const Array& u) {
  return {to_vector(x, "x", d.state_dim()), to_vector(u, "u", d.input_dim())};
}

Polytope make_polytope(const Array& normals, const Array& bounds) {
  Polytope p{to_matrix(normals, "normals"), VectorXd()};
  p.bounds = to_vector(bounds, "bounds", p.normals.rows());
  if (!p.normals.allFinite()) throw py::value_error("normals contain NaN or Inf");
  if (p.bounds.hasNaN()) throw py::value_error("bounds contain NaN");
  return p;
}

}  // namespace

void bind_dynamics(py::module_& m) {
  py::class_<NominalDynamics>(m, "NominalDynamics", R"doc(
The known nominal model x+ = f(x, u) from Python callables.

f(x, u) gets two float64 arrays (nx and nu entries, fresh copies) and returns the nx entries
of x+ (an array, a list or a tuple). jac(x, u), optional, returns the nx x (nx + nu) Jacobian
[df/dx df/du]; without it the Jacobian comes from central differences of f (2 (nx + nu)
calls of f). An exception raised by f or jac propagates out of the call that ran it (a
control step: LpvMpc.step), and the controller stays usable. These dynamics have no automatic
derivatives, so the NMPC is not offered for them (docs/python.md).)doc")
      .def(py::init(&make_dynamics), py::arg("nx"), py::arg("nu"), py::arg("f"),
           py::arg("jac") = py::none())
      .def_property_readonly("state_dim", &NominalDynamics::state_dim, "nx")
      .def_property_readonly("input_dim", &NominalDynamics::input_dim, "nu")
      .def(
          "evaluate",
          [](const NominalDynamics& d, const Array& x, const Array& u) {
            const auto point = state_and_input(d, x, u);
            VectorXd next(d.state_dim());
            with_callbacks([&] { d.evaluate(point.first, point.second, next); });
            return next;
          },
          py::arg("x"), py::arg("u"), "f(x, u).")
      .def(
          "linearize",
          [](const NominalDynamics& d, const Array& x, const Array& u) {
            const auto point = state_and_input(d, x, u);
            VectorXd next(d.state_dim());
            MatrixXd jacobian(d.state_dim(), d.state_dim() + d.input_dim());
            NominalLinearization linearization(d);
            with_callbacks(
                [&] { linearization.linearize(point.first, point.second, next, jacobian); });
            return py::make_tuple(next, jacobian);
          },
          py::arg("x"), py::arg("u"),
          "(f(x, u), [df/dx df/du]) as the controllers see them (jac, or central differences).");

  py::class_<Polytope>(m, "Polytope", "The polytope {v : normals @ v <= bounds}.")
      .def(py::init(&make_polytope), py::arg("normals"), py::arg("bounds"))
      .def_static(
          "box",
          [](const Array& lower, const Array& upper) {
            return Polytope::box(to_vector(lower, "lower"), to_vector(upper, "upper"));
          },
          py::arg("lower"), py::arg("upper"), "lower <= v <= upper (infinite sides: no row).")
      .def_readonly("normals", &Polytope::normals)
      .def_readonly("bounds", &Polytope::bounds);

  py::class_<GpSystem>(m, "GpSystem", R"doc(
The GP-augmented prediction model x+ = f(x, u) + Bd g(S w) + v, w = (x, u), y = C x.

GpSystem(dynamics) has no learned term; GpSystem(dynamics, gp, bd, selection) adds the model
gp (nz outputs on D inputs) through Bd (nx x nz) at the GP input S w (S: D x (nx + nu)).)doc")
      .def(py::init<NominalDynamics>(), py::arg("dynamics"))
      .def(py::init([](NominalDynamics dynamics, std::shared_ptr<GpModel> gp, const Array& bd,
                       const Array& selection) {
             return GpSystem(std::move(dynamics), std::move(gp), to_matrix(bd, "bd"),
                             to_matrix(selection, "selection"));
           }),
           py::arg("dynamics"), py::arg("gp"), py::arg("bd"), py::arg("selection"))
      .def(
          "set_output_matrix",
          [](GpSystem& s, const Array& c) -> GpSystem& {
            return s.set_output_matrix(to_matrix(c, "C"));
          },
          py::arg("C"), py::return_value_policy::reference_internal, "C, ny x nx.")
      .def(
          "set_feedback_gain",
          [](GpSystem& s, const Array& k) -> GpSystem& {
            return s.set_feedback_gain(to_matrix(k, "K"));
          },
          py::arg("K"), py::return_value_policy::reference_internal,
          "K, nu x nx: the ancillary feedback u = mu_u - K (x - mu_x).")
      .def(
          "set_process_noise",
          [](GpSystem& s, const Array& cov) -> GpSystem& {
            return s.set_process_noise(to_matrix(cov, "cov"));
          },
          py::arg("cov"), py::return_value_policy::reference_internal,
          "Sigma_v, nx x nx symmetric PSD, added at every step.")
      .def(
          "set_gp_noise",
          [](GpSystem& s, bool include) -> GpSystem& {
            return s.set_gp_noise(include ? Noise::include : Noise::exclude);
          },
          py::arg("include"), py::return_value_policy::reference_internal,
          "Whether the GP outputs' noise variances enter the propagated covariance.")
      .def_property_readonly("state_dim", &GpSystem::state_dim, "nx")
      .def_property_readonly("input_dim", &GpSystem::input_dim, "nu")
      .def_property_readonly("output_dim", &GpSystem::output_dim, "ny")
      .def_property_readonly("has_gp", &GpSystem::has_gp)
      .def_property_readonly("output_matrix", &GpSystem::output_matrix, "C")
      .def_property_readonly("feedback_gain", &GpSystem::feedback_gain, "K");

  py::class_<MpcProblem>(m, "MpcProblem", R"doc(
The GP-MPC problem over a horizon Np: expected tracking cost (20) with weights Q (ny x ny) and
R (nu x nu), and chance constraints on the states and inputs tightened as in (21). Keeps a
reference to its system (kept alive). Configure it before building a controller on it.)doc")
      .def(py::init<const GpSystem&, Index>(), py::arg("system"), py::arg("horizon"),
           py::keep_alive<1, 2>())
      .def(
          "set_weights",
          [](MpcProblem& p, const Array& q, const Array& r) -> MpcProblem& {
            return p.set_weights(to_matrix(q, "Q"), to_matrix(r, "R"));
          },
          py::arg("Q"), py::arg("R"), py::return_value_policy::reference_internal)
      .def("set_variance_cost", &MpcProblem::set_variance_cost, py::arg("include"),
           py::return_value_policy::reference_internal,
           "Whether the cost has the variance trace terms of (20) (default: yes).")
      .def(
          "set_state_constraints",
          [](MpcProblem& p, Polytope polytope, double probability,
             const std::optional<std::pair<double, double>>& soft) -> MpcProblem& {
            if (!soft) return p.set_state_constraints(std::move(polytope), probability);
            const Index rows = polytope.rows();
            return p.set_state_constraints(std::move(polytope), probability,
                                           SoftPenalty::uniform(rows, soft->first, soft->second));
          },
          py::arg("polytope"), py::arg("probability"), py::arg("soft") = py::none(),
          py::return_value_policy::reference_internal,
          "P(polytope holds for x(i)) >= probability, i = 1..Np; soft=(linear, quadratic) makes "
          "every row soft with that exact penalty.")
      .def("set_input_constraints", &MpcProblem::set_input_constraints, py::arg("polytope"),
           py::arg("probability"), py::return_value_policy::reference_internal,
           "P(polytope holds for u(i)) >= probability, i = 0..Np-1.")
      .def(
          "set_input_rate_limits",
          [](MpcProblem& p, const Array& delta) -> MpcProblem& {
            return p.set_input_rate_limits(to_vector(delta, "delta", p.system().input_dim()));
          },
          py::arg("delta"), py::return_value_policy::reference_internal,
          "|mu_u(i+1) - mu_u(i)| <= delta and |u(k) - u(k-1)| <= delta (nu entries >= 0, inf: "
          "unlimited); LpvMpc keeps u(k-1) (LpvMpc.set_previous_input sets it).")
      .def_property_readonly("horizon", &MpcProblem::horizon, "Np")
      .def_property_readonly("system", &MpcProblem::system,
                             py::return_value_policy::reference_internal);
}

}  // namespace gpmpc::python
