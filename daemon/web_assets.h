// The setup page's files (daemon/web/), compiled into the binary by CMake (web_assets.cmake): the
// server serves these and nothing else, so no path from a URL ever reaches the filesystem.
#pragma once

#include <cstddef>
#include <string_view>

namespace diminish::daemon {

struct WebAsset {
  std::string_view path;  // "/index.html"
  std::string_view content_type;
  const unsigned char* data;
  size_t size;
};

// Null when there is no such file.
const WebAsset* findWebAsset(std::string_view path);

}  // namespace diminish::daemon
