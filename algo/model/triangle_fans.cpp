#include <algorithm>

#include "algo/model/textured_model.h"

namespace diminish {

std::vector<TriangleFan> buildTriangleFans(const std::vector<Triangle>& triangles, size_t vertex_count) {
  std::vector<TriangleFan> fans(vertex_count);
  for (size_t v = 0; v < vertex_count; ++v) fans[v].centre = static_cast<uint32_t>(v);
  for (size_t t = 0; t < triangles.size(); ++t) {
    const Triangle& tri = triangles[t];
    for (int corner = 0; corner < 3; ++corner) {
      TriangleFan& fan = fans.at(tri[corner]);
      fan.triangles.push_back(static_cast<uint32_t>(t));
      fan.neighbours.push_back(tri[(corner + 1) % 3]);
      fan.neighbours.push_back(tri[(corner + 2) % 3]);
    }
  }
  for (TriangleFan& fan : fans) {
    std::sort(fan.neighbours.begin(), fan.neighbours.end());
    fan.neighbours.erase(std::unique(fan.neighbours.begin(), fan.neighbours.end()), fan.neighbours.end());
  }
  return fans;
}

}  // namespace diminish
