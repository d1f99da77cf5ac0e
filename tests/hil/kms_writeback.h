// What a KMS output's CRTC scans out now, read back through the card's writeback connector (vkms
// has one): the HIL check compares it with what was drawn. Test code only; the product has no use.
#pragma once

#include <opencv2/core.hpp>

#include "algo/core/result.h"
#include "hal/output/frame_sink.h"

namespace diminish::test {

// CV_8UC3 BGR of the mode's size. A failure when `sink` is not a KMS sink, has shown nothing yet,
// or the card has no writeback connector.
Result<cv::Mat> readBackKmsScanout(hal::FrameSink& sink);

}  // namespace diminish::test
