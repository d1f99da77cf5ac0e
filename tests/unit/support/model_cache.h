// A model that many test processes build the same way (the ViSP cube captured on its first 56
// frames; CTest runs each test in a process of its own, and the DiminishLoop tests took 7-8 s each
// here and 30-40 s under ASan while each captured its own) is built by the first process of a test
// executable and stored beside the executable; the others load it. The file's name holds the
// executable's size and modification time, so a rebuilt test (changed capture code) builds it
// again, and the files of earlier builds are removed. Every process, the first included, uses the
// model as read back from the file (the store is lossless: PNG images, doubles and floats as they
// were), so every test sees the same model. Where the file cannot be written or read, the model is
// built in memory, as before. The file is written as the daemon saves a model (writeWholeModel: its
// keyframes' relocalization features of `tracking` included, so that a pipeline made from it does
// not compute them: about 2 s here).
#pragma once

#include <sys/stat.h>
#include <unistd.h>

#include <filesystem>
#include <functional>
#include <string>
#include <system_error>

#include "algo/model/model_store.h"
#include "config/option_mapping.h"

namespace diminish::test {

inline TexturedModel cachedModel(const std::string& name, const TrackingOptions& tracking,
                                 const std::function<TexturedModel()>& build) {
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
      // (CTest runs two at once) writes its own (the same model) rather than into the same file.
      const fs::path own = dir / (prefix + stamp + "." + std::to_string(::getpid()) + ".t3dm");
      writeWholeModel(model, own.string(), model.metadata.camera_identity, tracking);
      fs::rename(own, path);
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
