// Plain image folders, natural sorting, image-size probing and the shared-data intrinsics file.
#include <algorithm>
#include <array>
#include <cctype>
#include <cstring>
#include <fstream>

#include <opencv2/imgcodecs.hpp>

#include "hal/camera/datasets/readers.h"
#include "hal/camera/datasets/text_parsing.h"

namespace diminish::hal {

namespace fs = std::filesystem;

namespace {

bool isDigit(char c) { return c >= '0' && c <= '9'; }

}  // namespace

bool hasImageExtension(const fs::path& file) {
  std::string ext = file.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return std::tolower(c); });
  static const std::array<std::string_view, 8> kImage = {".png", ".jpg", ".jpeg", ".pgm",
                                                         ".ppm", ".bmp", ".tif",  ".tiff"};
  return std::find(kImage.begin(), kImage.end(), ext) != kImage.end();
}

bool naturalLess(std::string_view a, std::string_view b) {
  size_t i = 0, j = 0;
  while (i < a.size() && j < b.size()) {
    if (isDigit(a[i]) && isDigit(b[j])) {
      size_t a_end = i, b_end = j;
      while (a_end < a.size() && isDigit(a[a_end])) ++a_end;
      while (b_end < b.size() && isDigit(b[b_end])) ++b_end;
      // Compare the numbers without their leading zeros: first by length, then digit by digit.
      size_t a_first = i, b_first = j;
      while (a_first + 1 < a_end && a[a_first] == '0') ++a_first;
      while (b_first + 1 < b_end && b[b_first] == '0') ++b_first;
      const std::string_view a_digits = a.substr(a_first, a_end - a_first);
      const std::string_view b_digits = b.substr(b_first, b_end - b_first);
      if (a_digits.size() != b_digits.size()) return a_digits.size() < b_digits.size();
      if (a_digits != b_digits) return a_digits < b_digits;
      i = a_end;
      j = b_end;
    } else {
      if (a[i] != b[j]) return static_cast<unsigned char>(a[i]) < static_cast<unsigned char>(b[j]);
      ++i;
      ++j;
    }
  }
  if (a.size() - i != b.size() - j) return a.size() - i < b.size() - j;
  // Equal as numbers ("img01" and "img1"): plain order breaks the tie so the order is total.
  return a < b;
}

Result<std::vector<fs::path>> listImageFiles(const fs::path& dir) {
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) return Failure{dir.string() + ": not a folder"};
  std::vector<fs::path> images;
  for (fs::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec)) {
    std::error_code type_ec;
    if (!it->is_regular_file(type_ec)) continue;
    if (hasImageExtension(it->path())) images.push_back(it->path());
  }
  if (ec) return Failure{dir.string() + ": cannot be listed: " + ec.message()};
  if (images.empty()) return Failure{dir.string() + ": holds no images (png, jpg, pgm, ppm, bmp, tif)"};
  std::sort(images.begin(), images.end(), [](const fs::path& x, const fs::path& y) {
    return naturalLess(x.filename().string(), y.filename().string());
  });
  return images;
}

bool hasReplayImageSignature(const uint8_t* b, size_t n) {
  auto starts = [&](std::string_view magic) { return n >= magic.size() && std::memcmp(b, magic.data(), magic.size()) == 0; };
  return starts("\x89PNG\r\n\x1a\n") || starts("\xff\xd8\xff") || starts("BM") || starts("II*\0") ||
         starts("MM\0*") || (n >= 3 && b[0] == 'P' && b[1] >= '1' && b[1] <= '6' && std::isspace(b[2]));
}

Result<cv::Size> probeImageSize(const fs::path& image) {
  std::ifstream in(image, std::ios::binary);
  std::array<char, 8> head{};
  in.read(head.data(), head.size());
  if (!in && in.gcount() == 0) return Failure{image.string() + ": missing or not a readable image"};
  if (!hasReplayImageSignature(reinterpret_cast<const uint8_t*>(head.data()), size_t(in.gcount())))
    return Failure{image.string() + ": not a PNG, JPEG, PNM, BMP or TIFF image"};
  try {
    const cv::Mat decoded = cv::imread(image.string(), cv::IMREAD_UNCHANGED | cv::IMREAD_IGNORE_ORIENTATION);
    if (decoded.empty()) return Failure{image.string() + ": missing or not a readable image"};
    return decoded.size();
  } catch (const cv::Exception& e) {
    return Failure{image.string() + ": cannot be decoded: " + e.what()};
  }
}

Result<Dataset> readImageDirectory(const fs::path& dir, std::optional<CameraIntrinsics> intrinsics) {
  auto images = listImageFiles(dir);
  if (!images) return Failure{images.error()};
  Dataset dataset;
  dataset.format = "image-dir";
  dataset.origin = dir;
  dataset.intrinsics = std::move(intrinsics);
  for (const fs::path& p : *images) dataset.views.push_back({p, p.filename().string(), {}, {}, {}});
  return dataset;
}

Result<CameraIntrinsics> readIntrinsicsText(const fs::path& file, cv::Size image_size) {
  auto contents = text::readFile(file);
  if (!contents) return Failure{contents.error()};
  std::optional<CameraIntrinsics> intrinsics;
  for (const text::Line& line : text::splitLines(*contents)) {
    if (text::isBlankOrComment(line.text)) continue;
    if (intrinsics)
      return Failure{text::where(file, line.number, "a second line of numbers; the file holds one camera")};
    const auto tokens = text::splitWhitespace(line.text);
    if (tokens.size() < 4 || tokens.size() > 12)
      return Failure{text::where(
          file, line.number,
          "expected 'fx fy cx cy' and up to 8 distortion terms, found " + std::to_string(tokens.size()) + " fields")};
    std::vector<double> numbers;
    for (std::string_view token : tokens) {
      const auto value = text::parseDouble(token);
      if (!value) return Failure{text::where(file, line.number, text::quoted(token) + " is not a finite number")};
      numbers.push_back(*value);
    }
    CameraIntrinsics c =
        CameraIntrinsics::pinhole(image_size.width, image_size.height, numbers[0], numbers[1], numbers[2], numbers[3]);
    for (size_t k = 4; k < numbers.size(); ++k) c.distortion[k - 4] = numbers[k];
    intrinsics = c;
  }
  if (!intrinsics) return Failure{file.string() + ": holds no 'fx fy cx cy ...' line"};
  // Without a size the caller fills it in later; check everything else now.
  CameraIntrinsics checked = *intrinsics;
  if (image_size.empty()) checked.width = checked.height = 1;
  if (const std::string why = checked.validationError(); !why.empty()) return Failure{file.string() + ": " + why};
  return *intrinsics;
}

}  // namespace diminish::hal
