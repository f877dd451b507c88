// numpy arguments as Eigen views, callback results and the pending callback exception.
#include "common.hpp"

#include <limits>
#include <optional>

namespace gpmpc::python {
namespace {

// The exception a callback raised, waiting for the binding to raise it (CallbackError).
thread_local std::optional<py::error_already_set> pending_error;

std::string dims_text(Index rows, Index cols) {
  auto one = [](Index n) { return n < 0 ? std::string("any") : std::to_string(n); };
  return "(" + one(rows) + ", " + one(cols) + ")";
}

bool fits(Index actual, Index expected) { return expected < 0 || actual == expected; }

// Whether `value` is a tuple or a list of `size` items.
bool is_sequence_of(const py::handle& value, Index size) {
  return (PyTuple_Check(value.ptr()) || PyList_Check(value.ptr())) &&
         Index(PySequence_Fast_GET_SIZE(value.ptr())) == size;
}

// The items of a tuple or list of out.size() numbers into `out`; false, with the conversion's
// exception pending, at an item that is not a number.
template <typename Out>
bool read_floats(const py::handle& sequence, Out&& out) {
  PyObject** items = PySequence_Fast_ITEMS(sequence.ptr());
  for (Index i = 0; i < out.size(); ++i) {
    const double v = PyFloat_AsDouble(items[i]);
    if (v == -1.0 && PyErr_Occurred()) {
      py::error_already_set error;
      CallbackError::store(error);
      return false;
    }
    out[i] = v;
  }
  return true;
}

}  // namespace

std::string shape_text(const py::array& a) {
  std::string text = "(";
  for (py::ssize_t d = 0; d < a.ndim(); ++d) text += (d ? ", " : "") + std::to_string(a.shape(d));
  return text + (a.ndim() == 1 ? ",)" : ")");
}

MatrixView matrix_view(const Array& a, const char* name, Index rows, Index cols, MatrixXd& buffer) {
  Index r = 0, c = 0, row_stride = 1, col_stride = 1;
  if (a.ndim() == 2) {
    r = a.shape(0);
    c = a.shape(1);
    row_stride = a.strides(0) / Index(sizeof(double));
    col_stride = a.strides(1) / Index(sizeof(double));
  } else if (a.ndim() == 1 && cols == 1) {
    r = a.shape(0);
    c = 1;
    row_stride = a.strides(0) / Index(sizeof(double));
    col_stride = r;
  } else {
    throw py::value_error(std::string(name) + " must be a 2-D array of shape " +
                          dims_text(rows, cols) + ", got shape " + shape_text(a));
  }
  if (!fits(r, rows) || !fits(c, cols))
    throw py::value_error(std::string(name) + " must have shape " + dims_text(rows, cols) +
                          ", got " + shape_text(a));
  const double* data = a.data();
  // Column-major with unit inner stride: Eigen reads the array's memory directly (an array
  // with one column or row has any stride along its length for free).
  const bool column_major = r <= 1 || row_stride == 1;
  const bool strides_usable = c <= 1 || col_stride >= r;
  if (column_major && strides_usable && r > 0 && c > 0)
    return MatrixView(data, r, c, Eigen::OuterStride<>(c > 1 ? col_stride : r));
  if (buffer.rows() != r || buffer.cols() != c) buffer.resize(r, c);
  for (Index j = 0; j < c; ++j)
    for (Index i = 0; i < r; ++i) buffer(i, j) = data[i * row_stride + j * col_stride];
  return MatrixView(buffer.data(), r, c, Eigen::OuterStride<>(r));
}

VectorView vector_view(const Array& a, const char* name, Index size, VectorXd& buffer) {
  Index n = 0, stride = 1;
  if (a.ndim() == 1) {
    n = a.shape(0);
    stride = a.strides(0) / Index(sizeof(double));
  } else if (a.ndim() == 2 && (a.shape(0) == 1 || a.shape(1) == 1)) {
    const bool column = a.shape(1) == 1;
    n = column ? a.shape(0) : a.shape(1);
    stride = a.strides(column ? 0 : 1) / Index(sizeof(double));
  } else {
    throw py::value_error(std::string(name) + " must be a vector of " +
                          (size < 0 ? std::string("any size") : std::to_string(size)) +
                          " entries, got shape " + shape_text(a));
  }
  if (!fits(n, size))
    throw py::value_error(std::string(name) + " must have " + std::to_string(size) +
                          " entries, got shape " + shape_text(a));
  if (stride == 1 || n <= 1) return VectorView(a.data(), n);
  if (buffer.size() != n) buffer.resize(n);
  for (Index i = 0; i < n; ++i) buffer[i] = a.data()[i * stride];
  return VectorView(buffer.data(), n);
}

MatrixXd to_matrix(const Array& a, const char* name, Index rows, Index cols) {
  MatrixXd buffer;
  return matrix_view(a, name, rows, cols, buffer);
}

VectorXd to_vector(const Array& a, const char* name, Index size) {
  VectorXd buffer;
  return vector_view(a, name, size, buffer);
}

bool CallbackError::pending() { return pending_error.has_value(); }

void CallbackError::store(py::error_already_set& error) {
  if (!pending_error) pending_error.emplace(std::move(error));
}

void CallbackError::store_value_error(const std::string& message) {
  if (pending_error) return;
  PyErr_SetString(PyExc_ValueError, message.c_str());
  pending_error.emplace();  // fetches the error just set
}

void CallbackError::raise_if_pending() {
  if (!pending_error) return;
  py::error_already_set error = std::move(*pending_error);
  pending_error.reset();
  throw error;
}

namespace {

// A callback's result as a numpy array of doubles; on failure the error is stored for the
// caller (a Python exception as it is, a wrong type as a ValueError naming `expected`).
bool cast_result(const py::handle& value, const char* what, const std::string& expected,
                 Array& array) {
  try {
    array = py::reinterpret_borrow<py::object>(value).cast<Array>();
    return true;
  } catch (py::error_already_set& error) {
    CallbackError::store(error);
  } catch (const py::cast_error&) {
    CallbackError::store_value_error(std::string(what) + " returned a " +
                                     std::string(py::str(value.get_type().attr("__name__"))) +
                                     ", expected " + expected);
  }
  return false;
}

}  // namespace

bool read_vector_result(const py::handle& value, Index size, const char* what,
                        Eigen::Ref<VectorXd> out) {
  // A tuple or list of floats (the cheapest thing for a Python function to build) is read
  // item by item; anything else through numpy.
  if (is_sequence_of(value, size)) return read_floats(value, out);
  Array array;
  if (!cast_result(value, what, std::to_string(size) + " numbers", array)) return false;
  const bool vector_shape = array.ndim() == 1 || (array.ndim() == 2 && array.shape(1) == 1);
  if (!vector_shape || array.shape(0) != size) {
    CallbackError::store_value_error(std::string(what) + " returned shape " + shape_text(array) +
                                     ", expected (" + std::to_string(size) + ",)");
    return false;
  }
  const Index stride = array.strides(0) / Index(sizeof(double));
  for (Index i = 0; i < size; ++i) out[i] = array.data()[i * stride];
  return true;
}

bool read_matrix_result(const py::handle& value, Index rows, Index cols, const char* what,
                        Eigen::Ref<MatrixXd> out) {
  // Rows as tuples or lists of floats, read item by item as read_vector_result does.
  if (is_sequence_of(value, rows)) {
    PyObject** row_items = PySequence_Fast_ITEMS(value.ptr());
    bool rows_are_sequences = true;
    for (Index i = 0; i < rows && rows_are_sequences; ++i)
      rows_are_sequences = is_sequence_of(row_items[i], cols);
    if (rows_are_sequences) {
      for (Index i = 0; i < rows; ++i)
        if (!read_floats(row_items[i], out.row(i))) return false;
      return true;
    }
  }
  Array array;
  const std::string expected =
      "a " + std::to_string(rows) + " x " + std::to_string(cols) + " array";
  if (!cast_result(value, what, expected, array)) return false;
  if (array.ndim() != 2 || array.shape(0) != rows || array.shape(1) != cols) {
    CallbackError::store_value_error(std::string(what) + " returned shape " + shape_text(array) +
                                     ", expected (" + std::to_string(rows) + ", " +
                                     std::to_string(cols) + ")");
    return false;
  }
  const Index rs = array.strides(0) / Index(sizeof(double));
  const Index cs = array.strides(1) / Index(sizeof(double));
  for (Index j = 0; j < cols; ++j)
    for (Index i = 0; i < rows; ++i) out(i, j) = array.data()[i * rs + j * cs];
  return true;
}

py::array_t<double> copy_to_array(const Eigen::Ref<const VectorXd>& v) {
  py::array_t<double> a(v.size());
  std::copy(v.data(), v.data() + v.size(), a.mutable_data());
  return a;
}

}  // namespace gpmpc::python
