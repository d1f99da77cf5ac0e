#include <gtest/gtest.h>

#include "algo/model/textured_model.h"

using namespace diminish;

TEST(TriangleFans, OneRingOfASquareGrid) {
  // 3x3 vertex grid, 8 triangles; the centre vertex 4 touches 6 triangles and 6 neighbours.
  std::vector<Triangle> tris;
  for (uint32_t r = 0; r < 2; ++r)
    for (uint32_t c = 0; c < 2; ++c) {
      const uint32_t v = r * 3 + c;
      tris.push_back({v, v + 1, v + 4});
      tris.push_back({v, v + 4, v + 3});
    }
  const auto fans = buildTriangleFans(tris, 9);
  ASSERT_EQ(fans.size(), 9u);
  EXPECT_EQ(fans[4].triangles.size(), 6u);
  EXPECT_EQ(fans[4].neighbours, (std::vector<uint32_t>{0, 1, 3, 5, 7, 8}));
  EXPECT_EQ(fans[2].triangles.size(), 1u);
  EXPECT_EQ(fans[2].neighbours, (std::vector<uint32_t>{1, 5}));
  for (const auto& fan : fans)
    for (uint32_t t : fan.triangles) {
      const Triangle& tri = tris[t];
      EXPECT_TRUE(tri[0] == fan.centre || tri[1] == fan.centre || tri[2] == fan.centre);
    }
}

TEST(TriangleFans, OutOfRangeIndexThrows) {
  EXPECT_THROW(buildTriangleFans({{0, 1, 5}}, 3), std::out_of_range);
}
