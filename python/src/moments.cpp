// MomentEvaluator: the moments of the GP at an uncertain input, eq. (9)–(10).
#include "common.hpp"
#include "gpmpc/moments/evaluator.hpp"
#include "settings.hpp"

namespace gpmpc::python {
namespace {

// One evaluation's moments and its status.
struct MomentResult {
  Moments moments;
  MomentStatus status = MomentStatus::success;
};

// The evaluator with the model it refers to, and the buffers of arguments that are not in
// Eigen's layout.
class PyMomentEvaluator {
 public:
  PyMomentEvaluator(std::shared_ptr<GpModel> model, bool noise)
      : model_(std::move(model)), evaluator_(*model_, noise ? Noise::include : Noise::exclude) {}

  MomentResult& evaluate(MomentMethod method, const Array& mean, const Array& cov,
                         MomentResult& out) {
    const Index d = evaluator_.input_dim();
    const VectorView mu = vector_view(mean, "mean", d, mean_buffer_);
    const MatrixView sigma = matrix_view(cov, "cov", d, d, cov_buffer_);
    out.status = evaluator_.evaluate(method, mu, sigma, out.moments);
    return out;
  }

  MomentResult make_result() const { return {evaluator_.make_result(), MomentStatus::success}; }
  const std::shared_ptr<GpModel>& model() const { return model_; }
  bool noise() const { return evaluator_.noise() == Noise::include; }

 private:
  std::shared_ptr<GpModel> model_;
  MomentEvaluator evaluator_;
  VectorXd mean_buffer_;
  MatrixXd cov_buffer_;
};

}  // namespace

template <>
MomentMethod from_python<MomentMethod>(const py::handle& value) {
  if (!py::isinstance<py::str>(value)) return value.cast<MomentMethod>();
  const std::string name = py::str(value);
  if (name == "exact") return MomentMethod::exact;
  if (name == "taylor") return MomentMethod::taylor;
  if (name == "mean") return MomentMethod::mean_equivalent;
  throw py::value_error("unknown moment method '" + name +
                        "' (expected 'exact', 'taylor' or 'mean')");
}

void bind_moments(py::module_& m) {
  py::enum_<MomentMethod>(m, "MomentMethod",
                          "How the moments at an uncertain input are approximated; a string "
                          "'exact', 'taylor' or 'mean' converts to it.")
      .value("exact", MomentMethod::exact, "Exact moment matching for the SE kernel, (10).")
      .value("taylor", MomentMethod::taylor, "First-order Taylor, (9).")
      .value("mean", MomentMethod::mean_equivalent, "Mean equivalence: the posterior at the mean.");

  py::enum_<MomentStatus>(m, "MomentStatus", "Outcome of a moment evaluation.")
      .value("success", MomentStatus::success)
      .value("input_not_finite", MomentStatus::input_not_finite)
      .value("covariance_not_symmetric", MomentStatus::covariance_not_symmetric)
      .value("covariance_not_psd", MomentStatus::covariance_not_psd)
      .value("numerical_failure", MomentStatus::numerical_failure)
      .value("inaccurate", MomentStatus::inaccurate);

  py::class_<MomentResult>(m, "Moments", R"doc(
The moments of z = g(w) at w ~ N(mean, cov): arrays that view this object's storage (an
evaluation with out=this object overwrites them). On a status other than success they are
zero (not for inaccurate, which holds the moments).)doc")
      .def_property_readonly(
          "mean", [](const MomentResult& r) -> const VectorXd& { return r.moments.mean; },
          py::return_value_policy::reference_internal, "E[z], nz.")
      .def_property_readonly(
          "cov", [](const MomentResult& r) -> const MatrixXd& { return r.moments.cov; },
          py::return_value_policy::reference_internal, "Cov(z), nz x nz.")
      .def_property_readonly(
          "cross_cov", [](const MomentResult& r) -> const MatrixXd& { return r.moments.cross_cov; },
          py::return_value_policy::reference_internal, "Cov(w, z), D x nz.")
      .def_property_readonly(
          "cross_gain",
          [](const MomentResult& r) -> const MatrixXd& { return r.moments.cross_gain; },
          py::return_value_policy::reference_internal,
          "G, D x nz, with Cov(w, z) = cov @ G (for exact moments: the gradient of E[z] in the "
          "mean, transposed).")
      .def_property_readonly(
          "variance_error_bound",
          [](const MomentResult& r) -> const VectorXd& { return r.moments.variance_error_bound; },
          py::return_value_policy::reference_internal,
          "Exact moments: a bound of the rounding of each variance beyond the point "
          "posterior's, nz (0 for the other methods).")
      .def_readonly("status", &MomentResult::status,
                    "success; inaccurate (the moments, but not resolved in double precision); "
                    "or why the input was rejected.")
      .def("__repr__", [](const MomentResult& r) {
        return std::string("<gpmpc.Moments: ") + to_string(r.status) +
               ", nz = " + std::to_string(r.moments.mean.size()) + ">";
      });

  py::class_<PyMomentEvaluator>(m, "MomentEvaluator", R"doc(
Moments of the model's outputs z = g(w) at an uncertain input w ~ N(mean, cov), by exact
moment matching (10), first-order Taylor (9) or mean equivalence (docs/conventions.md).
noise=True adds every output's noise variance to the diagonal of cov. Sized at
construction: evaluate() does not allocate in C++ (it returns a new Moments unless out= is
given).)doc")
      .def(py::init<std::shared_ptr<GpModel>, bool>(), py::arg("model"), py::arg("noise") = false)
      .def(
          "evaluate",
          [](PyMomentEvaluator& e, const py::object& method_name, const Array& mean,
             const Array& cov, const py::object& out) -> py::object {
            const MomentMethod method = from_python<MomentMethod>(method_name);
            if (out.is_none()) {
              MomentResult r = e.make_result();
              e.evaluate(method, mean, cov, r);
              return py::cast(std::move(r));
            }
            e.evaluate(method, mean, cov, out.cast<MomentResult&>());
            return out;
          },
          py::arg("method"), py::arg("mean"), py::arg("cov"), py::arg("out") = py::none(),
          R"doc(
The moments by method ('exact', 'taylor' or 'mean') at mean (D) and cov (D x D, symmetric
positive semi-definite). Returns a Moments (out, if given). An input that is not finite,
symmetric or PSD is a status, not an exception; wrong sizes raise ValueError.)doc")
      .def("make_result", &PyMomentEvaluator::make_result,
           "A Moments sized for this model, to pass as out=.")
      .def_property_readonly("model", &PyMomentEvaluator::model)
      .def_property_readonly("noise", &PyMomentEvaluator::noise);
}

}  // namespace gpmpc::python
