// Built with nothing but `pkg-config --cflags --libs gpmpc`: the flags must carry the include
// directory and the library's Eigen alignment, the libs the compiled libgpmpc.
#if !defined(EIGEN_MAX_ALIGN_BYTES) || EIGEN_MAX_ALIGN_BYTES != 32
#error "pkg-config --cflags gpmpc must define EIGEN_MAX_ALIGN_BYTES=32, as the library does"
#endif

#include <cmath>
#include <gpmpc/gp/model_file.hpp>
#include <gpmpc/version.hpp>
#include <iostream>

int main() {
  using namespace gpmpc;
  // One training point (x, y) = (0, 2), σg = ℓ = 1, σv = 0.1: μ(w) = e^{−w²/2}·y/(σg² + σv²).
  RowMatrixX<double> x = RowMatrixX<double>::Zero(1, 1);
  VectorXd y = VectorXd::Constant(1, 2.0);
  const GpModel model({GpOutput(SeArdHyperparameters{1.0, VectorXd::Ones(1), 0.1}, x, y)});
  const GpModel reloaded = from_json(to_json(model));  // compiled code of libgpmpc
  const VectorXd w = VectorXd::Ones(1);
  const double mean = reloaded.output(0).mean(w);
  const double expected = std::exp(-0.5) * 2.0 / 1.01;
  std::cout << "gpmpc " << version << " via pkg-config: mean " << mean << " (expected " << expected
            << ")\n";
  return std::abs(mean - expected) <= 1e-12 * expected ? 0 : 1;
}
