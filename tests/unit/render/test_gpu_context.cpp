// hal/gpu: an OpenGL ES 3 context through EGL, the errors when none can be had, one owning thread.
#include <gtest/gtest.h>

#include <GLES3/gl3.h>

#include <thread>

#include "hal/gpu/gpu_context.h"
#include "tests/unit/render/gpu_test_support.h"

using namespace diminish;

TEST(GpuContext, AutomaticChoiceGivesOpenGlEs3) {
  hal::GpuContext& context = test::gpuContext();
  const hal::GpuContextInfo& info = context.info();
  EXPECT_NE(info.platform, hal::GpuPlatform::Auto);
  EXPECT_GE(info.gles_major, 3);
  EXPECT_FALSE(info.gl_renderer.empty());
  EXPECT_FALSE(info.device.empty());
  EXPECT_TRUE(context.isCurrentOnThisThread());
  EXPECT_NE(glGetString(GL_VERSION), nullptr);
  EXPECT_TRUE(context.hasEglExtension("EGL_KHR_surfaceless_context"));
  EXPECT_FALSE(context.hasGlExtension("GL_DIMINISH_no_such_extension"));
  std::printf("GPU context: %s on %s: %s | %s\n", std::string(hal::gpuPlatformName(info.platform)).c_str(),
              info.device.c_str(), info.gl_renderer.c_str(), info.gl_version.c_str());
}

TEST(GpuContext, ErrorNamesWhatWasTried) {
  hal::GpuContextOptions options;
  options.platform = hal::GpuPlatform::Gbm;
  options.drm_node = "/nonexistent/dri/card7";
  const Result<std::unique_ptr<hal::GpuContext>> created = hal::GpuContext::create(options);
  ASSERT_FALSE(created);
  EXPECT_NE(created.error().find("gbm"), std::string::npos) << created.error();
  EXPECT_NE(created.error().find("/nonexistent/dri/card7"), std::string::npos) << created.error();
}

TEST(GpuContext, PlatformNames) {
  for (auto p : {hal::GpuPlatform::Auto, hal::GpuPlatform::Gbm, hal::GpuPlatform::Device, hal::GpuPlatform::Surfaceless})
    EXPECT_EQ(hal::gpuPlatformFromName(hal::gpuPlatformName(p)), p);
  EXPECT_FALSE(hal::gpuPlatformFromName("x11"));
}

TEST(GpuContext, EachPlatformEitherWorksOrSaysWhy) {
  test::gpuContext();  // skips when there is no EGL at all
  for (auto platform : {hal::GpuPlatform::Device, hal::GpuPlatform::Surfaceless}) {
    hal::GpuContextOptions options;
    options.platform = platform;
    const Result<std::unique_ptr<hal::GpuContext>> created = hal::GpuContext::create(options);
    if (created) {
      EXPECT_EQ((*created)->info().platform, platform);
      EXPECT_GE((*created)->info().gles_major, 3);
    } else {
      EXPECT_NE(created.error().find(std::string(hal::gpuPlatformName(platform))), std::string::npos) << created.error();
    }
  }
  // The process's own context is unaffected by the others coming and going.
  ASSERT_TRUE(test::gpuContext().makeCurrent());
  EXPECT_NE(glGetString(GL_VERSION), nullptr);
}

TEST(GpuContext, OneThreadOwnsIt) {
  hal::GpuContext& context = test::gpuContext();
  ASSERT_TRUE(context.isCurrentOnThisThread());
  std::string why;
  bool other_got_it = true;
  std::thread([&] {
    const Result<void> current = context.makeCurrent();
    other_got_it = current.ok();
    why = current.error();
  }).join();
  EXPECT_FALSE(other_got_it);
  EXPECT_NE(why.find("another thread"), std::string::npos) << why;
  // Handed over: released here, taken there, then given back.
  context.release();
  EXPECT_FALSE(context.isCurrentOnThisThread());
  bool drew = false;
  std::thread([&] {
    const Result<void> current = context.makeCurrent();
    why = current.error();
    if (!current) return;
    drew = glGetString(GL_RENDERER) != nullptr;
    context.release();
  }).join();
  EXPECT_TRUE(drew) << why;
  const Result<void> back = context.makeCurrent();
  ASSERT_TRUE(back) << back.error();
  EXPECT_TRUE(context.isCurrentOnThisThread());
}
