// A downstream program of gpmpc::cholmod: min ½‖x‖² − x₁ s.t. x₀ + x₁ = 1 has x = (0, 1).
#include <cmath>
#include <cstdio>

#include "gpmpc/qp/cholmod/solver.hpp"

int main() {
  using namespace gpmpc::qp;
  cholmod::Qp qp = cholmod::Qp::sized(2, 1);
  qp.f << 0.0, -1.0;
  qp.A.insert(0, 0) = 1.0;
  qp.A.insert(0, 1) = 1.0;
  qp.lower << 1.0;
  qp.upper << 1.0;
  cholmod::Solver solver(qp);
  if (solver.solve() != Status::optimal) return 1;
  const gpmpc::VectorXd& x = solver.result().x;
  std::printf("x = (%g, %g)\n", x[0], x[1]);
  return std::abs(x[0]) < 1e-12 && std::abs(x[1] - 1.0) < 1e-12 ? 0 : 1;
}
