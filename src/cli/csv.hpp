/// \file
/// Text input of the `gpmpc` command-line tool: strict numbers, number lists and CSV tables.
/// Private to the tool; see docs/cli.md for the rules a user sees.
#pragma once

#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

#include "gpmpc/fwd.hpp"

namespace gpmpc::cli {

/// A problem with what the user gave us (an argument, a file, its contents). The tool prints
/// its message as one line and exits with status 2; anything else is a failure of the tool.
struct InputError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

/// Parses `token` as a finite decimal number, strictly: the whole token must be the number
/// (an optional leading '+' is allowed; spaces, hex, "nan", "inf" and overflow are not).
/// Locale-independent. \returns false if it is not such a number.
bool parse_number(std::string_view token, double& value);

/// Parses "v1,v2,…" (spaces around values allowed) into finite numbers.
/// \throws InputError "<what>: value k ('tok') is not a finite number" (k counted from 1).
std::vector<double> parse_number_list(const std::string& text, const std::string& what);

/// A numeric CSV file: column names from its header row and one row of values per data line.
struct CsvTable {
  std::string path;                  ///< The file it came from (for messages).
  std::vector<std::string> columns;  ///< Header names, in file order.
  RowMatrixX<double> values;         ///< rows × columns.
};

/// The path that means standard input wherever the tool reads a file.
inline constexpr const char* kStdinPath = "-";

/// How messages name `path`: "<stdin>" for kStdinPath, otherwise the path itself.
std::string display_name(const std::string& path);

/// The whole content of `path` (kStdinPath: standard input, read to its end).
/// \throws InputError "cannot open <what> '<path>': <reason>" for a missing, unreadable or
///         directory path, and "error while reading <what> '<path>'" for a failed read.
std::string read_text(const std::string& path, const std::string& what);

/// Reads a comma-separated file (kStdinPath: standard input) whose first line (after blank and '#'
/// comment lines, which are skipped anywhere) is a header of column names and whose other lines
/// hold one finite number per column. Header names may be double-quoted; quoting inside data is not
/// supported. \throws InputError "<path>:<line>: <problem>" for an unreadable file, a missing or
/// numeric
///         header, a line with the wrong number of fields, a field that is not a finite
///         number, or a file without data rows.
CsvTable read_csv(const std::string& path);

/// Reads points of `dim` coordinates, one per line, from a comma-separated file (kStdinPath:
/// standard input). The first line that is neither blank nor a comment is a header (and
/// skipped) if it is not all numbers; blank and '#' lines are skipped as in read_csv.
/// \returns points × dim.
/// \throws InputError "<path>:<line>: <problem>" for a line with other than `dim` fields or a
///         field that is not a finite number (naming its 1-based column, and its header name
///         if there is one), and "<path>: no points" for a file without data lines.
RowMatrixX<double> read_points(const std::string& path, Index dim);

/// Resolves "name1,name2,…" against the table's header. A token that names no column but is a
/// non-negative integer is taken as a 0-based column index. `option` prefixes messages.
/// \throws InputError for an empty list, an unknown or ambiguous name, an index out of range,
///         or a column given twice.
std::vector<Index> resolve_columns(const CsvTable& table, const std::string& spec,
                                   const std::string& option);

}  // namespace gpmpc::cli
