// Small strict helpers the dataset readers share: whole-token number parsing, line splitting,
// rotation checks and error messages that name the file and line.
#pragma once

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "algo/core/result.h"

namespace diminish::hal::text {

// The whole file as text.
Result<std::string> readFile(const std::filesystem::path& file);

// One line of a text file, without its end-of-line characters; `number` counts from 1.
struct Line {
  int number = 0;
  std::string_view text;
};
// Splits `text` into lines (LF or CRLF). The views point into `text`.
std::vector<Line> splitLines(std::string_view text);

std::string_view trim(std::string_view s);
std::vector<std::string_view> splitWhitespace(std::string_view s);
// How many whitespace-separated tokens `s` holds (without building them).
size_t countTokens(std::string_view s);
// True for lines that are empty (after trimming) or start with '#'.
bool isBlankOrComment(std::string_view line);

// The whole token must be a finite number (a leading '+' is accepted); no locale involved.
std::optional<double> parseDouble(std::string_view token);
std::optional<int64_t> parseInt(std::string_view token);

// "file:line: message" (line 0 leaves the line out).
std::string where(const std::filesystem::path& file, int line, std::string_view message);
// "'token'" shortened to a readable length, for messages about garbage input.
std::string quoted(std::string_view token);

// A rotation read from a file: it must be orthonormal with determinant +1 to within 1e-3
// (files print few digits); the result is the nearest exact rotation. Empty when it is not.
std::optional<Eigen::Matrix3d> rigidRotation(const Eigen::Matrix3d& r);
// A unit quaternion read from a file: its norm must be within 1e-3 of 1; empty otherwise.
std::optional<Eigen::Quaterniond> unitQuaternion(double w, double x, double y, double z);

}  // namespace diminish::hal::text
