/// \file
/// The `gpmpc.gp/1` model file: writing, and a reader that names the first problem it meets
/// (see docs/model-format.md).

#include "gpmpc/gp/model_file.hpp"

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <limits>
#include <nlohmann/json.hpp>
#include <sstream>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

namespace gpmpc {
namespace {

using json = nlohmann::json;

constexpr const char* kFormat = "gpmpc.gp/1";
constexpr const char* kKernel = "se_ard";

// ---------------------------------------------------------------------------------------------
// Writing. The layout is ours (one dictionary point per line, so a model diffs and reads well),
// but every number and string goes through nlohmann's serializer: it prints a double with the
// few digits (Grisu2, at most 17) that parse back to the same bits, which is what makes
// save → load → save byte-identical and a reloaded model predict bitwise the same.

std::string number(double x) { return json(x).dump(); }

template <typename Vec>
void write_row(std::ostringstream& out, const Vec& v) {
  out << '[';
  for (Index i = 0; i < v.size(); ++i) out << (i ? ", " : "") << number(v[i]);
  out << ']';
}

// ---------------------------------------------------------------------------------------------
// Reading. Every check throws std::invalid_argument("<field path>: <problem>"), with paths such
// as `outputs[1].lengthscales[0]`, so a user can find the culprit in a file of thousands of
// numbers.

[[noreturn]] void fail(const std::string& path, const std::string& problem) {
  throw std::invalid_argument(path.empty() ? problem : path + ": " + problem);
}

// A double for a message: the exact value, or "inf"/"nan", which JSON cannot spell.
std::string describe(double x) {
  if (std::isnan(x)) return "nan";
  if (std::isinf(x)) return x > 0 ? "inf" : "-inf";
  return number(x);
}

const json& field(const json& object, const char* key, const std::string& prefix) {
  const auto it = object.find(key);
  if (it == object.end()) fail(prefix + key, "missing field");
  return *it;
}

// Any JSON number (integer or floating point) that is finite. Huge literals such as 1e400
// parse to ±inf, so finiteness is checked here rather than assumed from the syntax.
double finite_number(const json& j, const std::string& path) {
  if (!j.is_number()) fail(path, std::string("expected a number, got ") + j.type_name());
  const double x = j.get<double>();
  if (!std::isfinite(x)) fail(path, "must be finite, got " + describe(x));
  return x;
}

const json& array(const json& j, const std::string& path) {
  if (!j.is_array()) fail(path, std::string("expected an array, got ") + j.type_name());
  return j;
}

void expect_size(const json& j, std::size_t expected, const std::string& path,
                 const std::string& what) {
  if (j.size() != expected)
    fail(path, "expected " + std::to_string(expected) + " values (" + what + "), got " +
                   std::to_string(j.size()));
}

void optional_string(const json& object, const char* key, const std::string& prefix) {
  const auto it = object.find(key);
  if (it != object.end() && !it->is_string())
    fail(prefix + key, std::string("expected a string, got ") + it->type_name());
}

Index read_input_dim(const json& root) {
  const json& j = field(root, "input_dim", "");
  // Only integer literals: "2.0" would be legal JSON but suggests a file written by hand with
  // a mistake elsewhere, and an integer field has no rounding question.
  if (j.is_number_unsigned()) {
    const auto d = j.get<std::uint64_t>();
    if (d >= 1 && d <= static_cast<std::uint64_t>(std::numeric_limits<int>::max()))
      return static_cast<Index>(d);
  } else if (j.is_number_integer() && j.get<std::int64_t>() >= 1) {
    return static_cast<Index>(j.get<std::int64_t>());
  }
  if (j.is_number()) fail("input_dim", "expected a positive integer, got " + j.dump());
  fail("input_dim", std::string("expected a positive integer, got ") + j.type_name());
}

// The optional prior mean m and output scale s of z = m + s·g; absent, they are 0 and 1.
OutputScaling read_scaling(const json& j, const std::string& dot,
                           const SeArdHyperparameters& hyper) {
  OutputScaling scaling;
  if (const auto it = j.find("prior_mean"); it != j.end())
    scaling.prior_mean = finite_number(*it, dot + "prior_mean");
  if (const auto it = j.find("output_scale"); it != j.end()) {
    const double s = finite_number(*it, dot + "output_scale");
    if (!(s > 0)) fail(dot + "output_scale", "must be > 0, got " + describe(s));
    // The variances of z are s²(σg² + σv²) at most: beyond that they would be infinite.
    if (!std::isfinite(s * s * (hyper.signal_variance() + hyper.noise_variance())))
      fail(dot + "output_scale",
           "output_scale^2 * (signal_std^2 + noise_std^2) overflows a double, got " + describe(s));
    scaling.output_scale = s;
  }
  return scaling;
}

// Whether a field is written: only when it differs from its default, bit for bit (a prior
// mean of -0.0 is written), so a model without a prior mean or scale has neither field.
// An array of `rows` arrays of `cols` finite numbers at `path`.
RowMatrixX<double> read_rows(const json& j, std::size_t cols, const std::string& path,
                             const std::string& what) {
  const json& rows = array(j, path);
  RowMatrixX<double> x(static_cast<Index>(rows.size()), static_cast<Index>(cols));
  for (std::size_t t = 0; t < rows.size(); ++t) {
    const std::string row_path = path + "[" + std::to_string(t) + "]";
    const json& row = array(rows[t], row_path);
    expect_size(row, cols, row_path, what);
    for (std::size_t d = 0; d < cols; ++d)
      x(static_cast<Index>(t), static_cast<Index>(d)) =
          finite_number(row[d], row_path + "[" + std::to_string(d) + "]");
  }
  return x;
}

// An array of `n` finite numbers at `path`.
VectorXd read_vector(const json& j, std::size_t n, const std::string& path,
                     const std::string& what) {
  const json& values = array(j, path);
  expect_size(values, n, path, what);
  VectorXd v(static_cast<Index>(n));
  for (std::size_t t = 0; t < n; ++t)
    v[static_cast<Index>(t)] = finite_number(values[t], path + "[" + std::to_string(t) + "]");
  return v;
}

// The inducing form of an output (docs/model-format.md, "Sparse outputs"): U, m and L_S.
GpOutput read_sparse_output(const json& j, SeArdHyperparameters hyper, const OutputScaling& scaling,
                            const std::string& dot) {
  const auto d = static_cast<std::size_t>(hyper.input_dim());
  RowMatrixX<double> u =
      read_rows(field(j, "inducing_inputs", dot), d, dot + "inducing_inputs", "input_dim");
  const auto m = static_cast<std::size_t>(u.rows());
  if (m == 0) fail(dot + "inducing_inputs", "needs at least one inducing input");
  InducingPosterior posterior;
  posterior.mean = read_vector(field(j, "inducing_mean", dot), m, dot + "inducing_mean",
                               "one per inducing input");
  const json& factor = array(field(j, "inducing_cov_cholesky", dot), dot + "inducing_cov_cholesky");
  expect_size(factor, m, dot + "inducing_cov_cholesky", "one row per inducing input");
  posterior.cov_cholesky =
      read_rows(factor, m, dot + "inducing_cov_cholesky", "one per inducing input");
  for (std::size_t r = 0; r < m; ++r) {
    const std::string path = dot + "inducing_cov_cholesky[" + std::to_string(r) + "]";
    const double diagonal = posterior.cov_cholesky(Index(r), Index(r));
    if (!(diagonal >= 0))
      fail(path + "[" + std::to_string(r) + "]",
           "the diagonal must be >= 0, got " + describe(diagonal));
    for (std::size_t c = r + 1; c < m; ++c)
      if (posterior.cov_cholesky(Index(r), Index(c)) != 0)
        fail(path + "[" + std::to_string(c) + "]",
             "must be 0: the factor is lower triangular, got " +
                 describe(posterior.cov_cholesky(Index(r), Index(c))));
  }
  try {
    return GpOutput(std::move(hyper), std::move(u), std::move(posterior), scaling);
  } catch (const std::invalid_argument& e) {
    fail(dot.substr(0, dot.size() - 1), e.what());
  }
}

// "key": [rows of m, one per line], at the indentation of an output's fields.
template <typename Mat>
void write_rows(std::ostringstream& out, const char* key, const Mat& m) {
  out << "      " << json(key).dump() << ": [";
  for (Index t = 0; t < m.rows(); ++t) {
    out << (t ? ",\n" : "\n") << "        ";
    write_row(out, m.row(t));
  }
  out << (m.rows() ? "\n      ]" : "]");
}

bool writes_prior_mean(double m) { return m != 0 || std::signbit(m); }
bool writes_output_scale(double s) { return s != 1; }

// The dictionary form of an output: its inputs and targets.
GpOutput read_dictionary_output(const json& j, SeArdHyperparameters hyper,
                                const OutputScaling& scaling, const std::string& dot) {
  const auto d = static_cast<std::size_t>(hyper.input_dim());
  RowMatrixX<double> x = read_rows(field(j, "inputs", dot), d, dot + "inputs", "input_dim");
  VectorXd z = read_vector(field(j, "targets", dot), static_cast<std::size_t>(x.rows()),
                           dot + "targets", "one per row of inputs");
  try {
    return GpOutput(std::move(hyper), std::move(x), std::move(z), scaling);
  } catch (const std::invalid_argument& e) {
    // Everything checkable field by field was checked above; what remains is a property of
    // the output as a whole (a Gram matrix that is not positive definite).
    fail(dot.substr(0, dot.size() - 1), e.what());
  }
}

// The factorisation of a loaded output: finite, and conditioned well enough that double
// precision resolves its variance.
void check_factorisation(const GpOutput& out, const std::string& prefix) {
  // Finite data can still give a factorisation that is not (β = K⁻¹Z overflowing for huge
  // targets over a nearly singular K): such a model would predict NaN, so it is refused.
  if (!out.cholesky_lower().allFinite() || !out.beta().allFinite() ||
      !out.gram_inverse().allFinite())
    fail(prefix,
         "the factorisation of the Gram matrix K (L, beta = K^-1 Z or K^-1) is not "
         "finite in double precision; rescale the targets or increase noise_std");
  const double condition = out.gram_condition();
  if (!(condition <= kMaxGramCondition) && out.sparse()) {
    std::ostringstream message;
    message << std::setprecision(3) << "Kuu of the inducing inputs has cond(Kuu) = " << condition
            << ", above the " << kMaxGramCondition
            << " that double precision resolves; remove inducing inputs that nearly coincide";
    fail(prefix, message.str());
  }
  if (!(condition <= kMaxGramCondition)) {
    const auto& h = out.hyperparameters();
    // cond₁(K) ≤ (Nσg² + σv²)·√N/σv² (‖K⁻¹‖₁ ≤ √N‖K⁻¹‖₂ ≤ √N/σv²): at this σv it is below
    // half the limit.
    const double n = double(out.size());
    const double noise_floor =
        std::sqrt(2 * n * std::sqrt(n) * h.signal_variance() / kMaxGramCondition);
    std::ostringstream message;
    message << std::setprecision(3)
            << "the Gram matrix K + noise_std^2 I has cond(K) = " << condition << ", above the "
            << kMaxGramCondition
            << " that double precision resolves (the rounding of the posterior variance "
               "would reach 1e-3 signal_std^2); raise noise_std to at least "
            << noise_floor << " or keep fewer points";
    fail(prefix, message.str());
  }
}

GpOutput read_output(const json& j, Index input_dim, std::size_t index) {
  const std::string prefix = "outputs[" + std::to_string(index) + "]";
  if (!j.is_object()) fail(prefix, std::string("expected an object, got ") + j.type_name());
  const std::string dot = prefix + ".";
  const auto d_expected = static_cast<std::size_t>(input_dim);

  const json& kernel = field(j, "kernel", dot);
  if (!kernel.is_string())
    fail(dot + "kernel", std::string("expected a string, got ") + kernel.type_name());
  if (kernel.get<std::string>() != kKernel)
    fail(dot + "kernel", "unknown kernel " + kernel.dump() + " (expected \"" + kKernel + "\")");
  optional_string(j, "name", dot);

  SeArdHyperparameters hyper;
  hyper.signal_std = finite_number(field(j, "signal_std", dot), dot + "signal_std");
  if (!(hyper.signal_std > 0))
    fail(dot + "signal_std", "must be > 0, got " + describe(hyper.signal_std));
  // The kernel scales by σg²: beyond 1.3e154 that overflows and the posterior is NaN.
  if (!std::isfinite(hyper.signal_variance()))
    fail(dot + "signal_std", "its square overflows a double, got " + describe(hyper.signal_std));

  const json& ell = array(field(j, "lengthscales", dot), dot + "lengthscales");
  expect_size(ell, d_expected, dot + "lengthscales", "input_dim");
  hyper.lengthscales.resize(input_dim);
  for (std::size_t d = 0; d < d_expected; ++d) {
    const std::string path = dot + "lengthscales[" + std::to_string(d) + "]";
    const double l = finite_number(ell[d], path);
    if (!(l > 0)) fail(path, "must be > 0, got " + describe(l));
    hyper.lengthscales[static_cast<Index>(d)] = l;
  }

  hyper.noise_std = finite_number(field(j, "noise_std", dot), dot + "noise_std");
  if (!(hyper.noise_std >= 0))
    fail(dot + "noise_std", "must be >= 0, got " + describe(hyper.noise_std));
  if (!std::isfinite(hyper.signal_variance() + hyper.noise_variance()))
    fail(dot + "noise_std",
         "signal_std^2 + noise_std^2 overflows a double, got " + describe(hyper.noise_std));

  const OutputScaling scaling = read_scaling(j, dot, hyper);

  GpOutput out;
  if (j.contains("inducing_inputs")) {
    for (const char* key : {"inputs", "targets"})
      if (j.contains(key))
        fail(dot + key, "a sparse output (inducing_inputs) has no dictionary inputs or targets");
    out = read_sparse_output(j, std::move(hyper), scaling, dot);
  } else {
    out = read_dictionary_output(j, std::move(hyper), scaling, dot);
  }
  check_factorisation(out, prefix);
  return out;
}

// Builds the document tree through nlohmann's SAX interface so that a parse failure can be
// reported with the field being read: nlohmann rejects a literal beyond the double range
// (1e400) as an error with no position, and "outputs[1].noise_std: ... 1e400" is what a user
// needs to fix it. Containers are only appended to after their open children are closed, so
// the pointers on the stack stay valid.
class TreeBuilder final : public nlohmann::json_sax<json> {
 public:
  explicit TreeBuilder(json& root) : root_(root) {}

  bool null() override { return put(nullptr) != nullptr; }
  bool boolean(bool b) override { return put(b) != nullptr; }
  bool number_integer(number_integer_t v) override { return put(v) != nullptr; }
  bool number_unsigned(number_unsigned_t v) override { return put(v) != nullptr; }
  bool number_float(number_float_t v, const string_t&) override { return put(v) != nullptr; }
  bool string(string_t& s) override { return put(std::move(s)) != nullptr; }
  bool binary(binary_t& b) override { return put(json::binary(std::move(b))) != nullptr; }
  bool start_object(std::size_t) override { return open(json::object()); }
  bool key(string_t& k) override {
    levels_.back().key = k;
    return true;
  }
  bool end_object() override { return close(); }
  bool start_array(std::size_t) override { return open(json::array()); }
  bool end_array() override { return close(); }

  bool parse_error(std::size_t position, const std::string& token,
                   const json::exception& e) override {
    error_position_ = position;
    error_token_ = token;
    error_id_ = e.id;
    error_text_ = e.what();
    // Where the failing value would have gone, e.g. "outputs[1].noise_std".
    // An open container is already the last element of its parent; the failing value of the
    // innermost level is not stored yet.
    error_path_.clear();
    for (std::size_t i = 0; i < levels_.size(); ++i) {
      const Level& level = levels_[i];
      if (level.node->is_object()) {
        if (level.key.empty()) continue;
        if (!error_path_.empty()) error_path_ += '.';
        error_path_ += level.key;
      } else {
        const std::size_t index = level.node->size() - (i + 1 < levels_.size() ? 1 : 0);
        error_path_ += "[" + std::to_string(index) + "]";
      }
    }
    return false;
  }

  /// The message for the failure that made parse_error() return false.
  std::string describe(const std::string& text) const {
    const std::size_t end = std::min(error_position_, text.size());
    std::size_t line = 1, line_start = 0;
    for (std::size_t i = 0; i < end; ++i)
      if (text[i] == '\n') ++line, line_start = i + 1;
    // nlohmann's position counts the bytes read, so it is the 1-based offset of the culprit.
    const std::string where = "line " + std::to_string(line) + ", column " +
                              std::to_string(end - line_start) + ", byte " +
                              std::to_string(error_position_);
    if (error_id_ == 406 && !error_path_.empty())  // number overflow
      return error_path_ + ": must be finite, got " + error_token_ +
             " (beyond the range of a double; " + where + ")";
    // Keep nlohmann's words, not its exception id or its own position prefix.
    std::string words = error_text_;
    if (words.rfind("[json.exception", 0) == 0 && words.find("] ") != std::string::npos)
      words.erase(0, words.find("] ") + 2);
    if (words.rfind("parse error", 0) == 0 && words.find(": ") != std::string::npos)
      words.erase(0, words.find(": ") + 2);
    return "invalid JSON at " + where + (error_path_.empty() ? "" : " (in " + error_path_ + ")") +
           ": " + words;
  }

 private:
  struct Level {
    json* node;
    std::string key;  // the member being read, when node is an object
  };

  template <typename Value>
  json* put(Value&& value) {
    if (levels_.empty()) {
      root_ = json(std::forward<Value>(value));
      return &root_;
    }
    Level& top = levels_.back();
    if (top.node->is_object()) {
      json& slot = (*top.node)[top.key];
      slot = json(std::forward<Value>(value));
      if (!slot.is_structured()) top.key.clear();  // a finished member is no longer "where"
      return &slot;
    }
    top.node->push_back(json(std::forward<Value>(value)));
    return &top.node->back();
  }
  bool open(json container) {
    levels_.push_back({put(std::move(container)), {}});
    return true;
  }
  bool close() {
    levels_.pop_back();
    if (!levels_.empty()) levels_.back().key.clear();
    return true;
  }

  json& root_;
  std::vector<Level> levels_;
  std::size_t error_position_ = 0;
  std::string error_token_;
  int error_id_ = 0;
  std::string error_text_;
  std::string error_path_;
};

}  // namespace

std::string to_json(const GpModel& model) {
  if (model.output_dim() == 0)
    throw std::invalid_argument("to_json: the model has no outputs (a file needs at least one)");
  std::ostringstream out;
  out << "{\n"
      << "  \"format\": " << json(kFormat).dump() << ",\n"
      << "  \"input_dim\": " << model.input_dim() << ",\n"
      << "  \"outputs\": [";
  for (Index i = 0; i < model.output_dim(); ++i) {
    const GpOutput& o = model.output(i);
    const SeArdHyperparameters& h = o.hyperparameters();
    out << (i ? ",\n" : "\n") << "    {\n"
        << "      \"kernel\": " << json(kKernel).dump() << ",\n"
        << "      \"signal_std\": " << number(h.signal_std) << ",\n"
        << "      \"lengthscales\": ";
    write_row(out, h.lengthscales);
    out << ",\n"
        << "      \"noise_std\": " << number(h.noise_std) << ",\n";
    if (writes_prior_mean(o.prior_mean()))
      out << "      \"prior_mean\": " << number(o.prior_mean()) << ",\n";
    if (writes_output_scale(o.output_scale()))
      out << "      \"output_scale\": " << number(o.output_scale()) << ",\n";
    if (o.sparse()) {
      const InducingPosterior posterior = o.inducing_posterior();
      write_rows(out, "inducing_inputs", o.inputs());
      out << ",\n      \"inducing_mean\": ";
      write_row(out, posterior.mean);
      out << ",\n";
      write_rows(out, "inducing_cov_cholesky", posterior.cov_cholesky);
    } else {
      write_rows(out, "inputs", o.inputs());
      out << ",\n      \"targets\": ";
      write_row(out, o.targets());
    }
    out << "\n    }";
  }
  out << "\n  ]\n}\n";
  return out.str();
}

GpModel from_json(const std::string& text) {
  json root;
  TreeBuilder builder(root);
  if (!json::sax_parse(text, &builder)) throw std::invalid_argument(builder.describe(text));
  if (!root.is_object())
    fail("", std::string("expected a JSON object at the top level, got ") + root.type_name());

  const auto format = root.find("format");
  if (format == root.end())
    fail("format", std::string("missing field (expected \"") + kFormat + "\")");
  if (!format->is_string())
    fail("format", std::string("expected a string, got ") + format->type_name());
  if (format->get<std::string>() != kFormat)
    fail("format", "unsupported format " + format->dump() + " (expected \"" + kFormat + "\")");
  optional_string(root, "description", "");

  const Index input_dim = read_input_dim(root);
  const json& outputs = array(field(root, "outputs", ""), "outputs");
  if (outputs.empty()) fail("outputs", "empty (a model needs at least one output)");

  std::vector<GpOutput> read;
  read.reserve(outputs.size());
  for (std::size_t i = 0; i < outputs.size(); ++i)
    read.push_back(read_output(outputs[i], input_dim, i));
  return GpModel(std::move(read));
}

void save_model(const GpModel& model, const std::string& path) {
  const std::string text = to_json(model);
  std::ofstream file(path, std::ios::binary | std::ios::trunc);
  if (!file)
    throw std::runtime_error("cannot write model file '" + path + "': " + std::strerror(errno));
  file << text;
  file.close();
  if (!file) throw std::runtime_error("error while writing model file '" + path + "'");
}

GpModel load_model(const std::string& path) {
  // A directory opens "successfully" as a stream and then reads as empty: say what it is.
  std::error_code ec;
  if (std::filesystem::is_directory(path, ec))
    throw std::runtime_error("cannot open model file '" + path + "': it is a directory");
  std::ifstream file(path, std::ios::binary);
  if (!file)
    throw std::runtime_error("cannot open model file '" + path + "': " + std::strerror(errno));
  std::ostringstream text;
  text << file.rdbuf();
  if (file.bad()) throw std::runtime_error("error while reading model file '" + path + "'");
  try {
    return from_json(text.str());
  } catch (const std::invalid_argument& e) {
    throw std::invalid_argument(path + ": " + e.what());
  }
}

}  // namespace gpmpc
