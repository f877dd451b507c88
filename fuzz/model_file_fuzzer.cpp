// libFuzzer target: the gpmpc.gp/1 model-file reader, from_json() (src/gp/model_file.cpp).
// Contract under test (include/gpmpc/gp/model_file.hpp): any bytes either load or throw
// std::invalid_argument. Any other exception (it escapes and aborts), a crash, a sanitizer
// report, a leak or a hang is a finding. A loaded model must be usable: its factorisation
// (L, β = K⁻¹Z, K⁻¹) finite; it is exercised a little (mean, gradient, variance), and must
// survive the writer: to_json → from_json → to_json is byte-identical.
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <stdexcept>
#include <string>

#include "gpmpc/gp/model_file.hpp"

namespace {

[[noreturn]] void finding(const char* what) {
  std::fprintf(stderr, "model_file_fuzzer: %s\n", what);
  std::abort();
}

void exercise(const gpmpc::GpModel& model) {
  const gpmpc::Index d = model.input_dim();
  const gpmpc::VectorXd zero = gpmpc::VectorXd::Zero(d);
  gpmpc::VectorXd gradient(d);
  for (gpmpc::Index i = 0; i < model.output_dim(); ++i) {
    const gpmpc::GpOutput& out = model.output(i);
    if (!out.cholesky_lower().allFinite() || !out.beta().allFinite() ||
        !out.gram_inverse().allFinite())
      finding("a loaded model has a non-finite factorisation (L, beta or K^-1)");
    gpmpc::VectorXd work(out.size());
    volatile double sink = out.mean(zero) + out.variance(zero, gpmpc::Noise::include, work);
    if (out.size() > 0) {
      const gpmpc::VectorXd first = out.inputs().row(0).transpose();
      sink = out.mean_and_gradient(first, gradient) + gradient.sum();
    }
    (void)sink;
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  gpmpc::GpModel model;
  try {
    model = gpmpc::from_json(text);
  } catch (const std::invalid_argument&) {
    return 0;  // the documented rejection
  }
  exercise(model);
  const std::string saved = gpmpc::to_json(model);
  try {
    if (gpmpc::to_json(gpmpc::from_json(saved)) != saved) finding("save → load → save differs");
  } catch (const std::invalid_argument& e) {
    std::fprintf(stderr, "%s\n", e.what());
    finding("a loaded model, saved, does not load again");
  }
  return 0;
}
