// Strict parsing of the numbers and CSV tables the `gpmpc` tool reads.

#include "csv.hpp"

#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <sstream>
#include <system_error>

namespace gpmpc::cli {
namespace {

std::string_view trim(std::string_view s) {
  const auto first = s.find_first_not_of(" \t");
  if (first == std::string_view::npos) return {};
  const auto last = s.find_last_not_of(" \t");
  return s.substr(first, last - first + 1);
}

std::vector<std::string_view> split(std::string_view line, char separator) {
  std::vector<std::string_view> fields;
  std::size_t start = 0;
  for (;;) {
    const auto end = line.find(separator, start);
    fields.push_back(trim(line.substr(start, end == std::string_view::npos ? end : end - start)));
    if (end == std::string_view::npos) return fields;
    start = end + 1;
  }
}

std::string join(const std::vector<std::string>& names) {
  std::string out;
  for (const auto& n : names) out += (out.empty() ? "" : ", ") + n;
  return out;
}

// An input file opened for reading, or standard input for kStdinPath.
class Source {
 public:
  Source(const std::string& path, const std::string& what)
      : path_(path), subject_(what.empty() ? "" : what + " ") {
    if (path == kStdinPath) return;
    // A directory opens "successfully" as a stream and then reads as empty: say what it is.
    std::error_code ec;
    if (std::filesystem::is_directory(path, ec))
      throw InputError("cannot open " + subject_ + "'" + path + "': it is a directory");
    file_.open(path, std::ios::binary);
    if (!file_)
      throw InputError("cannot open " + subject_ + "'" + path + "': " + std::strerror(errno));
  }

  std::istream& stream() { return file_.is_open() ? static_cast<std::istream&>(file_) : std::cin; }

  void check_read() {
    if (stream().bad())
      throw InputError("error while reading " + subject_ + "'" + display_name(path_) + "'");
  }

 private:
  std::string path_, subject_;
  std::ifstream file_;
};

// Calls record(line_number, "<path>:<line>: ", fields) for every line of `source` that is
// neither blank nor a '#' comment, after removing a UTF-8 byte-order mark, '\r' line ends and
// the spaces around each field.
template <typename Record>
void for_each_record(Source& source, const std::string& name, Record&& record) {
  std::string raw;
  for (std::size_t line_number = 1; std::getline(source.stream(), raw); ++line_number) {
    std::string_view line = raw;
    if (line_number == 1 && line.substr(0, 3) == "\xEF\xBB\xBF") line.remove_prefix(3);  // BOM
    if (!line.empty() && line.back() == '\r') line.remove_suffix(1);  // files from Windows
    line = trim(line);
    if (line.empty() || line[0] == '#') continue;
    record(line_number, name + ":" + std::to_string(line_number) + ": ", split(line, ','));
  }
  source.check_read();
}

bool all_numbers(const std::vector<std::string_view>& fields) {
  double ignored = 0;
  for (const std::string_view field : fields)
    if (!parse_number(field, ignored)) return false;
  return true;
}

bool is_index(std::string_view token) {
  return !token.empty() && token.size() < 10 &&
         token.find_first_not_of("0123456789") == std::string_view::npos;
}

}  // namespace

bool parse_number(std::string_view token, double& value) {
  // from_chars rather than strtod: no locale, no leading spaces, no hex, and it tells where
  // it stopped, so "1.5x" or "1,5" cannot pass as 1.5 or 1.
  if (token.size() > 1 && token[0] == '+' && token[1] != '-' && token[1] != '+')
    token.remove_prefix(1);
  if (token.empty()) return false;
  const char* end = token.data() + token.size();
  const auto [ptr, ec] = std::from_chars(token.data(), end, value, std::chars_format::general);
  return ec == std::errc() && ptr == end && std::isfinite(value);
}

std::vector<double> parse_number_list(const std::string& text, const std::string& what) {
  std::vector<double> values;
  const auto tokens = split(text, ',');
  for (std::size_t k = 0; k < tokens.size(); ++k) {
    double v = 0;
    if (!parse_number(tokens[k], v)) {
      if (tokens.size() == 1 && tokens[k].empty()) throw InputError(what + ": no values given");
      throw InputError(what + ": value " + std::to_string(k + 1) + " ('" + std::string(tokens[k]) +
                       "') is not a finite number");
    }
    values.push_back(v);
  }
  return values;
}

std::string display_name(const std::string& path) { return path == kStdinPath ? "<stdin>" : path; }

std::string read_text(const std::string& path, const std::string& what) {
  Source source(path, what);
  std::ostringstream text;
  text << source.stream().rdbuf();
  source.check_read();
  return text.str();
}

CsvTable read_csv(const std::string& path) {
  Source source(path, "");
  CsvTable table;
  table.path = display_name(path);
  std::vector<double> values;  // row-major, grown line by line
  std::size_t rows = 0;
  for_each_record(
      source, table.path,
      [&](std::size_t, const std::string& where, const std::vector<std::string_view>& fields) {
        if (table.columns.empty()) {
          for (std::size_t c = 0; c < fields.size(); ++c) {
            std::string_view name = fields[c];
            if (name.size() >= 2 && name.front() == '"' && name.back() == '"')
              name = name.substr(1, name.size() - 2);
            if (name.empty())
              throw InputError(where + "column " + std::to_string(c) +
                               " of the header has no name");
            table.columns.emplace_back(name);
          }
          // A file without a header would silently lose its first data row.
          if (all_numbers(fields))
            throw InputError(where + "expected a header row of column names, got numbers");
          return;
        }
        if (fields.size() != table.columns.size())
          throw InputError(where + "expected " + std::to_string(table.columns.size()) +
                           " fields (as in the header), got " + std::to_string(fields.size()));
        for (std::size_t c = 0; c < fields.size(); ++c) {
          double v = 0;
          if (!parse_number(fields[c], v))
            throw InputError(where + "column '" + table.columns[c] + "': '" +
                             std::string(fields[c]) + "' is not a finite number");
          values.push_back(v);
        }
        ++rows;
      });
  if (table.columns.empty()) throw InputError(table.path + ": no header row (the file is empty)");
  if (rows == 0) throw InputError(table.path + ": no data rows after the header");

  table.values = Eigen::Map<const RowMatrixX<double>>(values.data(), static_cast<Index>(rows),
                                                      static_cast<Index>(table.columns.size()));
  return table;
}

RowMatrixX<double> read_points(const std::string& path, Index dim) {
  Source source(path, "");
  const std::string name = display_name(path);
  const auto expected = static_cast<std::size_t>(dim);
  std::vector<std::string> header;
  std::vector<double> values;  // row-major, grown line by line
  bool first = true;
  for_each_record(
      source, name,
      [&](std::size_t, const std::string& where, const std::vector<std::string_view>& fields) {
        const bool is_header = first && !all_numbers(fields);
        first = false;
        if (fields.size() != expected)
          throw InputError(where + "expected " + std::to_string(dim) +
                           (dim == 1 ? " field" : " fields") + " (model input_dim), got " +
                           std::to_string(fields.size()) + (is_header ? " in the header" : ""));
        if (is_header) {
          header.assign(fields.begin(), fields.end());
          return;
        }
        for (std::size_t c = 0; c < fields.size(); ++c) {
          double v = 0;
          if (!parse_number(fields[c], v))
            throw InputError(where + "column " + std::to_string(c + 1) +
                             (header.empty() ? "" : " ('" + header[c] + "')") + ": '" +
                             std::string(fields[c]) + "' is not a finite number");
          values.push_back(v);
        }
      });
  if (values.empty()) throw InputError(name + ": no points");
  return Eigen::Map<const RowMatrixX<double>>(values.data(),
                                              static_cast<Index>(values.size() / expected), dim);
}

std::vector<Index> resolve_columns(const CsvTable& table, const std::string& spec,
                                   const std::string& option) {
  std::vector<Index> indices;
  const auto tokens = split(spec, ',');
  for (const std::string_view token : tokens) {
    if (token.empty()) throw InputError(option + ": empty column name in '" + spec + "'");
    Index found = -1;
    for (std::size_t c = 0; c < table.columns.size(); ++c) {
      if (table.columns[c] != token) continue;
      if (found >= 0)
        throw InputError(option + ": column name '" + std::string(token) + "' appears twice in " +
                         "the header of " + table.path + "; use its 0-based index");
      found = static_cast<Index>(c);
    }
    if (found < 0 && is_index(token)) {
      const long index = std::stol(std::string(token));
      if (index >= static_cast<long>(table.columns.size()))
        throw InputError(option + ": column index " + std::string(token) + " is out of range (" +
                         table.path + " has " + std::to_string(table.columns.size()) + " columns)");
      found = static_cast<Index>(index);
    }
    if (found < 0)
      throw InputError(option + ": no column '" + std::string(token) + "' in " + table.path +
                       " (columns: " + join(table.columns) + ")");
    for (const Index i : indices)
      if (i == found)
        throw InputError(option + ": column '" + table.columns[std::size_t(found)] +
                         "' is given twice");
    indices.push_back(found);
  }
  return indices;
}

}  // namespace gpmpc::cli
