// The gpmpc.qp/1 readers under malformed input: the fuzz findings of fuzz/regressions/qp_file/
// (declared sizes up to 10^15 used to be allocated before the values were read) and every
// truncation of a valid file, all rejected with std::invalid_argument and the line number.
// The round trips of valid files are in qp_test.cpp.
#include "gpmpc/qp/qp_file.hpp"

#include <gtest/gtest.h>

#include <stdexcept>
#include <string>

namespace gpmpc::qp {
namespace {

template <typename Read>
std::string message_of(Read read, const std::string& text) {
  try {
    read(text);
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "(no exception)";
}

const auto read_dense = [](const std::string& t) { return dense_qp_from_text(t); };
const auto read_stage = [](const std::string& t) { return stage_qp_from_text(t); };

TEST(QpFileReader, FuzzFindingsHugeDeclaredSizesAreParseErrors) {
  // huge-horizon.qp: 10^15 stages were allocated at once (ASan: allocation-size-too-big).
  EXPECT_EQ(message_of(read_stage,
                       "gpmpc.qp/1 stage\nnx 2\nnu 1\nhorizon 999999999999999\n"
                       "x0 2\n0 0\n"),
            "qp file line 4: horizon 999999999999999 is more than the rest of the file holds");
  // huge-matrix.qp: H of 10^16 entries allocated before its rows were read.
  EXPECT_EQ(message_of(read_dense,
                       "gpmpc.qp/1 dense\nn 99999999\nm 0\nconstant 0\n"
                       "H 99999999 99999999\n1 2\n"),
            "qp file line 5: 'H 99999999 99999999' declares more numbers than the rest of the "
            "file holds");
  // huge-vector.qp: a vector of 10^12 entries allocated before its line was read.
  EXPECT_EQ(message_of(read_stage,
                       "gpmpc.qp/1 stage\nnx 999999999999\nnu 0\nhorizon 0\n"
                       "x0 999999999999\n1\n"),
            "qp file line 5: 'x0 999999999999' declares more numbers than the rest of the file "
            "holds");
  // Sizes whose product overflows Index are refused as well, not multiplied.
  EXPECT_NE(message_of(read_dense,
                       "gpmpc.qp/1 dense\nn 999999999999999\nm 0\nconstant 0\n"
                       "H 999999999999999 999999999999999\n1\n")
                .find("declares more numbers"),
            std::string::npos);
}

TEST(QpFileReader, TheRoomCheckIsExactForTightlyWrittenNumbers) {
  // One-character numbers with single spaces and no final newline: the minimum the bound
  // (two characters per number) allows must still parse.
  const std::string text =
      "gpmpc.qp/1 dense\nn 3\nm 0\nconstant 0\nH 3 3\n1 0 0\n0 1 0\n0 0 1\nf 3\n1 2 3\n"
      "A 0 3\nlower 0\nupper 0\nlb 3\n0 0 0\nub 3\n1 1 1\nend";
  const dense::Qp qp = dense_qp_from_text(text);
  EXPECT_EQ(qp.n(), 3);
  EXPECT_EQ(qp.f[2], 3.0);
}

StageQp small_stage_qp() {
  StageQp p = StageQp::sized(2, 1, 2);
  for (Stage& s : p.stages) {
    s.B << 0.0, 0.1;
    s.S = MatrixXd::Constant(1, 2, 0.01);
    s.D = MatrixXd::Constant(1, 2, 1.0);
    s.E = MatrixXd::Constant(1, 1, 0.5);
    s.lower = VectorXd::Constant(1, -3.0);
    s.upper = VectorXd::Constant(1, 3.0);
  }
  return p;
}

// Every proper prefix of a valid file is rejected with the documented exception: a file cut
// short by a full disk or a killed writer is never half-read.
TEST(QpFileReader, EveryTruncationIsAnInvalidArgument) {
  dense::Qp d = dense::Qp::sized(2, 1);
  d.H.setIdentity();
  d.A << 1.0, -1.0;
  const std::string dense_text = to_text(d);
  const std::string stage_text = to_text(small_stage_qp());
  ASSERT_NO_THROW(dense_qp_from_text(dense_text));
  ASSERT_NO_THROW(stage_qp_from_text(stage_text));
  // Cutting inside the final "end\n" or only its newline still leaves a complete file.
  for (std::size_t n = 0; n + 4 < dense_text.size(); ++n)
    EXPECT_THROW(dense_qp_from_text(dense_text.substr(0, n)), std::invalid_argument) << n;
  for (std::size_t n = 0; n + 4 < stage_text.size(); ++n)
    EXPECT_THROW(stage_qp_from_text(stage_text.substr(0, n)), std::invalid_argument) << n;
}

}  // namespace
}  // namespace gpmpc::qp
