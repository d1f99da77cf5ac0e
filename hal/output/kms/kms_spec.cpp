#include <charconv>
#include <vector>

#include "hal/output/kms/open_kms_sink.h"

namespace diminish::hal {

Result<KmsSinkOptions> parseKmsSpec(const std::string& spec) {
  std::vector<std::string> fields;
  size_t start = 0;
  for (;;) {
    const size_t colon = spec.find(':', start);
    fields.push_back(spec.substr(start, colon == std::string::npos ? std::string::npos : colon - start));
    if (colon == std::string::npos) break;
    start = colon + 1;
  }
  const std::string usage = " (expected kms[:CARD[:CONNECTOR[:WxH]]], e.g. kms:card0:HDMI-A-1:1920x1080)";
  if (fields[0] != "kms" || fields.size() > 4) return Failure{"bad KMS output spec '" + spec + "'" + usage};
  KmsSinkOptions options;
  if (fields.size() > 1) options.card = fields[1];
  if (fields.size() > 2) options.connector = fields[2];
  if (fields.size() > 3 && !fields[3].empty()) {
    const std::string& size = fields[3];
    const size_t x = size.find('x');
    const auto number = [](const std::string& s, int& value) {
      const auto [end, ec] = std::from_chars(s.data(), s.data() + s.size(), value);
      return ec == std::errc() && end == s.data() + s.size() && value > 0;
    };
    if (x == std::string::npos || !number(size.substr(0, x), options.width) || !number(size.substr(x + 1), options.height))
      return Failure{"bad mode size '" + size + "' in KMS output spec '" + spec + "'" + usage};
  }
  if (options.card.find('/') != std::string::npos && options.card.rfind("/dev/dri/", 0) != 0)
    return Failure{"KMS card '" + options.card + "' is not under /dev/dri" + usage};
  return options;
}

}  // namespace diminish::hal
