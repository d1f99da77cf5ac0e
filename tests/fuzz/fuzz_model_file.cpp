// The model file (algo/model/model_store.cpp): the whole input is the SQLite file. It is opened
// and verified as `diminish model verify` does (validation, PRAGMA integrity_check, every keyframe
// decoded: the image-header checks included), then exported as `diminish model export` does. A
// bad file must be a ModelError naming the problem; any other exception, crash or sanitizer report
// is a finding.
#include <filesystem>

#include "algo/model/model_export.h"
#include "algo/model/model_store.h"
#include "tests/fuzz/fuzz_support.h"

namespace fs = std::filesystem;
using namespace diminish;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const fs::path& dir = fuzz::scratchDir();
  // SQLite's side files of the previous input must not replay into this one.
  for (const char* side : {"model.t3dm-journal", "model.t3dm-wal", "model.t3dm-shm"}) fs::remove(dir / side);
  const fs::path path = fuzz::writeScratch("model.t3dm", fuzz::asText(data, size));
  try {
    OpenOptions options;
    options.read_only = true;
    options.run_integrity_check = true;
    options.max_image_width = options.max_image_height = 1024;  // the same check as [store]'s, smaller: fast inputs
    const ModelStore store = ModelStore::open(path.string(), options);
    (void)store.integrityCheck();
    (void)store.keyframeRecords();
    (void)store.readKeyframeFeatures();
    const TexturedModel model = store.load();
    exportPly(model, (dir / "export.ply").string());
    if (model.keyframes.size() <= 4) exportColmap(model, (dir / "colmap").string());
  } catch (const ModelError&) {
  }
  return 0;
}
