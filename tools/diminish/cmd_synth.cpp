#include <iostream>

#include "tools/diminish/commands.h"
#include "tools/synth/synthetic_scene.h"

#ifndef DIMINISH_SHARED_DIR
#define DIMINISH_SHARED_DIR "../shared"
#endif

namespace diminish::tool {

void addSynthCommand(CLI::App& app) {
  struct Options {
    std::string out;
    int width = 640, height = 480, frames = 90, still = 0;
    double focal = 520, k1 = 0, noise = 0, blur = 0, sweep = 40, fps = 30;
    std::string shared = DIMINISH_SHARED_DIR;
    std::string visp = "/usr/share/visp-images-data/ViSP-images";
  };
  static Options o;
  CLI::App* cmd = app.add_subcommand("synth", "Render a synthetic sequence with exact poses (TUM layout)");
  cmd->add_option("OUTDIR", o.out, "Output directory")->required();
  cmd->add_option("--width", o.width, "Image width")->capture_default_str();
  cmd->add_option("--height", o.height, "Image height")->capture_default_str();
  cmd->add_option("--frames", o.frames, "Number of frames")->capture_default_str();
  cmd->add_option("--still", o.still, "Frames at rest before the camera moves")->capture_default_str();
  cmd->add_option("--focal", o.focal, "Focal length in pixels")->capture_default_str();
  cmd->add_option("--k1", o.k1, "Radial distortion k1")->capture_default_str();
  cmd->add_option("--noise", o.noise, "Gaussian noise sigma (grey levels)")->capture_default_str();
  cmd->add_option("--blur", o.blur, "Gaussian blur sigma (pixels)")->capture_default_str();
  cmd->add_option("--sweep", o.sweep, "Degrees of azimuth the orbit sweeps")->capture_default_str();
  cmd->add_option("--fps", o.fps, "Frame rate written into the timestamps")->capture_default_str();
  cmd->add_option("--shared", o.shared, "The team's shared/ folder (texture photographs)");
  cmd->callback([] {
    const auto photos = synth::defaultPhotographs(o.shared, o.visp);
    if (photos.empty()) {
      std::cerr << "diminish: no photographs to texture the scene with (install visp-images-data)\n";
      exitCode() = 1;
      return;
    }
    auto camera = CameraIntrinsics::pinhole(o.width, o.height, o.focal, o.focal, (o.width - 1) / 2.0,
                                            (o.height - 1) / 2.0);
    camera.distortion[0] = o.k1;
    synth::PathOptions path;
    path.frames = o.frames;
    path.still_frames = o.still;
    path.sweep_degrees = o.sweep;
    synth::RenderOptions render;
    render.noise_sigma = o.noise;
    render.blur_sigma = o.blur;
    synth::writeTumSequence(o.out, synth::tabletopScene(photos), camera, synth::orbitPath(path), render, o.fps);
    std::cout << "synth: wrote " << o.frames << " frames " << o.width << "x" << o.height << " to " << o.out
              << " (rgb.txt, groundtruth.txt, intrinsics.txt)\n";
  });
}

}  // namespace diminish::tool
