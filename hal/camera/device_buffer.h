// A driver buffer that a frame holds (ImageFrame::buffer_owner points to one for live V4L2
// frames): where its pixels are, and its DMABUF when the driver exports one, so a GPU path can
// import it (EGL_EXT_image_dma_buf_import) instead of uploading. Releasing the frame's last
// reference gives the buffer back to the driver.
#pragma once

#include <cstddef>
#include <cstdint>

namespace diminish::hal {

struct DeviceBuffer {
  int dmabuf_fd = -1;     // exported by VIDIOC_EXPBUF; -1 when the driver offers none. Owned by the source.
  uint32_t fourcc = 0;    // the raw format (V4L2 four-character code)
  int width = 0, height = 0;
  int stride = 0;         // bytes per line of the first plane
  size_t bytes_used = 0;  // bytes the driver filled
  const uint8_t* data = nullptr;  // CPU mapping of the raw pixels
  int index = -1;         // the driver's buffer index
};

}  // namespace diminish::hal
