#include "clients/ros/core/robot_message.h"

#include <cmath>
#include <set>

#include "absl/strings/str_cat.h"
#include "nlohmann/json.hpp"

namespace wentwrong::ros_bridge {

using Json = nlohmann::json;

absl::StatusOr<Envelope> ParseEnvelope(const std::string& text) {
  static const std::set<std::string> kKinds = {
      "start", "end", "plan", "audio", "objects", "observation", "label"};
  const Json root = Json::parse(text, nullptr, /*allow_exceptions=*/false);
  if (root.is_discarded()) {
    return absl::InvalidArgumentError("not valid JSON");
  }
  if (!root.is_object()) {
    return absl::InvalidArgumentError("not a JSON object");
  }
  Envelope envelope;
  for (const auto& [key, value] : root.items()) {
    if (key == "stamp") continue;
    if (!kKinds.count(key)) {
      return absl::InvalidArgumentError(absl::StrCat(
          "\"", key,
          "\" is not a kind (start, end, plan, audio, objects, observation, "
          "label) nor \"stamp\""));
    }
    if (!envelope.kind.empty()) {
      return absl::InvalidArgumentError(
          absl::StrCat("two kinds, \"", envelope.kind, "\" and \"", key, "\""));
    }
    if (!value.is_object()) {
      return absl::InvalidArgumentError(
          absl::StrCat("\"", key, "\": not a JSON object"));
    }
    envelope.kind = key;
    envelope.body = value.dump();
  }
  if (envelope.kind.empty()) {
    return absl::InvalidArgumentError(
        "no kind (start, end, plan, audio, objects, observation, label)");
  }
  if (root.contains("stamp")) {
    const Json& stamp = root["stamp"];
    if (!stamp.is_object() || !stamp.contains("sec") ||
        !stamp["sec"].is_number_integer() ||
        (stamp.contains("nsec") && !stamp["nsec"].is_number_integer())) {
      return absl::InvalidArgumentError(
          "stamp: not {\"sec\": integer, \"nsec\": integer}");
    }
    const int64_t sec = stamp["sec"].get<int64_t>();
    const int64_t nsec =
        stamp.contains("nsec") ? stamp["nsec"].get<int64_t>() : 0;
    if (sec < 0 || sec > 4'000'000'000LL || nsec < 0 || nsec > 999'999'999) {
      return absl::InvalidArgumentError(
          absl::StrCat("stamp: sec ", sec, ", nsec ", nsec,
                       " out of range (sec 0 .. 4e9, nsec 0 .. 999999999)"));
    }
    envelope.stamp_ns = sec * 1'000'000'000LL + nsec;
  }
  return envelope;
}

std::string EnvelopeJson(const std::string& kind, int64_t stamp_ns,
                         const std::string& body) {
  return absl::StrCat("{\"stamp\":{\"sec\":", stamp_ns / 1'000'000'000LL,
                      ",\"nsec\":", stamp_ns % 1'000'000'000LL, "},\"", kind,
                      "\":", body, "}");
}

double SecondsBetween(int64_t from_ns, int64_t to_ns) {
  return static_cast<double>(to_ns - from_ns) / 1e9;
}

int64_t ToNanos(double seconds) {
  return static_cast<int64_t>(std::llround(seconds * 1e9));
}

}  // namespace wentwrong::ros_bridge
