// Fuzz target: the body of POST /v1/identify, parsed as the HTTP server
// parses it (JsonStringToMessage into an IdentifyRequest) and run with
// RunIdentify on the shipped model set, with small limits.
#include <cstddef>
#include <cstdint>
#include <string>

#include "fuzz/fuzz_models.h"
#include "google/protobuf/util/json_util.h"
#include "service/session.h"
#include "wentwrong/v1/service.pb.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const auto models = wentwrong::fuzz::ShippedModels();
  static const wentwrong::service::SessionOptions options = [] {
    wentwrong::service::SessionOptions o;
    o.max_steps = 2'000;
    o.max_plan_events = 2'000;
    return o;
  }();
  wentwrong::v1::IdentifyRequest request;
  const auto parsed = google::protobuf::util::JsonStringToMessage(
      google::protobuf::StringPiece(reinterpret_cast<const char*>(data), size),
      &request);
  if (!parsed.ok()) return 0;
  (void)wentwrong::service::RunIdentify(request, models, options);
  return 0;
}
