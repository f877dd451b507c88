/// \file
/// What every translation unit of the Python module shares: numpy arguments as Eigen views,
/// the Python exceptions raised inside callbacks that C++ must not see unwind, and the
/// declarations of the per-component binding functions (one translation unit each, so that
/// the module compiles in parallel).
#pragma once

#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <optional>
#include <string>
#include <type_traits>

#include "gpmpc/fwd.hpp"

namespace gpmpc {
class Controller;
}

namespace gpmpc::python {

namespace py = pybind11;

/// A float64 numpy array, or anything numpy converts to one (a list, an int array: converted
/// once, which copies). A float64 array is taken as it is, whatever its strides.
using Array = py::array_t<double, py::array::forcecast>;

/// A read-only view of a matrix argument in Eigen's column-major layout.
using MatrixView = Eigen::Map<const MatrixXd, 0, Eigen::OuterStride<>>;
/// A read-only view of a vector argument with unit stride.
using VectorView = Eigen::Map<const VectorXd>;

/// The shape of `a` as text, e.g. "(2, 3)".
std::string shape_text(const py::array& a);

/// The matrix `a` (rows × cols, each -1 for any): the array's own memory if it is
/// Fortran-ordered (column-major) float64, else a copy into `buffer`, which reallocates only
/// when the size changes. So the hot calls (a control step, a moment evaluation, a QP solve)
/// read their arguments in place or copy them into storage kept between calls.
/// \throws py::value_error naming `name` if `a` is not 2-D of that shape (a 1-D array is one
///         column when cols is 1).
MatrixView matrix_view(const Array& a, const char* name, Index rows, Index cols, MatrixXd& buffer);

/// The vector `a` (`size` entries, -1 for any; a 1-D array, or 2-D with one row or column):
/// the array's own memory when its entries are contiguous, else a copy into `buffer`.
/// \throws py::value_error naming `name` on another shape.
VectorView vector_view(const Array& a, const char* name, Index size, VectorXd& buffer);

/// An owned copy of a matrix argument (setup-time calls: constructors and setters).
MatrixXd to_matrix(const Array& a, const char* name, Index rows = -1, Index cols = -1);
/// An owned copy of a vector argument (setup-time calls).
VectorXd to_vector(const Array& a, const char* name, Index size = -1);

/// A Python exception raised in a user callback (dynamics, Jacobian, plant, controller) while
/// C++ code that reports failures as statuses is running (a control step, a closed loop): the
/// callback stores it and hands C++ NaN, which the C++ side meets as a failed step, and the
/// binding raises it when control returns to Python. While one is pending, the callbacks do
/// not call Python again. One slot per thread: one C++ call at a time runs on a thread.
class CallbackError {
 public:
  /// Whether an exception is waiting to be raised.
  static bool pending();
  /// Keeps the exception being handled (the first one wins).
  static void store(py::error_already_set& error);
  /// Keeps a ValueError with `message` (a callback that returned the wrong shape).
  static void store_value_error(const std::string& message);
  /// Raises the pending exception, if any, and clears the slot.
  static void raise_if_pending();
};

/// Runs `body` (C++ code that may call Python callbacks) and raises the callback exception
/// it left pending, also when `body` then threw a C++ exception (the callback's NaN may have
/// caused it; the Python exception is the cause the user needs to see).
template <typename Body>
decltype(auto) with_callbacks(Body&& body) {
  try {
    if constexpr (std::is_void_v<decltype(body())>) {
      body();
      CallbackError::raise_if_pending();
    } else {
      decltype(auto) result = body();
      CallbackError::raise_if_pending();
      return result;
    }
  } catch (...) {
    CallbackError::raise_if_pending();
    throw;
  }
}

/// Reads a callback's return value (array-like, `size` entries) into `out`; false, with a
/// pending ValueError naming `what`, on another shape or a non-number.
bool read_vector_result(const py::handle& value, Index size, const char* what,
                        Eigen::Ref<VectorXd> out);
/// Reads a callback's matrix result (rows × cols) into `out`; false, with a pending
/// ValueError, on another shape.
bool read_matrix_result(const py::handle& value, Index rows, Index cols, const char* what,
                        Eigen::Ref<MatrixXd> out);

/// A new numpy array holding a copy of `v` (callback arguments: the callee may keep it).
py::array_t<double> copy_to_array(const Eigen::Ref<const VectorXd>& v);

/// The closed-loop Controller that runs the C++ step of `controller` if it is a Python LpvMpc,
/// else empty (defined with LpvMpc, so that the closed loop's translation unit does not
/// compile the controller's headers).
std::optional<Controller> lpv_loop_controller(py::handle controller);
/// The same for a Python NmpcController (with Ipopt only, GPMPC_PYTHON_WITH_NMPC).
std::optional<Controller> nmpc_loop_controller(py::handle controller);

// The components, each bound in its own translation unit.
void bind_models(py::module_& m);
void bind_moments(py::module_& m);
void bind_dynamics(py::module_& m);
void bind_mpc(py::module_& m);
void bind_qp(py::module_& m);
void bind_stage_qp(py::module_& m);
void bind_sim(py::module_& m);
// With Ipopt only (GPMPC_PYTHON_WITH_NMPC): the NMPC and the example systems it runs on.
void bind_nmpc(py::module_& m);
void bind_examples(py::module_& m);

}  // namespace gpmpc::python
