// Fuzz target: a stream of EpisodeRequest messages through one Session on
// the shipped model set (validation, raw fusion, features, the detector,
// the engines and identification). The input is split into records, each a
// 2-byte little-endian length and that many bytes of a serialised
// EpisodeRequest; records that do not parse are skipped. A Start comes
// first (the first record's if it is one, else a fixed one) and End last,
// so every run also identifies.
#include <cstddef>
#include <cstdint>
#include <memory>
#include <vector>

#include "fuzz/fuzz_models.h"
#include "service/session.h"
#include "wentwrong/v1/service.pb.h"

namespace {

using wentwrong::service::Session;
using wentwrong::service::SessionOptions;

// Small limits, so that one input cannot take seconds.
SessionOptions FuzzOptions() {
  SessionOptions options;
  options.max_steps = 2'000;
  options.max_plan_events = 2'000;
  return options;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const auto models = wentwrong::fuzz::ShippedModels();
  static const SessionOptions options = FuzzOptions();

  std::vector<wentwrong::v1::EpisodeRequest> requests;
  size_t at = 0;
  while (at + 2 <= size && requests.size() < 4'000) {
    const size_t length = data[at] | (size_t{data[at + 1]} << 8);
    at += 2;
    if (length > size - at) break;
    wentwrong::v1::EpisodeRequest& request = requests.emplace_back();
    if (!request.ParseFromArray(data + at, static_cast<int>(length))) {
      requests.pop_back();
    }
    at += length;
  }

  wentwrong::v1::Start start;
  size_t first = 0;
  if (!requests.empty() && requests[0].has_start()) {
    start = requests[0].start();
    first = 1;
  } else {
    start.set_episode_id("fuzz");
  }
  auto session = Session::Create(start, models, options);
  if (!session.ok()) return 0;
  std::vector<wentwrong::v1::EpisodeResponse> out;
  for (size_t i = first; i < requests.size(); ++i) {
    (*session)->Handle(requests[i], &out);
    out.clear();
  }
  if (!(*session)->ended()) {
    wentwrong::v1::EpisodeRequest end;
    end.set_seq(static_cast<uint64_t>(requests.size()) + 1);
    end.mutable_end();
    (*session)->Handle(end, &out);
  }
  return 0;
}
