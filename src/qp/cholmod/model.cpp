// The general sparse QP (qp/cholmod/model.hpp): its conversions and checks. Part of libgpmpc,
// not of gpmpc::cholmod: the model needs no SuiteSparse (qp/multiple_shooting.hpp builds it).
#include "gpmpc/qp/cholmod/model.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

namespace gpmpc::qp::cholmod {

Qp Qp::sized(Index n, Index m) {
  Qp qp;
  qp.H.resize(n, n);
  qp.H.setIdentity();
  qp.f = VectorXd::Zero(n);
  qp.A.resize(m, n);
  qp.lower = VectorXd::Constant(m, -infinity);
  qp.upper = VectorXd::Constant(m, infinity);
  qp.lb = VectorXd::Constant(n, -infinity);
  qp.ub = VectorXd::Constant(n, infinity);
  return qp;
}

Qp Qp::from_dense(const dense::Qp& d) {
  Qp qp;
  qp.H = d.H.sparseView(0.0, 0.0);
  qp.f = d.f;
  qp.A = d.A.sparseView(0.0, 0.0);
  qp.A.conservativeResize(d.m(), d.n());  // a 0-row A keeps n columns
  qp.lower = d.lower;
  qp.upper = d.upper;
  qp.lb = d.lb;
  qp.ub = d.ub;
  qp.constant = d.constant;
  return qp;
}

dense::Qp Qp::to_dense() const {
  dense::Qp d;
  d.H = MatrixXd(H);
  d.f = f;
  d.A = MatrixXd(A);
  d.lower = lower;
  d.upper = upper;
  d.lb = lb;
  d.ub = ub;
  d.constant = constant;
  return d;
}

void Qp::validate_matrices() const {
  if (const char* what = matrix_problem())
    throw std::invalid_argument("sparse QP: " + std::string(what));
}

const char* Qp::matrix_problem() const {
  const Index n_ = n();
  if (H.cols() != n_) return "H is not square";
  if (A.cols() != n_) return "A does not have n columns";
  double scale = 1.0;
  for (Index j = 0; j < n_; ++j)
    for (SparseMatrix::InnerIterator it(H, j); it; ++it) {
      if (!std::isfinite(it.value())) return "H has a NaN or infinite entry";
      scale = std::max(scale, 1.0 + std::abs(it.value()));
    }
  for (Index j = 0; j < A.outerSize(); ++j)
    for (SparseMatrix::InnerIterator it(A, j); it; ++it)
      if (!std::isfinite(it.value())) return "A has a NaN or infinite entry";
  for (Index j = 0; j < n_; ++j)
    for (SparseMatrix::InnerIterator it(H, j); it; ++it)
      if (std::abs(it.value() - H.coeff(j, it.row())) > 1e-10 * scale) return "H is not symmetric";
  return nullptr;
}

}  // namespace gpmpc::qp::cholmod
