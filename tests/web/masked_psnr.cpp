// diminish_masked_psnr A B MASK: the PSNR (dB) of image A against image B inside MASK (255
// inside), both compared as grey, the measure of the daemon's integration test
// (test_daemon_lifecycle.cpp). Prints {"psnr": dB, "pixels": N, "box": [x, y, width, height]}
// (the box: MASK's bounding rectangle); exit 2 on unreadable input.
#include <cmath>
#include <iostream>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

int main(int argc, char** argv) {
  if (argc != 4) {
    std::cerr << "usage: diminish_masked_psnr A B MASK\n";
    return 2;
  }
  const cv::Mat a = cv::imread(argv[1], cv::IMREAD_GRAYSCALE), b = cv::imread(argv[2], cv::IMREAD_GRAYSCALE),
                mask = cv::imread(argv[3], cv::IMREAD_GRAYSCALE);
  if (a.empty() || b.empty() || mask.empty() || a.size() != b.size() || a.size() != mask.size()) {
    std::cerr << "diminish_masked_psnr: unreadable images, or of different sizes\n";
    return 2;
  }
  double sum = 0;
  size_t count = 0;
  for (int y = 0; y < mask.rows; ++y)
    for (int x = 0; x < mask.cols; ++x)
      if (mask.at<uchar>(y, x)) {
        const double d = double(a.at<uchar>(y, x)) - double(b.at<uchar>(y, x));
        sum += d * d;
        ++count;
      }
  const double psnr = count ? 10 * std::log10(255.0 * 255.0 / std::max(sum / double(count), 1e-12)) : NAN;
  const cv::Rect box = cv::boundingRect(mask);
  std::cout << "{\"psnr\": " << (std::isfinite(psnr) ? psnr : -1) << ", \"pixels\": " << count << ", \"box\": [" << box.x
            << ", " << box.y << ", " << box.width << ", " << box.height << "]}\n";
  return 0;
}
