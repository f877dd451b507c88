// The C++ example systems as gpmpc.examples (built with Ipopt only): their setup functions, so
// that Python runs the NMPC (and LpvMpc) on dynamics compiled for the AD scalars. The
// submodule gpmpc._gpmpc.examples.vanderpol is re-exported by gpmpc/examples/vanderpol.py.
#include <pybind11/stl.h>

#include <initializer_list>
#include <memory>
#include <string>

#include "common.hpp"
#include "settings.hpp"
#include "vanderpol/vanderpol.hpp"

namespace gpmpc::python {
namespace {

namespace vdp = examples::vanderpol;

SettingsFields<vdp::Settings> vanderpol_fields() {
  SettingsFields<vdp::Settings> f;
  f.add("sampling_period", &vdp::Settings::sampling_period, "Ts in seconds.")
      .add("horizon", &vdp::Settings::horizon, "Np.")
      .add("steps", &vdp::Settings::steps, "Closed-loop steps (700: 14 s).")
      .add("training_points", &vdp::Settings::training_points)
      .add("noise_variance", &vdp::Settings::noise_variance, "Of the friction samples.")
      .add("seed", &vdp::Settings::seed, "Of the training data.")
      .add("state_weight", &vdp::Settings::state_weight, "q of Q = q I2.")
      .add("input_weight", &vdp::Settings::input_weight, "R.")
      .add("variance_cost", &vdp::Settings::variance_cost,
           "Whether the cost has the trace terms of (20) (off: every controller minimises the "
           "cost the LPV QP does).")
      .add("scheduling_tolerance", &vdp::Settings::scheduling_tolerance, "Algorithm 1's eps_p.")
      .add("max_iterations", &vdp::Settings::max_iterations, "Algorithm 1's nloop.")
      .add("acceleration_iterations", &vdp::Settings::acceleration_iterations,
           "Algorithm 1's nacc.")
      .add("acceleration_tolerance", &vdp::Settings::acceleration_tolerance,
           "Algorithm 1's eps_acc.");
  return f;
}

// The controller names the example's settings functions know, checked here: the C++
// functions take any other name for the last of their rows.
void require_name(const std::string& name, std::initializer_list<const char*> names,
                  const char* function) {
  std::string known;
  for (const char* n : names) {
    if (name == n) return;
    known += (known.empty() ? "" : ", ") + std::string(n);
  }
  throw py::value_error(std::string(function) + ": unknown controller '" + name +
                        "' (choose from " + known + ")");
}

void bind_vanderpol(py::module_& m) {
  py::class_<vdp::Settings> settings(
      m, "Settings", "Everything the example fixes (the paper's 5.2), keyword by keyword.");
  vanderpol_fields().bind(settings);

  m.def("friction", &vdp::friction, py::arg("velocity"),
        "The plant's true friction gd(v) (unknown to the controllers).");
  m.def("plant", &vdp::make_plant, py::arg("ts"),
        "The continuous-time plant (46) under zero-order hold with period ts (a ZohPlant).");
  m.def(
      "reference", [](double t) -> VectorXd { return vdp::reference_at(t); }, py::arg("t"),
      "The reference r(t) = (r1(t), r1'(t)), 2 entries.");
  m.def(
      "training_data",
      [](Index points, double noise_variance, std::uint64_t seed) {
        vdp::TrainingData data = vdp::make_training_data(points, noise_variance, seed);
        return py::make_tuple(std::move(data.velocity), std::move(data.target));
      },
      py::arg("points"), py::arg("noise_variance"), py::arg("seed"),
      "The C++ example's noisy friction samples: (velocity, target), `points` entries each.");
  m.def(
      "fit_friction_model",
      [](const Array& velocity, const Array& target) {
        vdp::TrainingData data{to_vector(velocity, "velocity"), VectorXd()};
        data.target = to_vector(target, "target", data.velocity.size());
        return std::make_shared<GpModel>(vdp::fit_friction_model(data));
      },
      py::arg("velocity"), py::arg("target"),
      "The friction GP on the velocity, fitted as the C++ example fits it (a GpModel).");
  m.def(
      "system",
      [](std::shared_ptr<GpModel> model, double ts) {
        if (!model) throw py::value_error("system: model is None");
        if (!(ts > 0)) throw py::value_error("system: ts must be > 0");
        if (model->input_dim() != 1 || model->output_dim() != 1)
          throw py::value_error("system: the friction model must have 1 input and 1 output");
        return vdp::make_system(std::move(model), ts);
      },
      py::arg("model"), py::arg("ts"), R"doc(
The GP-augmented prediction model (47)-(48) around the friction model (a GpSystem): f, the
explicit Euler step, is compiled in C++ for double and the AD scalars, so both LpvMpc and
NmpcController run on it.)doc");
  m.def("problem", &vdp::make_problem, py::arg("system"), py::arg("settings"),
        py::keep_alive<0, 1>(),
        "The example's MpcProblem: Q = q I2, R, no constraints, trace terms as set.");
  m.def(
      "nmpc_settings",
      [](const vdp::Settings& s, const std::string& name) {
        require_name(name, {"NL-EM", "NL-Taylor"}, "nmpc_settings");
        return vdp::nmpc_settings(s, name);
      },
      py::arg("settings"), py::arg("name"),
      "The NmpcSettings of the example's row 'NL-EM' or 'NL-Taylor'.");
  m.def(
      "lpv_settings",
      [](const vdp::Settings& s, const std::string& name) {
        require_name(name, {"LPV-EM", "LPV-Taylor", "LPV-EM-14", "LPV-EM-RTI"}, "lpv_settings");
        return vdp::lpv_settings(s, name);
      },
      py::arg("settings"), py::arg("name"),
      "The LpvSettings of the example's row 'LPV-EM', 'LPV-Taylor', 'LPV-EM-14' or "
      "'LPV-EM-RTI'.");
}

}  // namespace

void bind_examples(py::module_& m) {
  py::module_ examples = m.def_submodule("examples", "The C++ example systems (gpmpc.examples).");
  py::module_ vanderpol = examples.def_submodule(
      "vanderpol", "The Van der Pol example (the paper's 5.2, examples/vanderpol).");
  bind_vanderpol(vanderpol);
}

}  // namespace gpmpc::python
