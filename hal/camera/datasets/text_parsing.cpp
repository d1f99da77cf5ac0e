#include "hal/camera/datasets/text_parsing.h"

#include <cctype>
#include <charconv>
#include <cmath>
#include <fstream>
#include <sstream>

#include "algo/core/pose.h"

namespace diminish::hal::text {

Result<std::string> readFile(const std::filesystem::path& file) {
  std::error_code ec;
  if (!std::filesystem::is_regular_file(file, ec)) return Failure{file.string() + ": no such file"};
  std::ifstream in(file, std::ios::binary);
  if (!in) return Failure{file.string() + ": cannot be opened"};
  std::ostringstream contents;
  contents << in.rdbuf();
  if (in.bad()) return Failure{file.string() + ": read error"};
  return contents.str();
}

std::vector<Line> splitLines(std::string_view text) {
  std::vector<Line> lines;
  int number = 1;
  size_t begin = 0;
  while (begin < text.size()) {
    size_t end = text.find('\n', begin);
    if (end == std::string_view::npos) end = text.size();
    std::string_view line = text.substr(begin, end - begin);
    if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
    lines.push_back({number++, line});
    begin = end + 1;
  }
  return lines;
}

std::string_view trim(std::string_view s) {
  const char* space = " \t\r\n\v\f";
  const size_t first = s.find_first_not_of(space);
  if (first == std::string_view::npos) return {};
  const size_t last = s.find_last_not_of(space);
  return s.substr(first, last - first + 1);
}

std::vector<std::string_view> splitWhitespace(std::string_view s) {
  std::vector<std::string_view> tokens;
  size_t i = 0;
  while (i < s.size()) {
    while (i < s.size() && std::isspace(static_cast<unsigned char>(s[i]))) ++i;
    const size_t begin = i;
    while (i < s.size() && !std::isspace(static_cast<unsigned char>(s[i]))) ++i;
    if (i > begin) tokens.push_back(s.substr(begin, i - begin));
  }
  return tokens;
}

size_t countTokens(std::string_view s) {
  size_t count = 0;
  bool in_token = false;
  for (char c : s) {
    const bool space = std::isspace(static_cast<unsigned char>(c));
    count += !space && !in_token;
    in_token = !space;
  }
  return count;
}

bool isBlankOrComment(std::string_view line) {
  const std::string_view t = trim(line);
  return t.empty() || t.front() == '#';
}

std::optional<double> parseDouble(std::string_view token) {
  if (!token.empty() && token.front() == '+') token.remove_prefix(1);
  if (token.empty()) return std::nullopt;
  double value = 0;
  const auto [end, ec] = std::from_chars(token.data(), token.data() + token.size(), value);
  if (ec != std::errc() || end != token.data() + token.size() || !std::isfinite(value)) return std::nullopt;
  return value;
}

std::optional<int64_t> parseInt(std::string_view token) {
  if (!token.empty() && token.front() == '+') token.remove_prefix(1);
  if (token.empty()) return std::nullopt;
  int64_t value = 0;
  const auto [end, ec] = std::from_chars(token.data(), token.data() + token.size(), value);
  if (ec != std::errc() || end != token.data() + token.size()) return std::nullopt;
  return value;
}

std::string where(const std::filesystem::path& file, int line, std::string_view message) {
  std::string s = file.string();
  if (line > 0) s += ":" + std::to_string(line);
  s += ": ";
  s += message;
  return s;
}

std::string quoted(std::string_view token) {
  constexpr size_t kMax = 40;
  if (token.size() > kMax) return "'" + std::string(token.substr(0, kMax)) + "...'";
  return "'" + std::string(token) + "'";
}

std::optional<Eigen::Matrix3d> rigidRotation(const Eigen::Matrix3d& r) {
  if (!r.allFinite()) return std::nullopt;
  const double orthogonality = (r * r.transpose() - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff();
  if (orthogonality > 1e-3 || std::abs(r.determinant() - 1.0) > 1e-3) return std::nullopt;
  return orthonormalize(r);
}

std::optional<Eigen::Quaterniond> unitQuaternion(double w, double x, double y, double z) {
  Eigen::Quaterniond q(w, x, y, z);
  if (!q.coeffs().allFinite() || std::abs(q.norm() - 1.0) > 1e-3) return std::nullopt;
  q.normalize();
  return q;
}

}  // namespace diminish::hal::text
