#include <charconv>
#include <vector>

#include "output/kms/open_kms_sink.h"

namespace diminish::hal {

bool parseKmsSpec(const std::string& spec, KmsSinkOptions& options, std::string& error) {
  std::vector<std::string> fields;
  size_t start = 0;
  for (;;) {
    const size_t colon = spec.find(':', start);
    fields.push_back(spec.substr(start, colon == std::string::npos ? std::string::npos : colon - start));
    if (colon == std::string::npos) break;
    start = colon + 1;
  }
  const std::string usage = " (expected kms[:CARD[:CONNECTOR[:WxH]]], e.g. kms:card0:HDMI-A-1:1920x1080)";
  if (fields[0] != "kms" || fields.size() > 4) {
    error = "bad KMS output spec '" + spec + "'" + usage;
    return false;
  }
  options = {};
  if (fields.size() > 1) options.card = fields[1];
  if (fields.size() > 2) options.connector = fields[2];
  if (fields.size() > 3 && !fields[3].empty()) {
    const std::string& size = fields[3];
    const size_t x = size.find('x');
    const auto number = [](const std::string& s, int& value) {
      const auto [end, ec] = std::from_chars(s.data(), s.data() + s.size(), value);
      return ec == std::errc() && end == s.data() + s.size() && value > 0;
    };
    if (x == std::string::npos || !number(size.substr(0, x), options.width) || !number(size.substr(x + 1), options.height)) {
      error = "bad mode size '" + size + "' in KMS output spec '" + spec + "'" + usage;
      return false;
    }
  }
  if (options.card.find('/') != std::string::npos && options.card.rfind("/dev/dri/", 0) != 0) {
    error = "KMS card '" + options.card + "' is not under /dev/dri" + usage;
    return false;
  }
  return true;
}

}  // namespace diminish::hal
