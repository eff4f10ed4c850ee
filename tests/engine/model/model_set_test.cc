#include "engine/model/model_set.h"

#include <filesystem>
#include <fstream>
#include <string>

#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace wentwrong::model {
namespace {

namespace fs = std::filesystem;
using ::testing::ElementsAre;
using ::testing::HasSubstr;

v1::ModelBundle Bundle(const std::string& engine, double mean = 0.5) {
  v1::ModelBundle b;
  b.set_format(kBundleFormat);
  b.set_engine(engine);
  for (const char* c : {"SAFE", "LOC"}) b.add_classes(c);
  b.mutable_schema()->set_encoder("generic/v1");
  v1::FeatureSpec* f = b.mutable_schema()->add_features();
  f->set_name("x");
  f->set_kind(v1::FeatureSpec::KIND_CONTINUOUS);
  f->set_mean(mean);
  f->set_scale(1);
  v1::Tensor& w = (*b.mutable_parameters())["w"];
  w.add_shape(1);
  w.add_values(engine.size());
  return b;
}

class ModelSetTest : public ::testing::Test {
 protected:
  void SetUp() override {
    root_ = fs::temp_directory_path() /
            ("ww_model_set_test_" + std::to_string(::getpid()) + "_" +
             ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(root_);
  }
  void TearDown() override { fs::remove_all(root_); }

  std::string WriteVersion(const std::vector<std::string>& engines,
                           bool commit = true) {
    absl::StatusOr<VersionWriter> writer = VersionWriter::Begin(root_, "m");
    EXPECT_TRUE(writer.ok()) << writer.status();
    for (const std::string& e : engines) {
      EXPECT_TRUE(writer->Add(Bundle(e)).ok());
    }
    if (commit) {
      EXPECT_TRUE(writer->Commit().ok());
    }
    return writer->version();
  }

  fs::path root_;
};

TEST_F(ModelSetTest, WritesAndReadsAVersion) {
  const std::string v = WriteVersion({"lstm", "hmm"});
  EXPECT_TRUE(fs::exists(root_ / "m" / v / "lstm.pb"));
  EXPECT_TRUE(fs::exists(root_ / "m" / v / kManifestFile));
  absl::StatusOr<ModelSetVersion> set = FindNewestComplete(root_, "m");
  ASSERT_TRUE(set.ok()) << set.status();
  EXPECT_EQ(set->version, v);
  EXPECT_EQ(set->name, "m");
  ASSERT_EQ(set->bundles.size(), 2u);
  EXPECT_EQ(set->bundles[0].engine(), "lstm");
  EXPECT_EQ(set->bundles[1].engine(), "hmm");
}

TEST_F(ModelSetTest, ManifestCarriesFieldsTheWriterAdded) {
  absl::StatusOr<VersionWriter> writer = VersionWriter::Begin(root_, "m");
  ASSERT_TRUE(writer.ok()) << writer.status();
  ASSERT_TRUE(writer->Add(Bundle("lstm")).ok());
  ASSERT_TRUE(writer->SetField("data", R"({"path": "d", "episodes": 3})").ok());
  ASSERT_TRUE(writer->SetField("promotion", R"({"a": 1})").ok());
  ASSERT_TRUE(writer->SetField("promotion", R"({"a": 2})").ok());
  EXPECT_THAT(writer->SetField("bundles", "[]").message(),
              HasSubstr("reserved"));
  EXPECT_THAT(writer->SetField("x", "{not json").message(),
              HasSubstr("not JSON"));
  ASSERT_TRUE(writer->Commit().ok());
  absl::StatusOr<ModelSetVersion> set = FindNewestComplete(root_, "m");
  ASSERT_TRUE(set.ok()) << set.status();
  ASSERT_EQ(set->fields.size(), 2u);
  EXPECT_EQ(set->fields.at("data"), R"({"path":"d","episodes":3})");
  EXPECT_EQ(set->fields.at("promotion"), R"({"a":2})");
}

TEST_F(ModelSetTest, VersionNamesSortInWriteOrder) {
  const std::string a = WriteVersion({"lstm"});
  const std::string b = WriteVersion({"lstm"});
  const std::string c = WriteVersion({"lstm"});
  EXPECT_LT(a, b);
  EXPECT_LT(b, c);
  absl::StatusOr<std::vector<std::string>> versions = ListVersions(root_, "m");
  ASSERT_TRUE(versions.ok());
  EXPECT_THAT(*versions, ElementsAre(a, b, c));
}

TEST_F(ModelSetTest, IncompleteNewerVersionIsSkipped) {
  const std::string good = WriteVersion({"lstm"});
  const std::string pending = WriteVersion({"lstm"}, /*commit=*/false);
  std::vector<std::pair<std::string, std::string>> skipped;
  absl::StatusOr<ModelSetVersion> set =
      FindNewestComplete(root_, "m", {}, &skipped);
  ASSERT_TRUE(set.ok()) << set.status();
  EXPECT_EQ(set->version, good);
  ASSERT_EQ(skipped.size(), 1u);
  EXPECT_EQ(skipped[0].first, pending);
  EXPECT_THAT(skipped[0].second, HasSubstr("incomplete"));
}

TEST_F(ModelSetTest, DamagedNewerVersionIsSkipped) {
  const std::string good = WriteVersion({"lstm"});
  const std::string bad = WriteVersion({"lstm", "hmm"});
  {
    std::fstream f(root_ / "m" / bad / "hmm.pb",
                   std::ios::in | std::ios::out | std::ios::binary);
    f.seekp(3);
    f.put('\x7f');
  }
  std::vector<std::pair<std::string, std::string>> skipped;
  absl::StatusOr<ModelSetVersion> set =
      FindNewestComplete(root_, "m", {}, &skipped);
  ASSERT_TRUE(set.ok()) << set.status();
  EXPECT_EQ(set->version, good);
  ASSERT_EQ(skipped.size(), 1u);
  EXPECT_THAT(skipped[0].second, HasSubstr("hmm.pb"));
}

TEST_F(ModelSetTest, MissingBundleMakesVersionIncomplete) {
  const std::string v = WriteVersion({"lstm", "hmm"});
  fs::remove(root_ / "m" / v / "hmm.pb");
  absl::StatusOr<ModelSetVersion> set = ReadVersion(root_ / "m" / v);
  EXPECT_EQ(set.status().code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(set.status().message(), HasSubstr("hmm.pb"));
}

TEST_F(ModelSetTest, NoCompleteVersionIsNotFound) {
  WriteVersion({"lstm"}, /*commit=*/false);
  absl::StatusOr<ModelSetVersion> set = FindNewestComplete(root_, "m");
  EXPECT_EQ(set.status().code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(set.status().message(), HasSubstr("no complete version"));
  EXPECT_EQ(FindNewestComplete(root_, "absent").status().code(),
            absl::StatusCode::kNotFound);
}

TEST_F(ModelSetTest, WriterRefusesMismatchedBundles) {
  absl::StatusOr<VersionWriter> writer = VersionWriter::Begin(root_, "m");
  ASSERT_TRUE(writer.ok());
  ASSERT_TRUE(writer->Add(Bundle("lstm")).ok());
  EXPECT_THAT(writer->Add(Bundle("lstm")).message(), HasSubstr("twice"));
  EXPECT_THAT(writer->Add(Bundle("hmm", /*mean=*/2.0)).message(),
              HasSubstr("another schema"));
  v1::ModelBundle other_classes = Bundle("crf-arow");
  other_classes.add_classes("DIS");
  EXPECT_EQ(writer->Add(other_classes).code(),
            absl::StatusCode::kInvalidArgument);
  ASSERT_TRUE(writer->Commit().ok());
  EXPECT_EQ(writer->Commit().code(), absl::StatusCode::kFailedPrecondition);
}

TEST_F(ModelSetTest, EmptyWriterCannotCommit) {
  absl::StatusOr<VersionWriter> writer = VersionWriter::Begin(root_, "m");
  ASSERT_TRUE(writer.ok());
  EXPECT_EQ(writer->Commit().code(), absl::StatusCode::kFailedPrecondition);
}

TEST_F(ModelSetTest, BadNamesAreRefused) {
  for (const char* name : {"", "..", "a/b", ".hidden"}) {
    EXPECT_EQ(VersionWriter::Begin(root_, name).status().code(),
              absl::StatusCode::kInvalidArgument)
        << name;
  }
}

TEST_F(ModelSetTest, GarbledManifestIsRefused) {
  const std::string v = WriteVersion({"lstm"});
  std::ofstream(root_ / "m" / v / kManifestFile) << "{\"format\": 3";
  absl::StatusOr<ModelSetVersion> set = ReadVersion(root_ / "m" / v);
  EXPECT_EQ(set.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(set.status().message(), HasSubstr(kManifestFile));
  // Valid JSON of the wrong types is refused too, not thrown.
  for (const char* text :
       {"{\"format\": 3}", "[]",
        "{\"format\": \"wentwrong.modelset.v1\", \"bundles\": [7]}",
        "{\"format\": \"wentwrong.modelset.v1\", \"bundles\": "
        "[{\"engine\": \"lstm\", \"file\": \"../x.pb\", \"bytes\": 1, "
        "\"crc32c\": 1}]}"}) {
    std::ofstream(root_ / "m" / v / kManifestFile) << text;
    EXPECT_EQ(ReadVersion(root_ / "m" / v).status().code(),
              absl::StatusCode::kInvalidArgument)
        << text;
  }
}

}  // namespace
}  // namespace wentwrong::model
