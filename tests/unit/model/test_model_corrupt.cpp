// Every kind of bad file is refused with a message that names the problem, nothing crashes, and
// a failed open leaves the file byte for byte as it was.
#include <gtest/gtest.h>

#include <random>

#include "algo/model/model_schema.h"
#include "algo/model/model_store.h"
#include "tests/unit/model/model_test_support.h"

namespace diminish {
namespace {

class CorruptModel : public ::testing::Test {
 protected:
  // One sample model, written once (each commit is synced to disk) and copied for every test.
  static void SetUpTestSuite() {
    master_dir_ = new test::TempDir;
    test::writeSampleModel(master_dir_->file("master.dimodel"));
  }
  static void TearDownTestSuite() {
    delete master_dir_;
    master_dir_ = nullptr;
  }
  void SetUp() override {
    path_ = dir_.file("model.dimodel");
    std::filesystem::copy_file(master_dir_->file("master.dimodel"), path_);
  }

  // Opens `path_` (writable unless said otherwise: the more dangerous case), expects a
  // ModelError naming the file and containing `fragment`, and checks the file is unchanged.
  std::string expectRefused(const std::string& fragment, OpenOptions options = {}) {
    const std::vector<char> before = test::readBytes(path_);
    std::string message;
    try {
      ModelStore::open(path_, options);
      ADD_FAILURE() << "opened a bad file; expected: " << fragment;
    } catch (const ModelError& e) {
      message = e.what();
      EXPECT_EQ(message.rfind(path_ + ": ", 0), 0u) << message;
      EXPECT_NE(message.find(fragment), std::string::npos) << "message: " << message << "\nexpected: " << fragment;
    }
    EXPECT_EQ(test::readBytes(path_), before) << "a failed open changed the file";
    EXPECT_FALSE(std::filesystem::exists(path_ + "-journal"));
    return message;
  }

  // Opens fine (the pixels are not looked at) but decoding keyframe `id` fails with `fragment`.
  void expectDecodeRefused(int64_t id, const std::string& fragment) {
    const ModelStore store = ModelStore::open(path_);
    try {
      store.readKeyframe(id);
      ADD_FAILURE() << "decoded a bad image; expected: " << fragment;
    } catch (const ModelError& e) {
      EXPECT_NE(std::string(e.what()).find(fragment), std::string::npos) << e.what();
    }
    EXPECT_THROW(store.load(), ModelError);
  }

  static inline test::TempDir* master_dir_ = nullptr;
  test::TempDir dir_;
  std::string path_;
};

TEST_F(CorruptModel, MissingFile) {
  path_ = dir_.file("absent.dimodel");
  try {
    ModelStore::open(path_);
    FAIL();
  } catch (const ModelError& e) {
    EXPECT_NE(std::string(e.what()).find("no such file"), std::string::npos) << e.what();
  }
  EXPECT_FALSE(std::filesystem::exists(path_)) << "opening must not create a file";
}

TEST_F(CorruptModel, EmptyFile) {
  test::writeBytes(path_, {});
  expectRefused("is empty (0 bytes)");
}

TEST_F(CorruptModel, TruncatedInTheMiddle) {
  std::vector<char> bytes = test::readBytes(path_);
  bytes.resize(bytes.size() / 2);
  test::writeBytes(path_, bytes);
  expectRefused("is truncated");
  OpenOptions read_only;
  read_only.read_only = true;
  expectRefused("is truncated", read_only);
}

TEST_F(CorruptModel, RandomGarbage) {
  std::vector<char> bytes(50'000);
  std::mt19937 random(42);
  for (char& b : bytes) b = char(random());
  test::writeBytes(path_, bytes);
  expectRefused("is not an SQLite database");
}

TEST_F(CorruptModel, ShortGarbage) {
  test::writeBytes(path_, {'h', 'e', 'l', 'l', 'o'});
  expectRefused("is not an SQLite database");
}

TEST_F(CorruptModel, ForeignSqliteDatabase) {
  std::filesystem::remove(path_);
  test::execSql(path_, "CREATE TABLE contacts (name TEXT, phone TEXT); INSERT INTO contacts VALUES ('a', '1');");
  expectRefused("not a diminish model (application_id 0x0");
}

TEST_F(CorruptModel, ForeignDatabaseWithOurTableNamesButNoApplicationId) {
  test::execSql(path_, "PRAGMA application_id = 0");
  expectRefused("not a diminish model");
}

TEST_F(CorruptModel, NewerFormatVersion) {
  test::execSql(path_, "PRAGMA user_version = " + std::to_string(model_schema::kCurrentFormatVersion + 1));
  expectRefused("was written by a newer diminish (format " + std::to_string(model_schema::kCurrentFormatVersion + 1) +
                ", this build reads up to " + std::to_string(model_schema::kCurrentFormatVersion) + ")");
}

TEST_F(CorruptModel, FormatVersionZero) {
  test::execSql(path_, "PRAGMA user_version = 0");
  expectRefused("format version 0");
}

TEST_F(CorruptModel, MissingTable) {
  test::execSql(path_, "DROP TABLE triangles");
  expectRefused("table 'triangles' is missing");
}

TEST_F(CorruptModel, MissingColumn) {
  test::execSql(path_, "ALTER TABLE vertices DROP COLUMN z");
  expectRefused("column vertices.z is missing");
}

TEST_F(CorruptModel, UnexpectedTrigger) {
  test::execSql(path_, "CREATE TRIGGER t AFTER INSERT ON keyframes BEGIN DELETE FROM vertices; END");
  expectRefused("unexpected trigger 't'");
}

TEST_F(CorruptModel, TriangleIndexOutOfRange) {
  test::execSql(path_, "UPDATE triangles SET v1 = 1000 WHERE id = 3");
  expectRefused("triangle 3 references vertex 1000 but the model has 30 vertices");
}

TEST_F(CorruptModel, InfiniteVertex) {
  test::execSql(path_, "UPDATE vertices SET y = -1e999 WHERE id = 7");
  expectRefused("vertex 7 is not finite");
}

TEST_F(CorruptModel, InfinitePose) {
  test::execSql(path_, "UPDATE keyframes SET t2 = 1e999 WHERE id = 2");
  expectRefused("keyframe 2: pose is not finite");
}

TEST_F(CorruptModel, NanPoseStoredAsNull) {
  // SQLite stores a bound NaN as NULL; a hand-edited file can hold one in a NOT NULL column only
  // with the schema's checks bypassed, which writable_schema allows.
  test::execSql(path_,
                "PRAGMA writable_schema = ON;"
                "UPDATE sqlite_schema SET sql = replace(sql, 'r11 REAL NOT NULL', 'r11 REAL') WHERE name = 'keyframes';");
  test::execSql(path_, "UPDATE keyframes SET r11 = NULL WHERE id = 1");
  test::execSql(path_,
                "PRAGMA writable_schema = ON;"
                "UPDATE sqlite_schema SET sql = replace(sql, 'r11 REAL,', 'r11 REAL NOT NULL,') WHERE name = 'keyframes';");
  expectRefused("column r11 is NULL");
}

TEST_F(CorruptModel, RotationThatIsNotARotation) {
  test::execSql(path_, "UPDATE keyframes SET r11 = 2 * r11 + 0.5 WHERE id = 3");
  expectRefused("keyframe 3: pose rotation is not a rotation");
}

TEST_F(CorruptModel, InvalidIntrinsics) {
  test::execSql(path_, "UPDATE keyframes SET fx = -5 WHERE id = 4");
  expectRefused("keyframe 4: intrinsics: focal length");
}

TEST_F(CorruptModel, ColourRatioCountNotMatchingVertices) {
  test::execSql(path_, "DELETE FROM colour_ratios WHERE vertex >= 10");
  expectRefused("has 10 colour ratios for 30 vertices");
}

TEST_F(CorruptModel, UnknownImageCodec) {
  test::execSql(path_, "UPDATE keyframes SET image_codec = 'bmp' WHERE id = 1");
  expectRefused("keyframe 1: unknown image codec 'bmp'");
}

TEST_F(CorruptModel, RecordedImageSizeAboveTheLimitIsRefusedBeforeDecoding) {
  // A huge recorded size with a tiny (garbage) blob: if anything tried to decode it, the error
  // would be a decode failure, not the size limit, and open() never decodes.
  test::execSql(path_, "UPDATE keyframes SET width = 100000, height = 90000, image = x'0102030405' WHERE id = 2");
  expectRefused("keyframe 2: image 100000x90000 exceeds the limit 8192x8192");
  OpenOptions small;
  small.max_image_width = 32;  // the sample keyframes are 64x48
  path_ = dir_.file("fine.dimodel");
  test::writeSampleModel(path_);
  expectRefused("keyframe 1: image 64x48 exceeds the limit 32x8192", small);
}

TEST_F(CorruptModel, BlobDeclaringAHugeImageIsNotDecoded) {
  // The PNG's own header claims 60000x60000 (its CRC no longer matches: a decoder would either
  // refuse or allocate 10 GB); the size is compared before any decoder runs.
  const ModelStore store = ModelStore::open(path_);
  const Keyframe keyframe = store.readKeyframe(1);
  std::vector<uint8_t> png = encodeImage(keyframe.image, {ImageFormat::Png, 1});
  const uint8_t huge[8] = {0, 0, 0xEA, 0x60, 0, 0, 0xEA, 0x60};
  std::copy(huge, huge + 8, png.begin() + 16);
  const std::string hex = test::sqlHex(png);
  test::execSql(path_, "UPDATE keyframes SET image = x'" + hex + "' WHERE id = 1");
  expectDecodeRefused(1, "declares 60000x60000 but the keyframe records 64x48; not decoded");
}

TEST_F(CorruptModel, GarbageImageBlob) {
  test::execSql(path_, "UPDATE keyframes SET image = randomblob(3000) WHERE id = 3");
  expectDecodeRefused(3, "keyframe 3: image blob (png, 3000 bytes) is not an image");
}

TEST_F(CorruptModel, ImageBlobThatStopsHalfway) {
  test::execSql(path_, "UPDATE keyframes SET image = substr(image, 1, length(image) / 2) WHERE id = 1");
  expectDecodeRefused(1, "does not decode");
}

TEST_F(CorruptModel, ImageWithTheWrongChannelCount) {
  test::execSql(path_, "UPDATE keyframes SET image_channels = 1 WHERE id = 1");  // keyframe 1 is colour
  expectDecodeRefused(1, "has 3 channels, the keyframe records 1");
}

TEST_F(CorruptModel, DamagedPagesAreFoundByTheIntegrityCheck) {
  // Break the chain of pages that holds an image blob: the header and every row stay valid, so
  // a plain open succeeds; integrity_check reads every page and finds it.
  ModelStore::open(path_).appendKeyframe(test::syntheticKeyframe(9, 3, 160, 120));  // a blob spanning pages
  const int64_t page_size = test::queryInteger(path_, "PRAGMA page_size");
  const int64_t page = test::queryInteger(
      path_, "SELECT pageno FROM dbstat WHERE name = 'keyframes' AND pagetype = 'overflow' ORDER BY pageno LIMIT 1");
  std::vector<char> bytes = test::readBytes(path_);
  const size_t offset = size_t(page - 1) * size_t(page_size);  // an overflow page starts with the next page's number
  std::fill(bytes.begin() + long(offset), bytes.begin() + long(offset) + 4, char(0x7f));
  test::writeBytes(path_, bytes);

  OpenOptions check;
  check.run_integrity_check = true;
  expectRefused("integrity_check: ", check);
  check.read_only = true;
  expectRefused("integrity_check: ", check);
  // Without the check the file opens, and reading the damaged image names the corruption.
  const ModelStore store = ModelStore::open(path_);
  EXPECT_THROW(store.load(), ModelError);
}

}  // namespace
}  // namespace diminish
