// The `gpmpc` executable, run as a user would: exit statuses, one-line errors, and JSON that
// reproduces the library's numbers bit for bit.

#include <gtest/gtest.h>
#include <sys/wait.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "gpmpc/gp/fit.hpp"
#include "gpmpc/gp/model_file.hpp"
#include "gpmpc/moments/evaluator.hpp"
#include "gpmpc/qp/dense/solver.hpp"
#include "gpmpc/qp/dense/stage_solver.hpp"
#include "gpmpc/qp/qp_file.hpp"
#include "gpmpc/qp/sparse/stage_solver.hpp"
#include "gpmpc/version.hpp"
#include "support/random_qp.hpp"

#ifndef GPMPC_CLI_PATH
#error "GPMPC_CLI_PATH must name the gpmpc executable"
#endif

namespace gpmpc {
namespace {

using json = nlohmann::json;
namespace fs = std::filesystem;

struct Outcome {
  int status = -1;
  std::string out, err;
};

std::string read(const fs::path& path) {
  std::ifstream f(path, std::ios::binary);
  std::stringstream s;
  s << f.rdbuf();
  return s.str();
}

void write(const fs::path& path, const std::string& text) {
  std::ofstream(path, std::ios::binary) << text;
}

std::string quote(const std::string& s) {
  std::string q = "'";
  for (char c : s) q += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return q + "'";
}

// %.17g: the text parses back to exactly `x`, so the tool sees the double the test uses.
std::string text(double x) {
  char buf[40];
  std::snprintf(buf, sizeof buf, "%.17g", x);
  return buf;
}

template <typename Derived>
std::string list(const Eigen::DenseBase<Derived>& v) {
  std::string s;
  for (Index i = 0; i < v.size(); ++i) s += (i ? "," : "") + text(v.derived().data()[i]);
  return s;
}

bool same_bits(double a, double b) { return std::memcmp(&a, &b, sizeof a) == 0; }

// EXPECT_PRED_FORMAT2(BitwiseEqual, a, b): a failure shows both values to the last digit.
::testing::AssertionResult BitwiseEqual(const char* a_expr, const char* b_expr, double a,
                                        double b) {
  if (same_bits(a, b)) return ::testing::AssertionSuccess();
  return ::testing::AssertionFailure() << a_expr << " = " << text(a) << " differs from " << b_expr
                                       << " = " << text(b) << " in its bits";
}

std::string fingerprint(const std::string& stderr_text) {
  return "stderr was: \"" + stderr_text + "\"";
}

// One temporary directory for the whole suite, holding the models and CSV files.
class Cli : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    std::string pattern = ::testing::TempDir() + "gpmpc_cli_test_XXXXXX";
    ASSERT_NE(::mkdtemp(pattern.data()), nullptr) << std::strerror(errno);
    dir_ = pattern;
    model_ = new GpModel(make_model());
    save_model(*model_, (dir_ / "model.json").string());
  }
  static void TearDownTestSuite() {
    delete model_;
    model_ = nullptr;
    std::error_code ec;
    fs::remove_all(dir_, ec);
  }

  // Runs `gpmpc <args>` in the suite's directory, capturing stdout and stderr; standard input
  // is the file `input` of that directory if one is named (else the test's own).
  static Outcome gpmpc(const std::string& args, const std::string& input = "") {
    const std::string cmd = "cd " + quote(dir_.string()) + " && " + quote(GPMPC_CLI_PATH) + " " +
                            args + (input.empty() ? "" : " < " + quote(input)) +
                            " > stdout.txt 2> stderr.txt";
    const int raw = std::system(cmd.c_str());
    Outcome r;
    r.status = WIFEXITED(raw) ? WEXITSTATUS(raw) : -1;
    r.out = read(dir_ / "stdout.txt");
    r.err = read(dir_ / "stderr.txt");
    return r;
  }

  // Two outputs on R³ with dictionaries of 9 and 4 points.
  static GpModel make_model() {
    std::mt19937 rng(3);
    std::uniform_real_distribution<double> u(-1.5, 1.5);
    std::vector<GpOutput> outs;
    const std::vector<Index> sizes = {9, 4};
    for (std::size_t i = 0; i < sizes.size(); ++i) {
      SeArdHyperparameters h;
      h.signal_std = 0.8 + 0.3 * double(i);
      h.lengthscales = Eigen::Vector3d(0.7, 1.3, 2.1 - double(i));
      h.noise_std = 0.05 + 0.1 * double(i);
      RowMatrixX<double> x(sizes[i], 3);
      VectorXd z(sizes[i]);
      for (Index t = 0; t < sizes[i]; ++t) {
        for (Index d = 0; d < 3; ++d) x(t, d) = u(rng);
        z[t] = std::sin(x(t, 0)) * (i ? 1.0 : -0.5) + x(t, 1 + Index(i)) / 3.0;
      }
      outs.emplace_back(h, x, z);
    }
    return GpModel(std::move(outs));
  }

  static fs::path dir_;
  static GpModel* model_;
};

fs::path Cli::dir_;
GpModel* Cli::model_ = nullptr;

// ---------------------------------------------------------------------------------------------

TEST_F(Cli, HelpOfEverySubcommandExitsZero) {
  for (const std::string sub : {"", "fit ", "predict ", "moments ", "qp solve "}) {
    const Outcome r = gpmpc(sub + "--help");
    EXPECT_EQ(r.status, 0) << sub;
    EXPECT_NE(r.out.find("Usage: gpmpc " + sub), std::string::npos) << r.out;
    EXPECT_EQ(r.err, "") << sub;
  }
}

TEST_F(Cli, VersionPrintsTheLibraryVersion) {
  const Outcome r = gpmpc("--version");
  EXPECT_EQ(r.status, 0);
  EXPECT_EQ(r.out, std::string("gpmpc ") + gpmpc::version + "\n");
}

TEST_F(Cli, PredictMatchesTheLibraryBitwise) {
  const std::vector<Eigen::Vector3d> points = {
      {0.1, -1.0 / 3.0, 0.7}, {-1.2, 0.4, 2.0}, {0.0, -0.0, 1e-300}, {5.0, 5.0, 5.0}};
  for (const Eigen::Vector3d& w : points) {
    const Outcome r = gpmpc("predict --model model.json --at=" + list(w));
    ASSERT_EQ(r.status, 0) << fingerprint(r.err);
    EXPECT_EQ(r.err, "");
    const json j = json::parse(r.out);
    ASSERT_EQ(j.size(), 3u) << r.out;
    for (Index i = 0; i < model_->output_dim(); ++i) {
      const GpOutput& o = model_->output(i);
      const auto k = std::size_t(i);
      EXPECT_PRED_FORMAT2(BitwiseEqual, j.at("mean").at(k).get<double>(), o.mean(w)) << r.out;
      EXPECT_PRED_FORMAT2(BitwiseEqual, j.at("variance").at(k).get<double>(),
                          o.variance(w, Noise::exclude));
      EXPECT_PRED_FORMAT2(BitwiseEqual, j.at("variance_with_noise").at(k).get<double>(),
                          o.variance(w, Noise::include));
    }
  }
}

TEST_F(Cli, MomentsMatchTheEvaluatorBitwise) {
  const Eigen::Vector3d mean(0.2, -0.7, 1.0 / 3.0);
  Eigen::Matrix3d a;
  a << 0.3, 0.1, -0.05, 0.0, 0.2, 0.1, 0.02, -0.1, 0.25;
  Eigen::Matrix3d cov = a * a.transpose();
  cov(0, 0) += 0.1 + 0.2;  // a last-bit-sensitive value
  const Eigen::Matrix<double, 3, 3, Eigen::RowMajor> cov_rows = cov;

  const std::vector<std::pair<std::string, MomentMethod>> methods = {
      {"exact", MomentMethod::exact},
      {"taylor", MomentMethod::taylor},
      {"mean", MomentMethod::mean_equivalent}};
  for (const auto& [name, method] : methods) {
    for (const bool noise : {false, true}) {
      SCOPED_TRACE(name + (noise ? " --noise" : ""));
      const Outcome r = gpmpc("moments --model model.json --mean " + list(mean) + " --cov " +
                              list(cov_rows) + " --method " + name + (noise ? " --noise" : ""));
      ASSERT_EQ(r.status, 0) << fingerprint(r.err);
      EXPECT_EQ(r.err, "");

      MomentEvaluator evaluator(*model_, noise ? Noise::include : Noise::exclude);
      Moments expected = evaluator.make_result();
      ASSERT_EQ(evaluator.evaluate(method, mean, cov, expected), MomentStatus::success);

      // ordered_json keeps the file's key order: the documented one, not alphabetical.
      const nlohmann::ordered_json j = nlohmann::ordered_json::parse(r.out);
      ASSERT_EQ(j.size(), 4u) << r.out;
      EXPECT_EQ(j.at("accurate"), true);
      EXPECT_EQ(j.begin().key(), "mean");
      const Index nz = model_->output_dim();
      ASSERT_EQ(j.at("mean").size(), std::size_t(nz));
      ASSERT_EQ(j.at("cov").size(), std::size_t(nz));
      ASSERT_EQ(j.at("cross_cov").size(), 3u);  // D rows (inputs) × nz columns (outputs)
      for (Index i = 0; i < nz; ++i) {
        EXPECT_PRED_FORMAT2(BitwiseEqual, j.at("mean")[std::size_t(i)].get<double>(),
                            expected.mean[i]);
        for (Index k = 0; k < nz; ++k)
          EXPECT_PRED_FORMAT2(BitwiseEqual,
                              j.at("cov")[std::size_t(i)][std::size_t(k)].get<double>(),
                              expected.cov(i, k))
              << i << "," << k;
        for (Index d = 0; d < 3; ++d)
          EXPECT_PRED_FORMAT2(BitwiseEqual,
                              j.at("cross_cov")[std::size_t(d)][std::size_t(i)].get<double>(),
                              expected.cross_cov(d, i))
              << d << "," << i;
      }
    }
  }
}

// Each bad invocation: exit status 2, nothing on stdout, exactly one line on stderr that
// names the problem.
TEST_F(Cli, ErrorsAreOneLineWithStatusTwo) {
  write(dir_ / "broken.json", R"({"format": "gpmpc.gp/1", "input_dim": 3, "outputs": [)"
                              R"({"kernel": "se_ard", "signal_std": 1, "lengthscales": [1, 2],)"
                              R"( "noise_std": 0.1, "inputs": [], "targets": []}]})");
  write(dir_ / "good.csv", "x,y\n1,2\n2,3\n");
  write(dir_ / "bad_number.csv", "x,y\n1,2\n2,three\n");
  write(dir_ / "ragged.csv", "x,y\n1,2\n2\n");
  write(dir_ / "no_header.csv", "1,2\n2,3\n");
  write(dir_ / "header_only.csv", "# nothing\nx,y\n\n");
  const std::string m = "--model model.json ";
  const std::string fit = "fit --data good.csv --inputs x --outputs y -o out.json ";
  const std::string mc = "moments --model model.json --mean 0,0,0 --cov ";
  const struct {
    std::string args, expected;
  } cases[] = {
      {"", "a subcommand is required"},
      {"frobnicate", "unknown subcommand 'frobnicate'"},
      {"predict --at 1,2,3", "--model is required"},
      {"predict " + m, "--at or --points is required"},
      {"predict " + m + "--at 1,2", "--at: expected 3 values (model input_dim), got 2"},
      {"predict " + m + "--at 1,abc,2", "--at: value 2 ('abc') is not a finite number"},
      {"predict " + m + "--at 1,nan,2", "--at: value 2 ('nan') is not a finite number"},
      {"predict " + m + "--at 1,2,inf", "--at: value 3 ('inf') is not a finite number"},
      {"predict " + m + "--at 1,,2", "--at: value 2 ('') is not a finite number"},
      {"predict " + m + "--at 1,2,1e999", "--at: value 3 ('1e999') is not a finite number"},
      {"predict " + m + "--at 1,2,0x10", "--at: value 3 ('0x10') is not a finite number"},
      {"predict " + m + "--at 1,2,3 surplus", "surplus"},
      {"predict --model missing.json --at 1,2,3", "cannot open model file 'missing.json'"},
      {"predict --model broken.json --at 1,2,3",
       "broken.json: outputs[0].lengthscales: expected 3 values (input_dim), got 2"},
      {"predict --model good.csv --at 1,2,3", "good.csv: invalid JSON at line 1"},
      {mc + "1,0,0,0,1,0,0,0,1 --method simpson",
       "--method: unknown method 'simpson' (expected exact, taylor or mean)"},
      {mc + "1,0,0,0,1,0,0,0", "--cov: expected 9 values"},
      {mc + "1,0.5,0,0,1,0,0,0,1", "moments: input covariance is not symmetric"},
      {mc + "1,0,0,0,-1,0,0,0,1", "moments: input covariance is not positive semi-definite"},
      {"moments " + m + "--mean 0,0 --cov 1,0,0,1", "--mean: expected 3 values"},
      {"fit --data missing.csv --inputs x --outputs y -o out.json", "cannot open 'missing.csv'"},
      {"fit --inputs x --outputs y -o out.json", "--data is required"},
      {"fit --data good.csv --inputs x --outputs z -o out.json",
       "--outputs: no column 'z' in good.csv (columns: x, y)"},
      {"fit --data good.csv --inputs 7 --outputs y -o out.json", "--inputs: column index 7"},
      {"fit --data good.csv --inputs x,x --outputs y -o out.json", "'x' is given twice"},
      {"fit --data good.csv --inputs x --outputs x -o out.json",
       "column 'x' is in both --inputs and --outputs"},
      {"fit --data bad_number.csv --inputs x --outputs y -o out.json",
       "bad_number.csv:3: column 'y': 'three' is not a finite number"},
      {"fit --data ragged.csv --inputs x --outputs y -o out.json",
       "ragged.csv:3: expected 2 fields (as in the header), got 1"},
      {"fit --data no_header.csv --inputs 0 --outputs 1 -o out.json",
       "no_header.csv:1: expected a header row of column names, got numbers"},
      {"fit --data header_only.csv --inputs x --outputs y -o out.json", "no data rows"},
      {fit + "--threshold 2", "--threshold: expected a number in [0, 1], got '2'"},
      {fit + "--tolerance -1", "--tolerance: expected a number >= 0, got '-1'"},
      {fit + "--time-budget 0", "--time-budget: expected a number > 0, got '0'"},
      {fit + "--restarts -1", "--restarts: expected an integer >= 0, got '-1'"},
      {fit + "--max-dictionary 0", "--max-dictionary: expected an integer >= 1, got '0'"},
      {fit + "--max-points 1.5", "--max-points: expected an integer >= 1, got '1.5'"},
      {"fit --data good.csv --inputs x --outputs y -o no/such/dir/out.json",
       "-o: directory 'no/such/dir' does not exist"},
  };
  for (const auto& c : cases) {
    const Outcome r = gpmpc(c.args);
    SCOPED_TRACE("gpmpc " + c.args);
    EXPECT_EQ(r.status, 2);
    EXPECT_EQ(r.out, "");
    ASSERT_FALSE(r.err.empty());
    EXPECT_EQ(r.err.rfind("gpmpc: ", 0), 0u) << fingerprint(r.err);
    EXPECT_EQ(r.err.find('\n'), r.err.size() - 1) << "not exactly one line: " << r.err;
    // CLI11 capitalises its messages; ours are lower case. Compare case-insensitively.
    auto lower = [](std::string s) {
      for (char& ch : s) ch = char(std::tolower(static_cast<unsigned char>(ch)));
      return s;
    };
    EXPECT_NE(lower(r.err).find(lower(c.expected)), std::string::npos) << fingerprint(r.err);
  }
  EXPECT_FALSE(fs::exists(dir_ / "out.json"));  // nothing written by a failed fit
}

// |a − b| ≤ 1e-12·max(|a|, |b|): the tool and the test compute the same formula, in the same
// order, so they agree to rounding whatever the magnitude.
::testing::AssertionResult RelativelyNear(const char* a_expr, const char* b_expr, double a,
                                          double b) {
  if (std::abs(a - b) <= 1e-12 * std::max(std::abs(a), std::abs(b)))
    return ::testing::AssertionSuccess();
  return ::testing::AssertionFailure() << a_expr << " = " << text(a) << " differs from " << b_expr
                                       << " = " << text(b) << " by more than 1e-12 relative";
}

// Points in R³ as CSV lines: ordinary, a negative zero and a denormal-adjacent tiny value, a
// dictionary point of output 0 (variance near zero), and a far point (variance near σg²).
std::vector<Eigen::Vector3d> csv_points(const GpModel& model) {
  return {{0.1, -1.0 / 3.0, 0.7},
          {-1.2, 0.4, 2.0},
          {0.0, -0.0, 1e-300},
          model.output(0).inputs().row(2).transpose(),
          {5.0, 5.0, -5.0}};
}

std::string csv_lines(const std::vector<Eigen::Vector3d>& points) {
  std::string csv;
  for (const Eigen::Vector3d& w : points) csv += list(w) + "\n";
  return csv;
}

// The JSON of `predict --points` against the library's predictions, point by point.
void expect_predictions(const std::string& out, const GpModel& model,
                        const std::vector<Eigen::Vector3d>& points, Noise noise) {
  const nlohmann::ordered_json j = nlohmann::ordered_json::parse(out);
  ASSERT_EQ(j.size(), 2u) << out;
  EXPECT_EQ(j.begin().key(), "mean");
  ASSERT_EQ(j.at("mean").size(), points.size());
  ASSERT_EQ(j.at("variance").size(), points.size());
  for (std::size_t p = 0; p < points.size(); ++p) {
    SCOPED_TRACE("point " + std::to_string(p) + ": " + list(points[p]));
    ASSERT_EQ(j.at("mean")[p].size(), std::size_t(model.output_dim()));
    ASSERT_EQ(j.at("variance")[p].size(), std::size_t(model.output_dim()));
    for (Index i = 0; i < model.output_dim(); ++i) {
      const GpOutput& o = model.output(i);
      const auto k = std::size_t(i);
      EXPECT_PRED_FORMAT2(RelativelyNear, j.at("mean")[p][k].get<double>(), o.mean(points[p]));
      EXPECT_PRED_FORMAT2(RelativelyNear, j.at("variance")[p][k].get<double>(),
                          o.variance(points[p], noise));
    }
  }
}

TEST_F(Cli, PredictPointsMatchesTheLibrary) {
  // The model as the tool sees it: loaded from the file it reads.
  const GpModel model = load_model((dir_ / "model.json").string());
  const std::vector<Eigen::Vector3d> points = csv_points(model);
  write(dir_ / "points.csv", csv_lines(points));
  for (const bool noise : {false, true}) {
    SCOPED_TRACE(noise ? "--noise" : "no --noise");
    const Outcome r = gpmpc(std::string("predict --model model.json --points points.csv") +
                            (noise ? " --noise" : ""));
    ASSERT_EQ(r.status, 0) << fingerprint(r.err);
    EXPECT_EQ(r.err, "");
    expect_predictions(r.out, model, points, noise ? Noise::include : Noise::exclude);
  }
  // --noise adds σv² exactly (a check of the flag that does not depend on the library's
  // Noise::include): variance(noise) − variance = σv² for every point and output.
  const json plain = json::parse(gpmpc("predict --model model.json --points points.csv").out);
  const json noisy =
      json::parse(gpmpc("predict --model model.json --points points.csv --noise").out);
  for (std::size_t p = 0; p < points.size(); ++p)
    for (Index i = 0; i < model.output_dim(); ++i) {
      const double sv = model.output(i).hyperparameters().noise_std;
      EXPECT_NEAR(noisy["variance"][p][std::size_t(i)].get<double>() -
                      plain["variance"][p][std::size_t(i)].get<double>(),
                  sv * sv, 1e-15)
          << p << "," << i;
    }
}

// A first line that is not all numbers is a header and skipped; without one, the first line is
// a point. Comments, blank lines, spaces, quotes and \r\n change nothing.
TEST_F(Cli, PredictPointsHeaderIsOptional) {
  const std::vector<Eigen::Vector3d> points = csv_points(*model_);
  const std::string lines = csv_lines(points);
  write(dir_ / "no_header.csv", lines);
  write(dir_ / "header.csv", "x1,x2,x3\n" + lines);
  write(dir_ / "decorated.csv", "# inputs\n\n \"x1\" , x2 ,x3\r\n" + lines + "\n# end\n");
  const Outcome reference = gpmpc("predict --model model.json --points no_header.csv");
  ASSERT_EQ(reference.status, 0) << fingerprint(reference.err);
  expect_predictions(reference.out, *model_, points, Noise::exclude);
  for (const std::string file : {"header.csv", "decorated.csv"}) {
    const Outcome r = gpmpc("predict --model model.json --points " + file);
    ASSERT_EQ(r.status, 0) << file << ": " << fingerprint(r.err);
    EXPECT_EQ(r.out, reference.out) << file;
  }
}

// A bad points file: status 2, one line naming file:line (and the column of a bad value).
TEST_F(Cli, PredictPointsBadRowsNameFileAndLine) {
  write(dir_ / "short_row.csv", "1,2,3\n4,5\n");
  write(dir_ / "long_row.csv", "x1,x2,x3\n1,2,3\n\n4,5,6,7\n");
  write(dir_ / "word.csv", "x1,x2,x3\n1,2,3\n4,five,6\n");
  write(dir_ / "nan.csv", "1,2,3\n# comment\n4,5,nan\n");
  write(dir_ / "inf.csv", "1,-inf,3\n4,5,6\n");  // a non-numeric first line is a header…
  write(dir_ / "inf_row.csv", "1,2,3\n-inf,5,6\n");
  write(dir_ / "overflow.csv", "1,2,3\n4,5,1e999\n");
  write(dir_ / "narrow_header.csv", "x1,x2\n1,2,3\n");
  write(dir_ / "only_header.csv", "x1,x2,x3\n# no points\n");
  write(dir_ / "empty.csv", "");
  const std::string p = "predict --model model.json --points ";
  const struct {
    std::string args, input, expected;
  } cases[] = {
      {p + "short_row.csv", "", "short_row.csv:2: expected 3 fields (model input_dim), got 2"},
      {p + "long_row.csv", "", "long_row.csv:4: expected 3 fields (model input_dim), got 4"},
      {p + "word.csv", "", "word.csv:3: column 2 ('x2'): 'five' is not a finite number"},
      {p + "nan.csv", "", "nan.csv:3: column 3: 'nan' is not a finite number"},
      {p + "inf_row.csv", "", "inf_row.csv:2: column 1: '-inf' is not a finite number"},
      {p + "overflow.csv", "", "overflow.csv:2: column 3: '1e999' is not a finite number"},
      {p + "narrow_header.csv", "",
       "narrow_header.csv:1: expected 3 fields (model input_dim), got 2 in the header"},
      {p + "only_header.csv", "", "only_header.csv: no points"},
      {p + "empty.csv", "", "empty.csv: no points"},
      {p + "missing.csv", "", "cannot open 'missing.csv'"},
      {p + "-", "word.csv", "<stdin>:3: column 2 ('x2'): 'five' is not a finite number"},
      {p + "points.csv --at 1,2,3", "", "--at excludes --points"},
      {"predict --model model.json --at 1,2,3 --noise", "", "--noise requires --points"},
      {"predict --model - --points -", "model.json",
       "--model and --points cannot both read standard input"},
      {"predict --model - --at 1,2,3", "empty.csv", "<stdin>: invalid JSON"},
      {"moments --model - --mean 0,0,0 --cov 1,0,0,0,1,0,0,0,1", "word.csv",
       "<stdin>: invalid JSON"},
      {"fit --data - --inputs x1 --outputs x2 -o out.json", "word.csv",
       "<stdin>:3: column 'x2': 'five' is not a finite number"},
  };
  for (const auto& c : cases) {
    SCOPED_TRACE("gpmpc " + c.args + (c.input.empty() ? "" : " < " + c.input));
    const Outcome r = gpmpc(c.args, c.input);
    EXPECT_EQ(r.status, 2);
    EXPECT_EQ(r.out, "");
    EXPECT_EQ(r.err.rfind("gpmpc: ", 0), 0u) << fingerprint(r.err);
    EXPECT_EQ(r.err.find('\n'), r.err.size() - 1) << "not exactly one line: " << r.err;
    EXPECT_NE(r.err.find(c.expected), std::string::npos) << fingerprint(r.err);
  }
  // The header rule takes a first line with a non-number for a header: "1,-inf,3" is one.
  const Outcome header = gpmpc(p + "inf.csv");
  ASSERT_EQ(header.status, 0) << fingerprint(header.err);
  EXPECT_EQ(json::parse(header.out)["mean"].size(), 1u) << header.out;
  EXPECT_FALSE(fs::exists(dir_ / "out.json"));
}

// "-" reads standard input for every file argument, with the same result as the file.
TEST_F(Cli, DashReadsStandardInput) {
  const std::vector<Eigen::Vector3d> points = csv_points(*model_);
  write(dir_ / "stdin_points.csv", "x1,x2,x3\n" + csv_lines(points));
  const std::string at = " --at 0.25,-0.5,1";
  const std::string moments = " --mean 0.2,-0.7,0.3 --cov 0.09,0,0,0,0.04,0.01,0,0.01,0.16";
  const struct {
    std::string from_file, from_stdin, input;
  } cases[] = {
      {"predict --model model.json" + at, "predict --model -" + at, "model.json"},
      {"predict --model model.json --points stdin_points.csv",
       "predict --model - --points stdin_points.csv", "model.json"},
      {"predict --model model.json --points stdin_points.csv --noise",
       "predict --model model.json --points - --noise", "stdin_points.csv"},
      {"moments --model model.json" + moments, "moments --model -" + moments, "model.json"},
  };
  for (const auto& c : cases) {
    SCOPED_TRACE("gpmpc " + c.from_stdin + " < " + c.input);
    const Outcome expected = gpmpc(c.from_file);
    ASSERT_EQ(expected.status, 0) << fingerprint(expected.err);
    const Outcome r = gpmpc(c.from_stdin, c.input);
    ASSERT_EQ(r.status, 0) << fingerprint(r.err);
    EXPECT_EQ(r.err, "");
    EXPECT_EQ(r.out, expected.out);
  }
  expect_predictions(gpmpc("predict --model - --points stdin_points.csv", "model.json").out,
                     *model_, points, Noise::exclude);

  // fit --data -: the same model file as from the file itself (fitting is deterministic).
  std::ostringstream csv;
  csv << "x,y\n";
  for (int k = 0; k < 25; ++k) {
    const double x = -2.0 + 0.17 * k;
    csv << text(x) << "," << text(std::cos(x)) << "\n";
  }
  write(dir_ / "cosine.csv", csv.str());
  const Outcome from_file = gpmpc("fit --data cosine.csv --inputs x --outputs y -o cos_file.json");
  ASSERT_EQ(from_file.status, 0) << fingerprint(from_file.err);
  const Outcome from_stdin =
      gpmpc("fit --data - --inputs x --outputs y -o cos_stdin.json", "cosine.csv");
  ASSERT_EQ(from_stdin.status, 0) << fingerprint(from_stdin.err);
  const std::string model_text = read(dir_ / "cos_file.json");
  EXPECT_FALSE(model_text.empty());
  EXPECT_EQ(read(dir_ / "cos_stdin.json"), model_text);
}

// Fits y = sin(x) from 60 noisy points with the real training code; the model written must
// load and predict close to the truth.
TEST_F(Cli, FitWritesAModelThatPredicts) {
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(-3.0, 3.0);
  std::normal_distribution<double> noise(0.0, 0.02);
  std::ostringstream csv;
  csv << "# y = sin(x) + noise, and a distractor column\n"
      << "x, distractor ,y\n\n";
  for (int k = 0; k < 60; ++k) {
    const double x = u(rng);
    csv << text(x) << "," << k << "," << text(std::sin(x) + noise(rng)) << "\r\n";
    if (k == 30) csv << "\n# a comment in the middle\n";
  }
  write(dir_ / "sine.csv", csv.str());

  const Outcome r = gpmpc("fit --data sine.csv --inputs x --outputs y -o sine.json --seed 4");
  ASSERT_EQ(r.status, 0) << fingerprint(r.err);
  EXPECT_EQ(r.err, "");
  EXPECT_NE(r.out.find("60 points"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("dictionary"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("sine.json"), std::string::npos) << r.out;

  const GpModel fitted = load_model((dir_ / "sine.json").string());
  ASSERT_EQ(fitted.input_dim(), 1);
  ASSERT_EQ(fitted.output_dim(), 1);
  EXPECT_GT(fitted.output(0).size(), 0);
  EXPECT_LE(fitted.output(0).size(), 60);
  for (const double x : {-2.5, -1.0, 0.0, 0.5, 2.0}) {
    const Eigen::Matrix<double, 1, 1> w(x);
    EXPECT_NEAR(fitted.output(0).mean(w), std::sin(x), 0.1) << "x = " << x;
  }

  // Columns by 0-based index, and the options reach fit_model.
  const Outcome by_index = gpmpc(
      "fit --data sine.csv --inputs 0 --outputs 2 -o sine2.json "
      "--max-dictionary 5 --restarts 1 --max-points 40");
  ASSERT_EQ(by_index.status, 0) << fingerprint(by_index.err);
  const GpModel small = load_model((dir_ / "sine2.json").string());
  EXPECT_LE(small.output(0).size(), 5);

  // The fitted file feeds predict directly.
  const Outcome p = gpmpc("predict --model sine.json --at 0.5");
  ASSERT_EQ(p.status, 0) << fingerprint(p.err);
  const Eigen::Matrix<double, 1, 1> w(0.5);
  EXPECT_PRED_FORMAT2(BitwiseEqual, json::parse(p.out)["mean"][0].get<double>(),
                      fitted.output(0).mean(w));
}

// --sparse fits a sparse GP on every row: the file has the inducing form, predict reads it,
// and the summary and report say so; the sparse options are refused without --sparse.
TEST_F(Cli, FitSparseWritesAnInducingModelThatPredicts) {
  std::mt19937 rng(13);
  std::uniform_real_distribution<double> u(-3.0, 3.0);
  std::normal_distribution<double> noise(0.0, 0.05);
  std::ostringstream csv;
  csv << "x,y\n";
  for (int k = 0; k < 400; ++k) {
    const double x = u(rng);
    csv << text(x) << "," << text(std::sin(x) + noise(rng)) << "\n";
  }
  write(dir_ / "sine.csv", csv.str());
  const Outcome r = gpmpc(
      "fit --data sine.csv --inputs x --outputs y -o sparse.json --sparse fitc --inducing 15 "
      "--json");
  ASSERT_EQ(r.status, 0) << fingerprint(r.err);
  const json report = json::parse(r.out);
  EXPECT_EQ(report["outputs"][0]["dictionary_stop"], "inducing_points");
  EXPECT_EQ(report["outputs"][0]["dictionary_size"], 15);
  EXPECT_EQ(report["outputs"][0]["points_used"], 400);
  const GpModel fitted = load_model((dir_ / "sparse.json").string());
  ASSERT_TRUE(fitted.output(0).sparse());
  EXPECT_EQ(fitted.output(0).size(), 15);
  for (const double x : {-2.5, -1.0, 0.0, 0.5, 2.0}) {
    const Eigen::Matrix<double, 1, 1> w(x);
    EXPECT_NEAR(fitted.output(0).mean(w), std::sin(x), 0.1) << "x = " << x;
  }
  const Outcome p = gpmpc("predict --model sparse.json --at 0.5");
  ASSERT_EQ(p.status, 0) << fingerprint(p.err);
  const Eigen::Matrix<double, 1, 1> w(0.5);
  EXPECT_PRED_FORMAT2(BitwiseEqual, json::parse(p.out)["mean"][0].get<double>(),
                      fitted.output(0).mean(w));
  const Outcome summary = gpmpc(
      "fit --data sine.csv --inputs x --outputs y -o sparse2.json --sparse vfe --inducing 10");
  ASSERT_EQ(summary.status, 0) << fingerprint(summary.err);
  EXPECT_NE(summary.out.find("sparse GP on 10 inducing inputs and all 400 points"),
            std::string::npos)
      << summary.out;

  const Outcome alone = gpmpc("fit --data sine.csv --inputs x --outputs y -o x.json --inducing 5");
  EXPECT_EQ(alone.status, 2);
  EXPECT_NE(alone.err.find("--inducing: only with --sparse"), std::string::npos) << alone.err;
  const Outcome unknown =
      gpmpc("fit --data sine.csv --inputs x --outputs y -o x.json --sparse svgp");
  EXPECT_EQ(unknown.status, 2);
  EXPECT_NE(unknown.err.find("--sparse: unknown approximation 'svgp'"), std::string::npos)
      << unknown.err;
}

// Data a logger really produces but no GP can be fitted to: status 2, one line naming the
// cause and the CSV column (by its name, not its index), and no model written.
TEST_F(Cli, DegenerateDataIsRefusedNamingTheColumn) {
  std::ostringstream constant_b, zero_y, huge_a, repeated;
  constant_b << "a,b,y\n";
  zero_y << "a,b,y,y0\n";
  huge_a << "a,b,y\n";
  repeated << "a,b,y\n";
  for (int k = 0; k < 20; ++k) {
    const double a = -1 + 0.1 * k, b = std::cos(3.0 * k);
    constant_b << text(a) << ",2.5," << text(std::sin(a)) << "\n";
    zero_y << text(a) << "," << text(b) << "," << text(std::sin(a)) << ",0\n";
    huge_a << text(1e300 * a) << "," << text(b) << "," << text(std::sin(a)) << "\n";
    repeated << "0.3,-0.2," << text(0.01 * k) << "\n";
  }
  write(dir_ / "one_row.csv", "a,b,y\n0.3,-0.2,0.204\n");
  write(dir_ / "constant_b.csv", constant_b.str());
  write(dir_ / "zero_y.csv", zero_y.str());
  write(dir_ / "huge_a.csv", huge_a.str());
  write(dir_ / "repeated.csv", repeated.str());
  const struct {
    std::string args, expected;
  } cases[] = {
      {"--data one_row.csv --inputs a,b --outputs y",
       "fit: only 1 distinct input point in 1 row; at least 2 are needed"},
      {"--data repeated.csv --inputs a,b --outputs y",
       "fit: only 1 distinct input point in 20 rows (19 repeated rows merged)"},
      {"--data constant_b.csv --inputs a,b --outputs y",
       "fit: input column 'b' is constant (every row holds 2.5)"},
      {"--data zero_y.csv --inputs a,b --outputs y,y0",
       "fit: output column 'y0' is zero in every row"},
      {"--data huge_a.csv --inputs a,b --outputs y",
       "fit: input column 'a' has a spread (standard deviation) of "},
      {"--data zero_y.csv --inputs a,b --outputs y --min-signal-std -1",
       "--min-signal-std: expected a number >= 0, got '-1'"},
  };
  for (const auto& c : cases) {
    const Outcome r = gpmpc("fit " + c.args + " -o degenerate.json");
    SCOPED_TRACE("gpmpc fit " + c.args);
    EXPECT_EQ(r.status, 2);
    EXPECT_EQ(r.out, "");
    EXPECT_EQ(r.err.find('\n'), r.err.size() - 1) << "not exactly one line: " << r.err;
    EXPECT_NE(r.err.find(c.expected), std::string::npos) << fingerprint(r.err);
    EXPECT_FALSE(fs::exists(dir_ / "degenerate.json"));
  }

  // With a floor for σg the zero target fits: the prior N(0, floor²) far from the data.
  const Outcome floored =
      gpmpc("fit --data zero_y.csv --inputs a,b --outputs y0 -o zero.json --min-signal-std 0.5");
  ASSERT_EQ(floored.status, 0) << fingerprint(floored.err);
  const GpModel zero = load_model((dir_ / "zero.json").string());
  EXPECT_NEAR(zero.output(0).hyperparameters().signal_std, 0.5, 1e-12);
  const Outcome far = gpmpc("predict --model zero.json --at 1e6,1e6");
  ASSERT_EQ(far.status, 0) << fingerprint(far.err);
  EXPECT_NEAR(json::parse(far.out)["variance"][0].get<double>(), 0.25, 1e-12);
}

// --json prints the fit's report; it agrees with the model file written, and counts the
// repeated rows merged. --progress shows one line per output on stderr.
TEST_F(Cli, FitJsonReportAndProgress) {
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(-2.0, 2.0);
  std::ostringstream csv;
  csv << "x1,x2,y1,y2\n";
  for (int k = 0; k < 40; ++k) {
    const double x1 = u(rng), x2 = u(rng);
    const std::string row =
        text(x1) + "," + text(x2) + "," + text(std::sin(x1)) + "," + text(x1 * x2 / 4) + "\n";
    csv << row;
    if (k % 8 == 0) csv << row;  // 5 rows logged twice
  }
  write(dir_ / "two.csv", csv.str());

  const Outcome r =
      gpmpc("fit --data two.csv --inputs x1,x2 --outputs y1,y2 -o two.json --json --progress");
  ASSERT_EQ(r.status, 0) << fingerprint(r.err);
  EXPECT_EQ(r.err, "fitting output 1/2 (y1) ...\nfitting output 2/2 (y2) ...\n");
  const json j = json::parse(r.out);  // one object, nothing else on stdout
  EXPECT_EQ(j.at("rows"), 45);
  EXPECT_EQ(j.at("inputs"), json({"x1", "x2"}));
  EXPECT_EQ(j.at("model"), "two.json");
  const GpModel model = load_model((dir_ / "two.json").string());
  ASSERT_EQ(j.at("outputs").size(), 2u);
  for (Index i = 0; i < 2; ++i) {
    const json& o = j.at("outputs")[std::size_t(i)];
    const GpOutput& g = model.output(i);
    EXPECT_EQ(o.at("name"), i == 0 ? "y1" : "y2");
    EXPECT_PRED_FORMAT2(BitwiseEqual, o.at("signal_std").get<double>(),
                        g.hyperparameters().signal_std);
    EXPECT_PRED_FORMAT2(BitwiseEqual, o.at("noise_std").get<double>(),
                        g.hyperparameters().noise_std);
    ASSERT_EQ(o.at("lengthscales").size(), 2u);
    for (Index d = 0; d < 2; ++d)
      EXPECT_PRED_FORMAT2(BitwiseEqual, o.at("lengthscales")[std::size_t(d)].get<double>(),
                          g.hyperparameters().lengthscales[d]);
    EXPECT_EQ(o.at("dictionary_size").get<Index>(), g.size());
    EXPECT_EQ(o.at("duplicates_merged"), 5);
    EXPECT_EQ(o.at("points_used"), 40);
    EXPECT_TRUE(o.at("log_marginal_likelihood").is_number()) << o;
    EXPECT_GT(o.at("signal_std_floor").get<double>(), 0);
    EXPECT_GT(o.at("noise_std_floor").get<double>(), 0);
  }

  // Without --json the summary; without --progress (stderr is not a terminal) nothing on stderr.
  const Outcome plain = gpmpc("fit --data two.csv --inputs x1,x2 --outputs y1,y2 -o two.json");
  ASSERT_EQ(plain.status, 0) << fingerprint(plain.err);
  EXPECT_EQ(plain.err, "");
  EXPECT_NE(plain.out.find("fitted 2 outputs on 45 points"), std::string::npos) << plain.out;
  EXPECT_NE(plain.out.find("(5 repeated rows merged)"), std::string::npos) << plain.out;
}

// What the dictionary kept: the summary and --json state the library's report for the same
// doubles, and a dictionary cut short by --max-dictionary gets one warning line on stderr (the
// fit still succeeds) that names the sparse GP.
TEST_F(Cli, FitSaysWhatTheDictionaryKeptAndWarnsWhenItLoses) {
  std::mt19937_64 rng(9);
  std::uniform_real_distribution<double> u(-2.0, 2.0);
  std::normal_distribution<double> noise(0.0, 0.05);
  RowMatrixX<double> x(150, 2);
  VectorXd y(150);
  std::ostringstream csv;
  csv << "p,v,z\n";
  for (Index i = 0; i < 150; ++i) {
    x(i, 0) = u(rng);
    x(i, 1) = u(rng);
    y[i] = -2 * std::pow(x(i, 0), 3) - 0.4 * x(i, 1) * std::abs(x(i, 1)) + noise(rng);
    csv << text(x(i, 0)) << "," << text(x(i, 1)) << "," << text(y[i]) << "\n";
  }
  write(dir_ / "duffing.csv", csv.str());
  const std::string fit = "fit --data duffing.csv --inputs p,v --outputs z -o duffing.json ";

  for (const Index cap : {Index(2000), Index(4)}) {
    SCOPED_TRACE("--max-dictionary " + std::to_string(cap));
    FitSettings settings;
    settings.dictionary.max_size = cap;
    FitReport report;
    fit_model(x, y, settings, &report);
    const OutputFitReport& want = report.outputs.at(0);
    const std::string warning = accuracy_warning(want);
    EXPECT_EQ(warning.empty(), cap == 2000);

    const Outcome r = gpmpc(fit + "--json --max-dictionary " + std::to_string(cap));
    ASSERT_EQ(r.status, 0) << fingerprint(r.err);
    EXPECT_EQ(r.err, warning.empty() ? "" : "gpmpc fit: warning: output 'z': " + warning + "\n");
    const json o = json::parse(r.out).at("outputs").at(0);
    EXPECT_EQ(o.at("dictionary_size").get<Index>(), want.dictionary_size);
    EXPECT_EQ(o.at("dictionary_stop"), to_string(want.dictionary_stop));
    EXPECT_EQ(o.at("held_out").get<Index>(), want.held_out);
    EXPECT_EQ(o.at("reference_size").get<Index>(), want.reference_size);
    EXPECT_PRED_FORMAT2(BitwiseEqual, o.at("rows_rmse").get<double>(), want.rows_rmse);
    EXPECT_PRED_FORMAT2(BitwiseEqual, o.at("reference_gap").get<double>(), want.reference_gap);
    EXPECT_PRED_FORMAT2(BitwiseEqual, o.at("reference_std").get<double>(), want.reference_std);
    if (warning.empty())
      EXPECT_TRUE(o.at("warning").is_null()) << o;
    else
      EXPECT_EQ(o.at("warning"), warning);

    const Outcome plain = gpmpc(fit + "--max-dictionary " + std::to_string(cap));
    ASSERT_EQ(plain.status, 0) << fingerprint(plain.err);
    EXPECT_EQ(plain.err, r.err);
    EXPECT_NE(plain.out.find("RMSE on the rows"), std::string::npos) << plain.out;
    EXPECT_NE(plain.out.find(std::to_string(want.held_out) + " held-out points"), std::string::npos)
        << plain.out;
  }
}

// ---------------------------------------------------------------------------------------------
// gpmpc qp solve

// The printed x as a vector.
VectorXd printed_x(const json& j) {
  const std::vector<double> x = j.at("x").get<std::vector<double>>();
  return Eigen::Map<const VectorXd>(x.data(), Index(x.size()));
}

TEST_F(Cli, QpSolveOfADenseFileIsTheLibrarysSolveBitwise) {
  std::mt19937_64 rng(11);
  qp::save_qp(test::random_known_qp(rng, 12, 8).qp, (dir_ / "dense.qp").string());
  const qp::dense::Qp problem = qp::load_dense_qp((dir_ / "dense.qp").string());
  qp::dense::Solver solver(problem);
  ASSERT_EQ(solver.solve(), qp::Status::optimal);
  const Outcome r = gpmpc("qp solve dense.qp");
  ASSERT_EQ(r.status, 0) << fingerprint(r.err);
  const json j = json::parse(r.out);
  EXPECT_EQ(j.at("status"), "optimal");
  EXPECT_EQ(j.at("iterations"), solver.result().iterations);
  EXPECT_PRED_FORMAT2(BitwiseEqual, j.at("objective").get<double>(), solver.result().objective);
  const VectorXd x = printed_x(j);
  ASSERT_EQ(x.size(), problem.n());
  for (Index k = 0; k < x.size(); ++k)
    EXPECT_PRED_FORMAT2(BitwiseEqual, x[k], solver.result().x[k]);
  EXPECT_GE(j.at("time_s").get<double>(), 0.0);
  // Its active set, given back, is a warm start that needs one iteration.
  const Outcome warm = gpmpc("qp solve dense.qp --warm " + j.at("active").get<std::string>());
  ASSERT_EQ(warm.status, 0) << fingerprint(warm.err);
  EXPECT_EQ(json::parse(warm.out).at("iterations"), 1);
#ifdef GPMPC_CLI_HAS_SPARSE
  const Outcome sparse = gpmpc("qp solve dense.qp --solver sparse");
  ASSERT_EQ(sparse.status, 0) << fingerprint(sparse.err);
  EXPECT_LE((printed_x(json::parse(sparse.out)) - solver.result().x).cwiseAbs().maxCoeff(),
            1e-9 * (1.0 + solver.result().x.cwiseAbs().maxCoeff()));
#endif
}

TEST_F(Cli, QpSolveOfAStageFileWithEachSolver) {
  std::mt19937_64 rng(12);
  test::RandomStageSettings o;
  o.cross_term = false;  // the multiple-shooting Hessian is then definite too
  qp::save_qp(test::random_stage_qp(rng, 3, 2, 10, o), (dir_ / "stage.qp").string());
  const qp::StageQp problem = qp::load_stage_qp((dir_ / "stage.qp").string());
  qp::RiccatiSolver riccati;
  qp::CondensingSolver condensing;
  riccati.setup(problem);
  condensing.setup(problem);
  ASSERT_EQ(riccati.solve(), qp::Status::optimal);
  ASSERT_EQ(condensing.solve(), qp::Status::optimal);
  const struct {
    std::string args;
    const qp::StageSolution* bitwise;  // the library's solve it must equal bit for bit
  } cases[] = {{"", &riccati.solution()},
               {" --solver riccati", &riccati.solution()},
               {" --solver dense", &condensing.solution()}
#ifdef GPMPC_CLI_HAS_SPARSE
               ,
               {" --solver sparse", nullptr}
#endif
  };
  for (const auto& c : cases) {
    const Outcome r = gpmpc("qp solve stage.qp" + c.args);
    ASSERT_EQ(r.status, 0) << c.args << " " << fingerprint(r.err);
    const json j = json::parse(r.out);
    EXPECT_EQ(j.at("status"), "optimal") << c.args;
    const VectorXd u = printed_x(j);
    ASSERT_EQ(u.size(), problem.horizon() * problem.nu) << c.args;
    const VectorXd& expected = riccati.solution().u;
    if (c.bitwise != nullptr) {
      for (Index k = 0; k < u.size(); ++k)
        EXPECT_PRED_FORMAT2(BitwiseEqual, u[k], c.bitwise->u[k]) << c.args;
    }
    EXPECT_LE((u - expected).cwiseAbs().maxCoeff(), 1e-7 * (1.0 + expected.cwiseAbs().maxCoeff()))
        << c.args;
    const Outcome warm =
        gpmpc("qp solve stage.qp" + c.args + " --warm " + j.at("active").get<std::string>());
    ASSERT_EQ(warm.status, 0) << c.args << " " << fingerprint(warm.err);
    EXPECT_EQ(json::parse(warm.out).at("iterations"), 1) << c.args;
  }
}

TEST_F(Cli, QpSolveReportsInfeasibleAndNonConvexQpsWithStatusZero) {
  qp::dense::Qp infeasible = qp::dense::Qp::sized(2, 2);
  infeasible.A << 1, 1, 1, 1;
  infeasible.upper[0] = -1;
  infeasible.lower[1] = 1;
  qp::save_qp(infeasible, (dir_ / "infeasible.qp").string());
  qp::dense::Qp indefinite = qp::dense::Qp::sized(2, 0);
  indefinite.H << 1, 2, 2, 1;
  qp::save_qp(indefinite, (dir_ / "indefinite.qp").string());
  std::vector<std::string> solvers = {"dense"};
#ifdef GPMPC_CLI_HAS_SPARSE
  solvers.push_back("sparse");
#endif
  for (const std::string& solver : solvers) {
    const Outcome a = gpmpc("qp solve infeasible.qp --solver " + solver);
    EXPECT_EQ(a.status, 0) << solver << " " << fingerprint(a.err);
    EXPECT_EQ(json::parse(a.out).at("status"), "infeasible") << solver;
    const Outcome b = gpmpc("qp solve indefinite.qp --solver " + solver);
    EXPECT_EQ(b.status, 0) << solver << " " << fingerprint(b.err);
    EXPECT_EQ(json::parse(b.out).at("status"), "not_convex") << solver;
  }
}

TEST_F(Cli, QpSolveErrorsNameTheProblemWithStatusTwo) {
  qp::dense::Qp small = qp::dense::Qp::sized(2, 1);
  qp::save_qp(small, (dir_ / "small.qp").string());
  std::string broken = qp::to_text(small);
  broken.replace(broken.find("f 2\n0 0"), 7, "f 2\n0 x");
  write(dir_ / "broken.qp", broken);
  write(dir_ / "neither.qp", "# a comment\ngpmpc.qp/1 banded\n");
  const struct {
    std::string args, expected;
  } cases[] = {
      {"qp solve broken.qp", "broken.qp: qp file line 10: expected a number (f), found 'x'"},
      {"qp solve neither.qp",
       "neither.qp: qp file line 2: expected 'gpmpc.qp/1 dense' or 'gpmpc.qp/1 stage', found "
       "'gpmpc.qp/1 banded'"},
      {"qp solve missing.qp", "cannot open QP file 'missing.qp'"},
      {"qp solve small.qp --solver riccati", "--solver riccati does not take a dense QP file"},
      {"qp solve small.qp --solver simplex", "--solver: unknown solver 'simplex'"},
      {"qp solve small.qp --warm ./.", "--warm: expected 2 characters of .lu, '/', 1 characters"},
      {"qp solve small.qp --warm .x/.", "--warm: character 2 is 'x'"},
      {"qp", "subcommand is required"},
  };
  for (const auto& c : cases) {
    const Outcome r = gpmpc(c.args);
    EXPECT_EQ(r.status, 2) << c.args;
    EXPECT_NE(r.err.find(c.expected), std::string::npos) << c.args << ": " << r.err;
    EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
    EXPECT_EQ(r.out, "") << c.args;
  }
}

}  // namespace
}  // namespace gpmpc
