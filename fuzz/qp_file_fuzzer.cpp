// libFuzzer target: the gpmpc.qp/1 readers dense_qp_from_text() and stage_qp_from_text()
// (include/gpmpc/qp/qp_file.hpp). Contract under test: any bytes either parse or throw
// std::invalid_argument. Any other exception (it escapes and aborts), a crash, a sanitizer
// report, a leak or a hang is a finding. A QP that parses must have the declared sizes and
// survive the writer (to_text → from_text → to_text byte-identical); if it also validates and
// is small, it is solved (the solvers must report a status, never crash).
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <stdexcept>
#include <string>

#include "gpmpc/qp/dense/solver.hpp"
#include "gpmpc/qp/dense/stage_solver.hpp"
#include "gpmpc/qp/qp_file.hpp"
#include "gpmpc/qp/sparse/stage_solver.hpp"

namespace {

using gpmpc::Index;
namespace qp = gpmpc::qp;

[[noreturn]] void finding(const char* what) {
  std::fprintf(stderr, "qp_file_fuzzer: %s\n", what);
  std::abort();
}

void check(bool ok, const char* what) {
  if (!ok) finding(what);
}

void exercise(const qp::dense::Qp& p) {
  const Index n = p.n(), m = p.m();
  check(p.H.rows() == n && p.H.cols() == n && p.f.size() == n && p.lb.size() == n &&
            p.ub.size() == n && p.A.rows() == m && p.A.cols() == n && p.lower.size() == m &&
            p.upper.size() == m,
        "dense QP sizes disagree with the file's");
  const std::string text = qp::to_text(p);
  check(qp::to_text(qp::dense_qp_from_text(text)) == text, "dense write → read → write differs");
  if (n > 40 || m > 40) return;
  try {
    p.validate();
    qp::dense::Solver solver;
    qp::Settings settings;
    settings.max_iterations = 200;
    solver.setup(p, settings);
    (void)solver.solve();
  } catch (const std::invalid_argument&) {
  }
}

void exercise(const qp::StageQp& p) {
  const Index nx = p.nx, nu = p.nu;
  check(p.x0.size() == nx && p.terminal.Q.rows() == nx && p.terminal.Q.cols() == nx,
        "stage QP sizes disagree with the file's");
  for (const qp::Stage& s : p.stages)
    check(s.A.rows() == nx && s.A.cols() == nx && s.B.rows() == nx && s.B.cols() == nu &&
              s.E.rows() == s.D.rows() && s.lower.size() == s.D.rows() &&
              s.upper.size() == s.D.rows(),
          "stage sizes disagree with the file's");
  const std::string text = qp::to_text(p);
  check(qp::to_text(qp::stage_qp_from_text(text)) == text, "stage write → read → write differs");
  if (nx > 8 || nu > 8 || p.horizon() > 20) return;
  qp::Settings settings;
  settings.max_iterations = 200;
  try {
    p.validate();
    qp::CondensingSolver dense;
    dense.setup(p, settings);
    (void)dense.solve();
  } catch (const std::invalid_argument&) {
  }
  try {
    qp::RiccatiSolver sparse;
    sparse.setup(p, settings);
    (void)sparse.solve();
  } catch (const std::invalid_argument&) {
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  try {
    exercise(qp::dense_qp_from_text(text));
  } catch (const std::invalid_argument&) {
  }
  try {
    exercise(qp::stage_qp_from_text(text));
  } catch (const std::invalid_argument&) {
  }
  return 0;
}
