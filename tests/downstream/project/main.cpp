// Uses the installed gpmpc: builds a GP, predicts, and computes exact moments; solves a QP
// read back from its file text with the compiled dense solver.
#include <cmath>
#include <gpmpc/gpmpc.hpp>
#include <iostream>

int main() {
  using namespace gpmpc;
  const Index n = 20;
  RowMatrixX<double> x(n, 1);
  VectorXd y(n);
  for (Index i = 0; i < n; ++i) {
    x(i, 0) = -2.0 + 4.0 * double(i) / double(n - 1);
    y[i] = std::sin(x(i, 0));
  }
  const GpModel model(
      {GpOutput(SeArdHyperparameters{1.0, VectorXd::Constant(1, 0.8), 0.05}, x, y)});

  const VectorXd w = VectorXd::Constant(1, 0.3);
  const double mean = model.output(0).mean(w);
  MomentEvaluator evaluator(model);
  Moments moments = evaluator.make_result();
  const MatrixXd cov = MatrixXd::Constant(1, 1, 0.01);
  if (evaluator.evaluate(MomentMethod::exact, w, cov, moments) != MomentStatus::success) {
    std::cerr << "exact moments failed\n";
    return 1;
  }
  std::cout << "gpmpc " << version << ": mean " << mean << ", exact moments mean "
            << moments.mean[0] << " var " << moments.cov(0, 0) << "\n";
  // Sanity: close to sin(0.3) and a small positive variance (Var ≈ cos²(0.3)·0.01 + latent).
  const bool ok = std::abs(mean - std::sin(0.3)) < 1e-2 &&
                  std::abs(moments.mean[0] - mean) < 1e-2 && moments.cov(0, 0) > 0 &&
                  moments.cov(0, 0) < 0.02;

  // min ½‖x‖² − x₁ s.t. x₀ + x₁ = 1 has x = (0, 1).
  qp::dense::Qp qp = qp::dense::Qp::sized(2, 1);
  qp.f << 0.0, -1.0;
  qp.A << 1.0, 1.0;
  qp.lower << 1.0;
  qp.upper << 1.0;
  qp::dense::Solver solver(qp::dense_qp_from_text(qp::to_text(qp)));
  const bool solved = solver.solve() == qp::Status::optimal &&
                      std::abs(solver.result().x[0]) < 1e-12 &&
                      std::abs(solver.result().x[1] - 1.0) < 1e-12;
  std::cout << "dense QP: " << qp::to_string(solver.result().status) << "\n";
  return ok && solved ? 0 : 1;
}
