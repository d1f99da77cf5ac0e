#include <gtest/gtest.h>

#include "algo/core/pose.h"

using namespace diminish;

namespace {

WorldToCamera randomPose(unsigned seed) {
  srand(seed);
  const Eigen::Quaterniond q = Eigen::Quaterniond::UnitRandom();
  return {q.toRotationMatrix(), Eigen::Vector3d::Random() * 3.0};
}

}  // namespace

TEST(Pose, InverseRoundTrip) {
  for (unsigned s = 1; s < 20; ++s) {
    const WorldToCamera w2c = randomPose(s);
    const CameraToWorld c2w = w2c.inverse();
    const Eigen::Vector3d x = Eigen::Vector3d::Random();
    EXPECT_LT((c2w.apply(w2c.apply(x)) - x).norm(), 1e-12);
    EXPECT_LT((c2w.inverse().matrix() - w2c.matrix()).norm(), 1e-12);
    EXPECT_LT((w2c.matrix() * c2w.matrix() - Eigen::Matrix4d::Identity()).norm(), 1e-12);
  }
}

TEST(Pose, CameraCentreAndOpticalAxis) {
  const WorldToCamera w2c = randomPose(7);
  const CameraToWorld c2w = w2c.inverse();
  // The centre maps to the camera origin; a point on the optical axis maps to (0, 0, d).
  EXPECT_LT(w2c.apply(w2c.cameraCentre()).norm(), 1e-12);
  EXPECT_LT((w2c.cameraCentre() - c2w.cameraCentre()).norm(), 1e-12);
  const Eigen::Vector3d ahead = w2c.apply(c2w.cameraCentre() + 2.5 * w2c.opticalAxis());
  EXPECT_LT((ahead - Eigen::Vector3d(0, 0, 2.5)).norm(), 1e-12);
  EXPECT_NEAR(w2c.opticalAxis().norm(), 1.0, 1e-12);
  EXPECT_LT((c2w.opticalAxis() - w2c.opticalAxis()).norm(), 1e-12);
  // The camera centre is not the world-to-camera translation (the paper's t_i is the centre).
  EXPECT_GT((w2c.cameraCentre() - w2c.translation).norm(), 1e-3);
}

TEST(Pose, RelativePoseComposes) {
  const WorldToCamera a = randomPose(3), b = randomPose(4);
  const RelativePose a_to_b = relativePose(a, b);
  const Eigen::Vector3d x = Eigen::Vector3d::Random();
  EXPECT_LT((a_to_b.rotation * a.apply(x) + a_to_b.translation - b.apply(x)).norm(), 1e-12);
  const WorldToCamera b_again = applyMotion(a, a_to_b);
  EXPECT_LT((b_again.matrix() - b.matrix()).norm(), 1e-12);
  EXPECT_NEAR(rotationAngleBetween(a.rotation, b_again.rotation),
              rotationAngleBetween(a.rotation, b.rotation), 1e-9);
}

TEST(Pose, OrthonormalizeRepairsRoundedRotation) {
  WorldToCamera p = randomPose(11);
  Eigen::Matrix3d rounded = (p.rotation * 1e4).array().round() / 1e4;
  p.rotation = rounded;
  EXPECT_FALSE(p.isRigid(1e-9));
  p.rotation = orthonormalize(rounded);
  EXPECT_TRUE(p.isRigid(1e-9));
  EXPECT_LT((p.rotation - rounded).cwiseAbs().maxCoeff(), 1e-3);
  Eigen::Matrix3d nan = rounded;
  nan(1, 1) = std::nan("");
  EXPECT_FALSE(WorldToCamera::fromRt(nan, Eigen::Vector3d::Zero()).isRigid());
}
