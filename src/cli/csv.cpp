// Strict parsing of the numbers and CSV tables the `gpmpc` tool reads.

#include "csv.hpp"

#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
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

CsvTable read_csv(const std::string& path) {
  std::error_code ec;
  if (std::filesystem::is_directory(path, ec))
    throw InputError("cannot open '" + path + "': it is a directory");
  std::ifstream file(path, std::ios::binary);
  if (!file) throw InputError("cannot open '" + path + "': " + std::strerror(errno));

  CsvTable table;
  table.path = path;
  std::vector<double> values;  // row-major, grown line by line
  std::size_t rows = 0;
  std::string raw;
  for (std::size_t line_number = 1; std::getline(file, raw); ++line_number) {
    std::string_view line = raw;
    if (line_number == 1 && line.substr(0, 3) == "\xEF\xBB\xBF") line.remove_prefix(3);  // BOM
    if (!line.empty() && line.back() == '\r') line.remove_suffix(1);  // files from Windows
    line = trim(line);
    if (line.empty() || line[0] == '#') continue;
    const std::string where = path + ":" + std::to_string(line_number) + ": ";
    const auto fields = split(line, ',');

    if (table.columns.empty()) {
      bool all_numbers = true;
      for (std::size_t c = 0; c < fields.size(); ++c) {
        std::string_view name = fields[c];
        if (name.size() >= 2 && name.front() == '"' && name.back() == '"')
          name = name.substr(1, name.size() - 2);
        if (name.empty())
          throw InputError(where + "column " + std::to_string(c) + " of the header has no name");
        double ignored = 0;
        all_numbers = all_numbers && parse_number(name, ignored);
        table.columns.emplace_back(name);
      }
      // A file without a header would silently lose its first data row.
      if (all_numbers)
        throw InputError(where + "expected a header row of column names, got numbers");
      continue;
    }

    if (fields.size() != table.columns.size())
      throw InputError(where + "expected " + std::to_string(table.columns.size()) +
                       " fields (as in the header), got " + std::to_string(fields.size()));
    for (std::size_t c = 0; c < fields.size(); ++c) {
      double v = 0;
      if (!parse_number(fields[c], v))
        throw InputError(where + "column '" + table.columns[c] + "': '" + std::string(fields[c]) +
                         "' is not a finite number");
      values.push_back(v);
    }
    ++rows;
  }
  if (file.bad()) throw InputError("error while reading '" + path + "'");
  if (table.columns.empty()) throw InputError(path + ": no header row (the file is empty)");
  if (rows == 0) throw InputError(path + ": no data rows after the header");

  table.values = Eigen::Map<const RowMatrixX<double>>(values.data(), static_cast<Index>(rows),
                                                      static_cast<Index>(table.columns.size()));
  return table;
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
