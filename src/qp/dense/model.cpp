// The dense QP (qp/dense/model.hpp): its checks.
#include "gpmpc/qp/dense/model.hpp"

#include <stdexcept>
#include <string>

namespace gpmpc::qp::dense {

namespace {

[[noreturn]] void fail(const char* field, const std::string& what) {
  throw std::invalid_argument(std::string("dense QP: ") + field + " " + what);
}

std::string dims(const MatrixXd& M) {
  return std::to_string(M.rows()) + "×" + std::to_string(M.cols());
}

}  // namespace

Qp Qp::sized(Index n, Index m) {
  Qp qp;
  qp.H = MatrixXd::Identity(n, n);
  qp.f = VectorXd::Zero(n);
  qp.A = MatrixXd::Zero(m, n);
  qp.lower = VectorXd::Constant(m, -infinity);
  qp.upper = VectorXd::Constant(m, infinity);
  qp.lb = VectorXd::Constant(n, -infinity);
  qp.ub = VectorXd::Constant(n, infinity);
  return qp;
}

bool Qp::has_valid_matrices() const {
  const Index n_ = n();
  if (H.cols() != n_ || (A.cols() != n_ && A.rows() > 0)) return false;
  if (!H.allFinite() || !A.allFinite()) return false;
  const double scale = 1.0 + H.cwiseAbs().maxCoeff();
  return n_ == 0 || (H - H.transpose()).cwiseAbs().maxCoeff() <= 1e-10 * scale;
}

void Qp::validate_matrices() const {
  if (has_valid_matrices()) return;
  const Index n_ = n();
  if (H.cols() != n_) fail("H", "is " + dims(H) + ", expected square");
  if (A.cols() != n_ && A.rows() > 0)
    fail("A", "is " + dims(A) + ", expected m×" + std::to_string(n_));
  if (!H.allFinite()) fail("H", "has a NaN or infinite entry");
  if (!A.allFinite()) fail("A", "has a NaN or infinite entry");
  const double scale = 1.0 + H.cwiseAbs().maxCoeff();
  if (n_ > 0 && ((H - H.transpose()).cwiseAbs().maxCoeff() > 1e-10 * scale))
    fail("H", "is not symmetric");
}

}  // namespace gpmpc::qp::dense
