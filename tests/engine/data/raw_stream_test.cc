// Raw stream files: what WriteRawStream writes reads back, and every kind
// of damage is refused with the file and the record named.
#include "engine/data/raw_stream.h"

#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "gmock/gmock.h"
#include "google/protobuf/util/message_differencer.h"
#include "gtest/gtest.h"

namespace wentwrong {
namespace {

namespace fs = std::filesystem;
using ::google::protobuf::util::MessageDifferencer;
using ::testing::HasSubstr;

std::vector<v1::RawSample> Samples() {
  std::vector<v1::RawSample> samples(4);
  samples[0].set_t(0.0);
  samples[0].mutable_audio()->set_sample_rate_hz(16000);
  samples[0].mutable_audio()->set_channels(1);
  samples[0].mutable_audio()->set_pcm16(std::string("\x01\x00\xff\x7f", 4));
  samples[1].set_t(0.007);
  samples[1].mutable_gripper()->set_finger_position(99.5);
  samples[1].mutable_gripper()->set_force_n(0.1);
  samples[1].mutable_gripper()->mutable_position()->set_z(0.3);
  samples[2].set_t(0.011);
  samples[2].mutable_laser()->set_distance_m(0.8);
  samples[3].set_t(0.07);
  v1::ObjectDetection* d = samples[3].mutable_objects()->add_detections();
  d->set_source(v1::ObjectDetection::SOURCE_TEMPLATE);
  d->set_id("block_a");
  d->set_type("block");
  d->mutable_position()->set_x(0.5);
  d->set_confidence(0.9);
  return samples;
}

class RawStreamFileTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("ww_raw_stream_" + std::to_string(::getpid()));
    fs::remove_all(dir_);
    path_ = RawStreamPath(dir_, "ep001");
  }
  void TearDown() override { fs::remove_all(dir_); }

  std::string Bytes() const {
    std::ifstream in(path_, std::ios::binary);
    return std::string(std::istreambuf_iterator<char>(in), {});
  }
  void Overwrite(const std::string& bytes) const {
    std::ofstream out(path_, std::ios::binary | std::ios::trunc);
    out << bytes;
  }
  // The error reading the file back, which must be InvalidArgument.
  std::string ReadError(const RawStreamReadOptions& options = {}) const {
    auto read = ReadRawStream(path_, options);
    EXPECT_FALSE(read.ok());
    if (read.ok()) return "";
    EXPECT_EQ(read.status().code(), absl::StatusCode::kInvalidArgument)
        << read.status();
    EXPECT_THAT(std::string(read.status().message()),
                HasSubstr(path_.string()));
    return std::string(read.status().message());
  }

  fs::path dir_;
  fs::path path_;
};

TEST_F(RawStreamFileTest, PathIsRawIdRawpb) {
  EXPECT_EQ(RawStreamPath("set", "ep007-dis-push"),
            fs::path("set") / "raw" / "ep007-dis-push.rawpb");
}

TEST_F(RawStreamFileTest, RoundTripCreatesRawFolder) {
  const std::vector<v1::RawSample> samples = Samples();
  ASSERT_TRUE(WriteRawStream(path_, samples).ok());
  EXPECT_TRUE(fs::is_directory(dir_ / "raw"));
  EXPECT_EQ(Bytes().rfind(kRawStreamMagic, 0), 0u);
  auto read = ReadRawStream(path_);
  ASSERT_TRUE(read.ok()) << read.status();
  ASSERT_EQ(read->size(), samples.size());
  for (size_t i = 0; i < samples.size(); ++i) {
    EXPECT_TRUE(MessageDifferencer::Equals((*read)[i], samples[i])) << i;
  }
  // No temporary file is left behind.
  EXPECT_EQ(std::distance(fs::directory_iterator(dir_ / "raw"),
                          fs::directory_iterator()),
            1);
}

TEST_F(RawStreamFileTest, EmptyStreamRoundTrips) {
  ASSERT_TRUE(WriteRawStream(path_, {}).ok());
  auto read = ReadRawStream(path_);
  ASSERT_TRUE(read.ok()) << read.status();
  EXPECT_TRUE(read->empty());
}

TEST_F(RawStreamFileTest, MissingFileIsNotFound) {
  auto read = ReadRawStream(path_);
  ASSERT_FALSE(read.ok());
  EXPECT_EQ(read.status().code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(std::string(read.status().message()), HasSubstr(path_.string()));
}

TEST_F(RawStreamFileTest, WrongMagicIsRefused) {
  ASSERT_TRUE(WriteRawStream(path_, Samples()).ok());
  std::string bytes = Bytes();
  bytes[13] = '2';  // wentwrong.raw.v2
  Overwrite(bytes);
  EXPECT_THAT(ReadError(), HasSubstr("not a raw stream file"));
  Overwrite("went");
  EXPECT_THAT(ReadError(), HasSubstr("not a raw stream file"));
}

TEST_F(RawStreamFileTest, TruncatedRecordIsRefused) {
  ASSERT_TRUE(WriteRawStream(path_, Samples()).ok());
  const std::string bytes = Bytes();
  Overwrite(bytes.substr(0, bytes.size() - 3));
  EXPECT_THAT(ReadError(), HasSubstr("record 4 "));
  EXPECT_THAT(ReadError(), HasSubstr("truncated"));
  // Cut inside a length: a varint whose continuation bit is set.
  Overwrite(std::string(kRawStreamMagic) + "\x85");
  EXPECT_THAT(ReadError(), HasSubstr("record 1 "));
  EXPECT_THAT(ReadError(), HasSubstr("truncated in its length"));
}

TEST_F(RawStreamFileTest, OversizeRecordIsRefused) {
  ASSERT_TRUE(WriteRawStream(path_, Samples()).ok());
  RawStreamReadOptions small;
  small.max_record_bytes = 8;
  const std::string error = ReadError(small);
  EXPECT_THAT(error, HasSubstr("record 1 "));
  EXPECT_THAT(error, HasSubstr("more than the limit of 8"));
  // A length that is no varint at all (eleven continuation bytes).
  Overwrite(std::string(kRawStreamMagic) + std::string(11, '\xff'));
  EXPECT_THAT(ReadError(), HasSubstr("not a valid varint"));
}

TEST_F(RawStreamFileTest, TooManyRecordsAreRefused) {
  ASSERT_TRUE(WriteRawStream(path_, Samples()).ok());
  RawStreamReadOptions few;
  few.max_records = 3;
  EXPECT_THAT(ReadError(few), HasSubstr("record 4 "));
  few.max_records = 4;
  EXPECT_TRUE(ReadRawStream(path_, few).ok());
}

TEST_F(RawStreamFileTest, UnparsableRecordIsRefused) {
  ASSERT_TRUE(WriteRawStream(path_, Samples()).ok());
  // A record of two bytes: field 1 with wire type 7, which does not exist.
  Overwrite(Bytes() + std::string("\x02\x0f\x00", 3));
  const std::string error = ReadError();
  EXPECT_THAT(error, HasSubstr("record 5 "));
  EXPECT_THAT(error, HasSubstr("does not parse as a RawSample"));
}

}  // namespace
}  // namespace wentwrong
