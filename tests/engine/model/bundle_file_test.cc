#include "engine/model/bundle_file.h"

#include <filesystem>
#include <fstream>
#include <string>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "tests/engine/data/test_episodes.h"

namespace wentwrong::model {
namespace {

using ::testing::HasSubstr;

v1::ModelBundle SampleBundle() {
  v1::ModelBundle b;
  b.set_format(kBundleFormat);
  b.set_engine("lstm");
  for (const char* c : {"SAFE", "LOC", "DIS"}) b.add_classes(c);
  b.mutable_schema()->set_encoder("generic/v1");
  v1::FeatureSpec* f = b.mutable_schema()->add_features();
  f->set_name("x");
  f->set_kind(v1::FeatureSpec::KIND_CONTINUOUS);
  f->set_mean(1.5);
  f->set_scale(2);
  v1::Tensor& w = (*b.mutable_parameters())["w"];
  w.add_shape(2);
  w.add_shape(3);
  for (int i = 0; i < 6; ++i) w.add_values(0.25f * i);
  (*b.mutable_hyperparameters())["hidden"] = 64;
  b.mutable_provenance()->set_seed(7);
  return b;
}

std::filesystem::path TempPath(const std::string& name) {
  const auto dir = std::filesystem::temp_directory_path() /
                   ("ww_bundle_test_" + std::to_string(::getpid()));
  if (std::filesystem::create_directories(dir)) {
    wentwrong::testing::RemovedAtExit::Add(dir);
  }
  return dir / name;
}

std::string Slurp(const std::filesystem::path& p) {
  std::ifstream in(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), {}};
}

void Spit(const std::filesystem::path& p, const std::string& bytes) {
  std::ofstream out(p, std::ios::binary | std::ios::trunc);
  out << bytes;
}

TEST(Crc32cTest, KnownVector) {
  // The standard check value of CRC-32C.
  EXPECT_EQ(Crc32c("123456789"), 0xE3069283u);
  EXPECT_EQ(Crc32c(""), 0u);
}

TEST(BundleFileTest, RoundTrip) {
  const auto path = TempPath("round.pb");
  ASSERT_TRUE(SaveBundle(SampleBundle(), path).ok());
  absl::StatusOr<v1::ModelBundle> loaded = LoadBundle(path);
  ASSERT_TRUE(loaded.ok()) << loaded.status();
  EXPECT_EQ(loaded->SerializeAsString(), SampleBundle().SerializeAsString());
}

TEST(BundleFileTest, FileStillParsesAsPlainProtobuf) {
  const auto path = TempPath("plain.pb");
  ASSERT_TRUE(SaveBundle(SampleBundle(), path).ok());
  v1::ModelBundle plain;
  ASSERT_TRUE(plain.ParseFromString(Slurp(path)));
  EXPECT_EQ(plain.engine(), "lstm");
  EXPECT_EQ(plain.parameters().at("w").values_size(), 6);
}

TEST(BundleFileTest, MissingFileIsNotFound) {
  absl::StatusOr<v1::ModelBundle> loaded = LoadBundle(TempPath("nope.pb"));
  EXPECT_EQ(loaded.status().code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(loaded.status().message(), HasSubstr("nope.pb"));
}

TEST(BundleFileTest, TruncatedFileIsRefused) {
  const auto path = TempPath("trunc.pb");
  ASSERT_TRUE(SaveBundle(SampleBundle(), path).ok());
  const std::string bytes = Slurp(path);
  for (size_t keep :
       {size_t{0}, size_t{10}, bytes.size() / 2, bytes.size() - 1}) {
    Spit(path, bytes.substr(0, keep));
    absl::StatusOr<v1::ModelBundle> loaded = LoadBundle(path);
    EXPECT_EQ(loaded.status().code(), absl::StatusCode::kDataLoss) << keep;
    EXPECT_THAT(loaded.status().message(), HasSubstr("trunc.pb"));
    EXPECT_THAT(loaded.status().message(), HasSubstr("truncated"));
  }
}

TEST(BundleFileTest, EveryFlippedPayloadByteIsRefused) {
  absl::StatusOr<std::string> bytes = EncodeBundle(SampleBundle());
  ASSERT_TRUE(bytes.ok());
  for (size_t i = 0; i < bytes->size(); ++i) {
    std::string bad = *bytes;
    bad[i] ^= 0x01;
    absl::StatusOr<v1::ModelBundle> decoded = DecodeBundle(bad, "b.pb");
    EXPECT_FALSE(decoded.ok()) << "byte " << i;
  }
  std::string bad = *bytes;
  bad[bad.size() / 3] ^= 0x40;
  absl::StatusOr<v1::ModelBundle> decoded = DecodeBundle(bad, "b.pb");
  EXPECT_EQ(decoded.status().code(), absl::StatusCode::kDataLoss);
  EXPECT_THAT(decoded.status().message(), HasSubstr("checksum"));
}

TEST(BundleFileTest, SizeLimitIsEnforced) {
  const auto path = TempPath("big.pb");
  ASSERT_TRUE(SaveBundle(SampleBundle(), path).ok());
  BundleReadOptions options;
  options.max_bytes = 16;
  EXPECT_EQ(LoadBundle(path, options).status().code(),
            absl::StatusCode::kResourceExhausted);
}

TEST(BundleFileTest, InvalidBundlesAreRefusedNamingTheField) {
  struct Case {
    void (*breaks)(v1::ModelBundle*);
    const char* field;
  };
  const Case cases[] = {
      {[](v1::ModelBundle* b) { b->set_format("other"); }, "format"},
      {[](v1::ModelBundle* b) { b->clear_engine(); }, "engine"},
      {[](v1::ModelBundle* b) { b->clear_classes(); }, "classes"},
      {[](v1::ModelBundle* b) { b->set_classes(2, "SAFE"); }, "classes[2]"},
      {[](v1::ModelBundle* b) { b->mutable_schema()->clear_encoder(); },
       "schema.encoder"},
      {[](v1::ModelBundle* b) { b->mutable_schema()->clear_features(); },
       "schema.features"},
      {[](v1::ModelBundle* b) {
         (*b->mutable_parameters())["w"].add_values(1);
       },
       "parameters[\"w\"]"},
  };
  for (const Case& c : cases) {
    v1::ModelBundle b = SampleBundle();
    c.breaks(&b);
    absl::Status saved = SaveBundle(b, TempPath("bad.pb"));
    EXPECT_EQ(saved.code(), absl::StatusCode::kInvalidArgument) << c.field;
    EXPECT_THAT(saved.message(), HasSubstr(c.field));
  }
}

TEST(BundleFileTest, WrongFormatInsideValidFileIsRefusedOnLoad) {
  // A file framed correctly (as another tool would) around a payload with
  // another format string: EncodeBundle refuses such a bundle, so the
  // trailer of a valid file is patched for the new payload.
  v1::ModelBundle b = SampleBundle();
  b.set_format("wentwrong.model.v0");
  const std::string payload = b.SerializeAsString();
  absl::StatusOr<std::string> framed = EncodeBundle(SampleBundle());
  ASSERT_TRUE(framed.ok());
  std::string trailer = framed->substr(framed->size() - 22);
  // Patch the trailer's length and checksum for the new payload.
  const uint64_t size = payload.size();
  const uint32_t crc = Crc32c(payload);
  for (int i = 0; i < 8; ++i)
    trailer[10 + i] = static_cast<char>(size >> (8 * i));
  for (int i = 0; i < 4; ++i)
    trailer[18 + i] = static_cast<char>(crc >> (8 * i));
  absl::StatusOr<v1::ModelBundle> decoded =
      DecodeBundle(payload + trailer, "old.pb");
  EXPECT_EQ(decoded.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(decoded.status().message(), HasSubstr("old.pb: format"));
}

}  // namespace
}  // namespace wentwrong::model
