// Reading and writing `gpmpc.qp/1` files (qp/qp_file.hpp).
#include "gpmpc/qp/qp_file.hpp"

#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

namespace gpmpc::qp {

namespace {

void put_number(std::string& out, double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.17g", v);
  out += buf;
}

void put_vector(std::string& out, const char* name, const VectorXd& v) {
  out += name;
  out += ' ' + std::to_string(v.size()) + '\n';
  if (v.size() == 0) return;
  for (Index k = 0; k < v.size(); ++k) {
    if (k > 0) out += ' ';
    put_number(out, v[k]);
  }
  out += '\n';
}

void put_matrix(std::string& out, const char* name, const MatrixXd& M) {
  out += name;
  out += ' ' + std::to_string(M.rows()) + ' ' + std::to_string(M.cols()) + '\n';
  if (M.cols() == 0) return;
  for (Index i = 0; i < M.rows(); ++i) {
    for (Index j = 0; j < M.cols(); ++j) {
      if (j > 0) out += ' ';
      put_number(out, M(i, j));
    }
    out += '\n';
  }
}

/// Line-oriented strict reader; blank lines and lines starting with '#' are skipped.
class Reader {
 public:
  explicit Reader(const std::string& text) {
    std::istringstream in(text);
    std::string line;
    int number = 0;
    while (std::getline(in, line)) {
      ++number;
      if (!line.empty() && line.back() == '\r') line.pop_back();
      const auto first = line.find_first_not_of(" \t");
      if (first == std::string::npos || line[first] == '#') continue;
      lines_.emplace_back(number, line);
    }
    last_line_ = number;
    // bytes_after_[k]: the characters of lines k, k+1, … (bounds what a declared size can hold).
    bytes_after_.assign(lines_.size() + 1, 0);
    for (std::size_t k = lines_.size(); k-- > 0;)
      bytes_after_[k] = bytes_after_[k + 1] + lines_[k].second.size() + 1;
  }

  /// Fails unless the rest of the file can hold `rows` lines of `cols` numbers each (a number
  /// and its separator take at least two characters): a declared size is checked against the
  /// text before anything of that size is allocated, so a corrupt size is a parse error, never
  /// an attempt to allocate petabytes.
  void expect_room(Index rows, Index cols, const std::string& header) const {
    if (rows <= 0 || cols <= 0) return;
    const auto lines_left = static_cast<Index>(lines_.size() - pos_);
    const auto room = static_cast<Index>(bytes_after_[pos_] / 2);
    if (rows > lines_left || cols > room || rows > room / cols)
      fail(line_, "'" + header + "' declares more numbers than the rest of the file holds");
  }
  /// Fails unless at least `count` more lines follow (each stage of a horizon needs some).
  void expect_lines(Index count, const std::string& what) const {
    if (count > static_cast<Index>(lines_.size() - pos_))
      fail(line_, what + " " + std::to_string(count) + " is more than the rest of the file holds");
  }

  /// Next line split in tokens; throws "expected <what>, found end of file" at the end.
  std::vector<std::string> next(const std::string& what) {
    if (pos_ >= lines_.size()) fail(last_line_, "expected " + what + ", found end of file");
    line_ = lines_[pos_].first;
    std::istringstream in(lines_[pos_++].second);
    std::vector<std::string> tokens;
    std::string t;
    while (in >> t) tokens.push_back(t);
    return tokens;
  }

  /// Reads "keyword" and returns nothing else on the line.
  void keyword(const std::string& word) {
    const auto t = next("'" + word + "'");
    if (t.size() != 1 || t[0] != word)
      fail(line_, "expected '" + word + "', found '" + join(t) + "'");
  }

  /// Reads "name <integer>" (a size or index).
  Index integer(const std::string& name) {
    const auto t = next("'" + name + " <integer>'");
    Index v = 0;
    if (t.size() != 2 || t[0] != name || !to_index(t[1], v) || v < 0)
      fail(line_, "expected '" + name + " <non-negative integer>', found '" + join(t) + "'");
    return v;
  }

  /// Reads "name <double>".
  double scalar(const std::string& name) {
    const auto t = next("'" + name + " <number>'");
    double v = 0.0;
    if (t.size() != 2 || t[0] != name || !to_double(t[1], v))
      fail(line_, "expected '" + name + " <number>', found '" + join(t) + "'");
    return v;
  }

  /// Reads "name <size>" and the values line; size must equal `size`.
  VectorXd vector(const std::string& name, Index size) {
    const std::string header = name + " " + std::to_string(size);
    const auto t = next("'" + header + "'");
    Index s = -1;
    if (t.size() != 2 || t[0] != name || !to_index(t[1], s) || s != size)
      fail(line_, "expected '" + header + "', found '" + join(t) + "'");
    expect_room(1, size, header);
    VectorXd v(size);
    if (size > 0) numbers(name, v.data(), size, 1);
    return v;
  }

  /// Reads "name <rows> <cols>" and the rows; rows < 0 accepts any row count (a per-stage
  /// constraint count), cols must match.
  MatrixXd matrix(const std::string& name, Index rows, Index cols) {
    const std::string header = name + " " +
                               (rows < 0 ? std::string("<rows>") : std::to_string(rows)) + " " +
                               std::to_string(cols);
    const auto t = next("'" + header + "'");
    Index r = -1, c = -1;
    if (t.size() != 3 || t[0] != name || !to_index(t[1], r) || !to_index(t[2], c) || r < 0 ||
        (rows >= 0 && r != rows) || c != cols)
      fail(line_, "expected '" + header + "', found '" + join(t) + "'");
    expect_room(r, c, join(t));
    MatrixXd M(r, c);
    if (c > 0)
      for (Index i = 0; i < r; ++i) numbers(name + " row " + std::to_string(i), &M(i, 0), c, r);
    return M;
  }

  /// Reads an optional matrix that is either 0×0 or rows×cols (the cross weight S).
  MatrixXd optional_matrix(const std::string& name, Index rows, Index cols) {
    const std::size_t save = pos_;
    const auto t = next("'" + name + "'");
    pos_ = save;
    if (t.size() == 3 && t[0] == name && t[1] == "0" && t[2] == "0") {
      next(name);
      return MatrixXd(0, 0);
    }
    return matrix(name, rows, cols);
  }

  /// Reads "name <size>" and the entries if the next line starts with `name`; otherwise reads
  /// nothing and returns an empty vector.
  VectorXd optional_vector(const std::string& name, Index size) {
    if (pos_ >= lines_.size()) return VectorXd(0);
    const std::size_t save = pos_;
    const auto t = next("'" + name + "'");
    pos_ = save;
    if (t.empty() || t[0] != name) return VectorXd(0);
    return vector(name, size);
  }

  void end() {
    keyword("end");
    if (pos_ < lines_.size())
      fail(lines_[pos_].first,
           "expected end of file after 'end', found '" + lines_[pos_].second + "'");
  }

  [[noreturn]] static void fail(int line, const std::string& what) {
    throw std::invalid_argument("qp file line " + std::to_string(line) + ": " + what);
  }
  int line() const { return line_; }

 private:
  /// One line of `count` numbers stored with stride `stride`.
  void numbers(const std::string& what, double* out, Index count, Index stride) {
    const auto t = next(std::to_string(count) + " numbers (" + what + ")");
    if (static_cast<Index>(t.size()) != count)
      fail(line_, "expected " + std::to_string(count) + " numbers (" + what + "), found " +
                      std::to_string(t.size()));
    for (Index k = 0; k < count; ++k)
      if (!to_double(t[static_cast<std::size_t>(k)], out[k * stride]))
        fail(line_,
             "expected a number (" + what + "), found '" + t[static_cast<std::size_t>(k)] + "'");
  }
  static bool to_double(const std::string& s, double& v) {
    const char* begin = s.c_str();
    char* end = nullptr;
    errno = 0;
    v = std::strtod(begin, &end);
    // ERANGE on underflow still returns the correctly rounded subnormal/zero: accept it.
    return end != begin && *end == '\0';
  }
  static bool to_index(const std::string& s, Index& v) {
    if (s.empty() || s.size() > 15) return false;
    for (char ch : s)
      if (ch < '0' || ch > '9') return false;
    v = static_cast<Index>(std::stoll(s));
    return true;
  }
  static std::string join(const std::vector<std::string>& t) {
    std::string s;
    for (const auto& x : t) s += (s.empty() ? "" : " ") + x;
    return s;
  }

  std::vector<std::pair<int, std::string>> lines_;
  std::vector<std::size_t> bytes_after_;
  std::size_t pos_ = 0;
  int line_ = 0, last_line_ = 0;
};

void read_header(Reader& r, const char* kind) {
  const auto t = r.next("'gpmpc.qp/1 " + std::string(kind) + "'");
  if (t.size() != 2 || t[0] != "gpmpc.qp/1" || t[1] != kind)
    Reader::fail(r.line(), "expected 'gpmpc.qp/1 " + std::string(kind) + "', found '" +
                               (t.empty() ? std::string() : t[0]) +
                               (t.size() > 1 ? " " + t[1] : "") + "'");
}

std::string read_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw std::runtime_error("cannot open QP file '" + path + "'");
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

void write_file(const std::string& path, const std::string& text) {
  std::ofstream out(path, std::ios::binary);
  out << text;
  if (!out) throw std::runtime_error("cannot write QP file '" + path + "'");
}

}  // namespace

std::string to_text(const dense::Qp& qp) {
  std::string out = "gpmpc.qp/1 dense\n";
  out += "# min 1/2 x'Hx + f'x + constant  s.t.  lower <= A x <= upper,  lb <= x <= ub\n";
  out += "n " + std::to_string(qp.n()) + "\nm " + std::to_string(qp.m()) + "\nconstant ";
  put_number(out, qp.constant);
  out += '\n';
  put_matrix(out, "H", qp.H);
  put_vector(out, "f", qp.f);
  put_matrix(out, "A", qp.A);
  put_vector(out, "lower", qp.lower);
  put_vector(out, "upper", qp.upper);
  put_vector(out, "lb", qp.lb);
  put_vector(out, "ub", qp.ub);
  out += "end\n";
  return out;
}

std::string to_text(const StageQp& qp) {
  std::string out = "gpmpc.qp/1 stage\n";
  out += "nx " + std::to_string(qp.nx) + "\nnu " + std::to_string(qp.nu) + "\nhorizon " +
         std::to_string(qp.horizon()) + '\n';
  put_vector(out, "x0", qp.x0);
  for (Index i = 0; i < qp.horizon(); ++i) {
    const Stage& s = qp.stages[static_cast<std::size_t>(i)];
    out += "stage " + std::to_string(i) + '\n';
    put_matrix(out, "A", s.A);
    put_matrix(out, "B", s.B);
    put_vector(out, "c", s.c);
    put_matrix(out, "Q", s.Q);
    put_matrix(out, "R", s.R);
    if (s.S.size() == 0)
      out += "S 0 0\n";
    else
      put_matrix(out, "S", s.S);  // 0×0: no cross term
    put_vector(out, "q", s.q);
    put_vector(out, "r", s.r);
    put_matrix(out, "D", s.D);
    put_matrix(out, "E", s.E);
    put_vector(out, "lower", s.lower);
    put_vector(out, "upper", s.upper);
    put_vector(out, "u_lower", s.u_lower);
    put_vector(out, "u_upper", s.u_upper);
    put_vector(out, "x_lower", s.x_lower);
    put_vector(out, "x_upper", s.x_upper);
    if (s.soft_linear.size() != 0 || s.soft_quadratic.size() != 0) {
      put_vector(out, "soft_linear", s.soft_linear);  // only for stages with soft weights
      put_vector(out, "soft_quadratic", s.soft_quadratic);
    }
  }
  const TerminalStage& t = qp.terminal;
  out += "terminal\n";
  put_matrix(out, "Q", t.Q);
  put_vector(out, "q", t.q);
  put_matrix(out, "D", t.D);
  put_vector(out, "lower", t.lower);
  put_vector(out, "upper", t.upper);
  put_vector(out, "x_lower", t.x_lower);
  put_vector(out, "x_upper", t.x_upper);
  if (t.soft_linear.size() != 0 || t.soft_quadratic.size() != 0) {
    put_vector(out, "soft_linear", t.soft_linear);
    put_vector(out, "soft_quadratic", t.soft_quadratic);
  }
  out += "end\n";
  return out;
}

QpFileForm qp_file_form(const std::string& text) {
  Reader r(text);
  const char* expected = "'gpmpc.qp/1 dense' or 'gpmpc.qp/1 stage'";
  const auto t = r.next(expected);
  if (t.size() == 2 && t[0] == "gpmpc.qp/1" && t[1] == "dense") return QpFileForm::dense;
  if (t.size() == 2 && t[0] == "gpmpc.qp/1" && t[1] == "stage") return QpFileForm::stage;
  std::string found;
  for (const std::string& token : t) found += (found.empty() ? "" : " ") + token;
  Reader::fail(r.line(), std::string("expected ") + expected + ", found '" + found + "'");
}

dense::Qp dense_qp_from_text(const std::string& text) {
  Reader r(text);
  read_header(r, "dense");
  dense::Qp qp;
  const Index n = r.integer("n"), m = r.integer("m");
  qp.constant = r.scalar("constant");
  qp.H = r.matrix("H", n, n);
  qp.f = r.vector("f", n);
  qp.A = r.matrix("A", m, n);
  qp.lower = r.vector("lower", m);
  qp.upper = r.vector("upper", m);
  qp.lb = r.vector("lb", n);
  qp.ub = r.vector("ub", n);
  r.end();
  return qp;
}

StageQp stage_qp_from_text(const std::string& text) {
  Reader r(text);
  read_header(r, "stage");
  StageQp qp;
  qp.nx = r.integer("nx");
  qp.nu = r.integer("nu");
  const Index N = r.integer("horizon");
  r.expect_lines(N, "horizon");
  const Index nx = qp.nx, nu = qp.nu;
  qp.x0 = r.vector("x0", nx);
  // Grown stage by stage: memory follows the text read, whatever the declared horizon.
  for (Index i = 0; i < N; ++i) {
    Stage& s = qp.stages.emplace_back();
    const Index index = r.integer("stage");
    if (index != i)
      Reader::fail(r.line(), "expected 'stage " + std::to_string(i) + "', found 'stage " +
                                 std::to_string(index) + "'");
    s.A = r.matrix("A", nx, nx);
    s.B = r.matrix("B", nx, nu);
    s.c = r.vector("c", nx);
    s.Q = r.matrix("Q", nx, nx);
    s.R = r.matrix("R", nu, nu);
    s.S = r.optional_matrix("S", nu, nx);
    s.q = r.vector("q", nx);
    s.r = r.vector("r", nu);
    s.D = r.matrix("D", -1, nx);
    const Index nc = s.D.rows();
    s.E = r.matrix("E", nc, nu);
    s.lower = r.vector("lower", nc);
    s.upper = r.vector("upper", nc);
    s.u_lower = r.vector("u_lower", nu);
    s.u_upper = r.vector("u_upper", nu);
    s.x_lower = r.vector("x_lower", nx);
    s.x_upper = r.vector("x_upper", nx);
    s.soft_linear = r.optional_vector("soft_linear", nc);
    s.soft_quadratic = r.optional_vector("soft_quadratic", nc);
  }
  r.keyword("terminal");
  TerminalStage& t = qp.terminal;
  t.Q = r.matrix("Q", nx, nx);
  t.q = r.vector("q", nx);
  t.D = r.matrix("D", -1, nx);
  t.lower = r.vector("lower", t.D.rows());
  t.upper = r.vector("upper", t.D.rows());
  t.x_lower = r.vector("x_lower", nx);
  t.x_upper = r.vector("x_upper", nx);
  t.soft_linear = r.optional_vector("soft_linear", t.D.rows());
  t.soft_quadratic = r.optional_vector("soft_quadratic", t.D.rows());
  r.end();
  return qp;
}

void save_qp(const dense::Qp& qp, const std::string& path) { write_file(path, to_text(qp)); }

void save_qp(const StageQp& qp, const std::string& path) { write_file(path, to_text(qp)); }

dense::Qp load_dense_qp(const std::string& path) {
  try {
    return dense_qp_from_text(read_file(path));
  } catch (const std::invalid_argument& e) {
    throw std::invalid_argument(path + ": " + e.what());
  }
}

StageQp load_stage_qp(const std::string& path) {
  try {
    return stage_qp_from_text(read_file(path));
  } catch (const std::invalid_argument& e) {
    throw std::invalid_argument(path + ": " + e.what());
  }
}

}  // namespace gpmpc::qp
