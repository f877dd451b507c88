// Writes the valid seed inputs of fuzz/corpus/ with the library's own writers:
//   make_seeds <corpus dir>   (creates <dir>/model_file/valid-*.json, <dir>/qp_file/valid-*.qp)
// The malformed seeds next to them are written by hand. Kept small: libFuzzer mutates faster.
#include <fstream>
#include <iostream>
#include <string>
#include <vector>

#include "gpmpc/gp/model_file.hpp"
#include "gpmpc/qp/qp_file.hpp"

using namespace gpmpc;

namespace {

void write(const std::string& path, const std::string& text) {
  std::ofstream(path, std::ios::binary) << text;
  std::cout << path << " (" << text.size() << " bytes)\n";
}

GpOutput output(Index d, Index n, double signal, double noise) {
  SeArdHyperparameters h;
  h.signal_std = signal;
  h.lengthscales = VectorXd::LinSpaced(d, 0.5, 1.5);
  h.noise_std = noise;
  RowMatrixX<double> x(n, d);
  VectorXd z(n);
  for (Index t = 0; t < n; ++t) {
    for (Index k = 0; k < d; ++k) x(t, k) = 0.25 * double(t) - 0.5 * double(k);
    z[t] = 0.1 * double(t * t) - 0.3;
  }
  return GpOutput(h, x, z);
}

// A sparse output on m inducing inputs of the same layout, with a diagonal posterior factor.
GpOutput sparse_output(Index d, Index m, double signal, double noise) {
  const GpOutput dictionary = output(d, m, signal, noise);
  InducingPosterior posterior{dictionary.targets(), 0.1 * MatrixXd::Identity(m, m)};
  posterior.cov_cholesky(m - 1, 0) = 0.02;
  return GpOutput(dictionary.hyperparameters(), dictionary.inputs(), posterior);
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::cerr << "usage: make_seeds <corpus dir>\n";
    return 2;
  }
  const std::string dir = argv[1];
  write(dir + "/model_file/valid-1d.json", to_json(GpModel({output(1, 2, 1.0, 0.1)})));
  write(dir + "/model_file/valid-3d-two-outputs.json",
        to_json(GpModel({output(3, 3, 0.7, 0.01), output(3, 0, 2.0, 0.0)})));
  write(dir + "/model_file/valid-2d-sparse.json",
        to_json(GpModel({sparse_output(2, 3, 1.0, 0.1), output(2, 2, 0.5, 0.05)})));

  qp::dense::Qp d = qp::dense::Qp::sized(2, 1);
  d.H << 2.0, 0.5, 0.5, 1.0;
  d.f << -1.0, 0.25;
  d.A << 1.0, 1.0;
  d.lower << -1.0;
  d.upper << 1.0;
  d.lb << -2.0, -2.0;
  d.ub << 2.0, 2.0;
  d.constant = 0.5;
  write(dir + "/qp_file/valid-dense.qp", qp::to_text(d));

  qp::StageQp s = qp::StageQp::sized(2, 1, 2);
  for (qp::Stage& st : s.stages) {
    st.A << 1.0, 0.1, 0.0, 1.0;
    st.B << 0.0, 0.1;
    st.Q.setIdentity();
    st.R.setConstant(0.1);
    st.u_lower.setConstant(-1.0);
    st.u_upper.setConstant(1.0);
  }
  s.x0 << 1.0, 0.0;
  s.terminal.Q.setIdentity();
  write(dir + "/qp_file/valid-stage.qp", qp::to_text(s));
  // A cross weight S and one polytopic row per stage, plus state bounds.
  for (std::size_t i = 0; i < s.stages.size(); ++i) {
    qp::Stage& st = s.stages[i];
    st.S = MatrixXd::Constant(1, 2, 0.01);
    st.D = MatrixXd::Constant(1, 2, 1.0);
    st.E = MatrixXd::Constant(1, 1, 0.5);
    st.lower = VectorXd::Constant(1, -3.0);
    st.upper = VectorXd::Constant(1, 3.0);
    if (i == 0) continue;  // x₀ is given: stage 0 has no state bounds
    st.x_lower = VectorXd::Constant(2, -5.0);
    st.x_upper = VectorXd::Constant(2, 5.0);
  }
  write(dir + "/qp_file/valid-stage-rows.qp", qp::to_text(s));
  return 0;
}
