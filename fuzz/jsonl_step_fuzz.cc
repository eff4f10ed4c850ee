// Fuzz target: one line of an episode file (episodes/<id>.jsonl) through
// the data set's JSON reader, both ways. ParseJson (fast path, falling back
// to protobuf's parser) must never crash; and whenever the fast path
// (FastParseJson) accepts a text, protobuf's own parser must accept it too
// and make the same message (fast_json.h's promise), else the target
// aborts. A parsed step is then checked as ReadDataset checks it, against
// a manipulation data set's info with the sample data's classes.
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "engine/data/dataset.h"
#include "engine/data/fast_json.h"
#include "engine/data/json_lines.h"
#include "google/protobuf/io/coded_stream.h"
#include "google/protobuf/io/zero_copy_stream_impl_lite.h"
#include "google/protobuf/util/json_util.h"
#include "wentwrong/v1/dataset.pb.h"

namespace {

std::string Deterministic(const google::protobuf::Message& message) {
  std::string out;
  google::protobuf::io::StringOutputStream stream(&out);
  google::protobuf::io::CodedOutputStream coded(&stream);
  coded.SetSerializationDeterministic(true);
  message.SerializeToCodedStream(&coded);
  coded.Trim();
  return out;
}

wentwrong::v1::DatasetInfo SampleInfo() {
  wentwrong::v1::DatasetInfo info;
  info.set_name("fuzz");
  info.set_observation_kind(wentwrong::kManipulationKind);
  for (const char* c : {"SAFE", "LOC", "DIS", "UNB"}) {
    info.add_classes(c);
  }
  return info;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const wentwrong::v1::DatasetInfo info = SampleInfo();
  const absl::string_view text(reinterpret_cast<const char*>(data), size);

  wentwrong::v1::EpisodeStep fast;
  if (wentwrong::data_internal::FastParseJson(text, &fast)) {
    wentwrong::v1::EpisodeStep slow;
    google::protobuf::util::JsonParseOptions options;
    options.ignore_unknown_fields = false;
    const auto status = google::protobuf::util::JsonStringToMessage(
        google::protobuf::StringPiece(text.data(), text.size()), &slow,
        options);
    if (!status.ok()) {
      std::fprintf(stderr,
                   "fuzz: the fast path accepted what protobuf refuses: %s\n",
                   std::string(status.message()).c_str());
      std::abort();
    }
    if (Deterministic(fast) != Deterministic(slow)) {
      std::fprintf(
          stderr, "fuzz: the fast path and protobuf disagree:\n%s\n%s\n",
          fast.ShortDebugString().c_str(), slow.ShortDebugString().c_str());
      std::abort();
    }
  }

  wentwrong::Episode episode;
  wentwrong::v1::EpisodeStep& step = episode.steps.emplace_back();
  if (!wentwrong::data_internal::ParseJson(text, &step).ok()) return 0;
  episode.info.set_id("fuzz");
  episode.info.set_cause("SAFE");
  episode.info.set_steps(1);
  (void)wentwrong::ValidateEpisode(info, episode, "fuzz.jsonl");
  return 0;
}
