// A model that many test processes build the same way (the ViSP cube captured on its first 56
// frames: about 6 s a process here, 28 s under ASan, and CTest runs each test in a process of its
// own) is built by the first process of a test executable and stored beside the executable; the
// others load it. The file's name holds the executable's size and modification time, so a rebuilt
// test (changed capture code) builds it again, and the files of earlier builds are removed. Every
// process, the first included, uses the model as read back from the file (the store is lossless:
// PNG images, doubles and floats as they were), so every test sees the same model. Where the file
// cannot be written or read, the model is built in memory, as before.
#pragma once

#include <sys/stat.h>
#include <unistd.h>

#include <filesystem>
#include <functional>
#include <string>
#include <system_error>

#include "algo/model/model_store.h"

namespace diminish::test {

inline TexturedModel cachedModel(const std::string& name, const std::function<TexturedModel()>& build) {
  namespace fs = std::filesystem;
  std::error_code error;
  const fs::path exe = fs::read_symlink("/proc/self/exe", error);
  struct stat status {};
  if (error || ::stat(exe.c_str(), &status) != 0) return build();
  const fs::path dir = exe.parent_path() / "test-cache";
  fs::create_directories(dir, error);
  const std::string prefix = exe.filename().string() + "-" + name + "-";
  const std::string stamp = std::to_string(status.st_size) + "-" + std::to_string(status.st_mtim.tv_sec) + "." +
                            std::to_string(status.st_mtim.tv_nsec);
  const fs::path path = dir / (prefix + stamp + ".t3dm");
  try {
    if (!fs::exists(path)) {
      const TexturedModel model = build();
      // Written under a name of this process's own, then renamed: a process that starts meanwhile
      // builds its own (the same model) rather than reading half a file.
      const fs::path partial = dir / (prefix + stamp + "." + std::to_string(::getpid()) + ".partial");
      {
        CreateOptions create;
        create.overwrite = true;
        ModelStore store = ModelStore::create(partial.string(), model.metadata, create);
        for (const Keyframe& keyframe : model.keyframes) store.appendKeyframe(keyframe);
        store.writeGeometry(model.vertices, model.triangles);
        if (!model.colour_ratios.empty()) store.writeColourRatios(model.colour_ratios);
        store.writeSceneUp(model.scene_up);
        store.writeRois(model.rois);
      }
      fs::rename(partial, path);
      for (const auto& entry : fs::directory_iterator(dir, error)) {  // earlier builds' files
        const std::string file = entry.path().filename().string();
        if (file.rfind(prefix, 0) == 0 && file.find(stamp) == std::string::npos) fs::remove(entry.path(), error);
      }
    }
    OpenOptions open;
    open.read_only = true;
    return ModelStore::open(path.string(), open).load();
  } catch (const std::exception&) {
    return build();
  }
}

}  // namespace diminish::test
