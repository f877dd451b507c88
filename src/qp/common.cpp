// The types shared by the QP solvers (qp/common.hpp).
#include "gpmpc/qp/common.hpp"

namespace gpmpc::qp {

const char* to_string(Status s) {
  switch (s) {
    case Status::optimal:
      return "optimal";
    case Status::infeasible:
      return "infeasible";
    case Status::max_iterations:
      return "max_iterations";
    case Status::not_set_up:
      return "not_set_up";
    case Status::not_convex:
      return "not_convex";
    case Status::invalid_data:
      return "invalid_data";
  }
  return "unknown";
}

Index ActiveSet::size() const {
  Index k = 0;
  for (Side s : bounds) k += s != Side::inactive;
  for (Side s : rows) k += s != Side::inactive;
  return k;
}

}  // namespace gpmpc::qp
