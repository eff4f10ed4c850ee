#include "engine/data/json_lines.h"

#include <string>

#include "absl/strings/str_cat.h"
#include "engine/data/fast_json.h"
#include "google/protobuf/descriptor.h"
#include "google/protobuf/io/coded_stream.h"
#include "google/protobuf/io/zero_copy_stream_impl_lite.h"
#include "google/protobuf/util/json_util.h"
#include "google/protobuf/util/type_resolver.h"
#include "google/protobuf/util/type_resolver_util.h"

namespace wentwrong::data_internal {
namespace {
constexpr char kTypeUrlPrefix[] = "type.googleapis.com";
}  // namespace

absl::StatusOr<bool> LineReader::Next(std::string* line) {
  line->clear();
  std::streambuf* buf = in_.rdbuf();
  if (buf == nullptr) return absl::DataLossError("input stream has no buffer");
  int c = buf->sbumpc();
  if (c == std::char_traits<char>::eof()) return false;
  ++line_number_;
  while (c != std::char_traits<char>::eof() && c != '\n') {
    if (line->size() >= max_line_bytes_) {
      return absl::InvalidArgumentError(
          absl::StrCat("line ", line_number_, " is longer than ",
                       max_line_bytes_, " bytes (max_line_bytes)"));
    }
    line->push_back(static_cast<char>(c));
    c = buf->sbumpc();
  }
  if (!line->empty() && line->back() == '\r') line->pop_back();
  return true;
}

absl::Status ParseJson(absl::string_view text,
                       google::protobuf::Message* message) {
  message->Clear();
  if (FastParseJson(text, message)) return absl::OkStatus();
  message->Clear();
  google::protobuf::util::JsonParseOptions options;
  options.ignore_unknown_fields = false;
  const auto status = google::protobuf::util::JsonStringToMessage(
      google::protobuf::StringPiece(text.data(), text.size()), message,
      options);
  if (status.ok()) return absl::OkStatus();
  std::string why(status.message().data(), status.message().size());
  for (char& c : why) {
    if (c == '\n' || c == '\r') c = ' ';
  }
  while (!why.empty() && (why.back() == ' ' || why.back() == '^')) {
    why.pop_back();
  }
  return absl::InvalidArgumentError(absl::StrCat("invalid JSON: ", why));
}

absl::StatusOr<std::string> ToJson(const google::protobuf::Message& message) {
  // Serialise deterministically first so that map entries come out sorted by
  // key: the same data set always gives the same bytes.
  std::string binary;
  {
    google::protobuf::io::StringOutputStream stream(&binary);
    google::protobuf::io::CodedOutputStream coded(&stream);
    coded.SetSerializationDeterministic(true);
    if (!message.SerializeToCodedStream(&coded)) {
      return absl::InternalError(
          absl::StrCat("cannot serialise ", message.GetTypeName()));
    }
  }
  static google::protobuf::util::TypeResolver* const resolver =
      google::protobuf::util::NewTypeResolverForDescriptorPool(
          kTypeUrlPrefix, google::protobuf::DescriptorPool::generated_pool());
  google::protobuf::util::JsonPrintOptions options;
  options.preserve_proto_field_names = true;
  std::string out;
  const auto status = google::protobuf::util::BinaryToJsonString(
      resolver, absl::StrCat(kTypeUrlPrefix, "/", message.GetTypeName()),
      binary, &out, options);
  if (!status.ok()) {
    return absl::InternalError(absl::StrCat(
        "cannot print ", message.GetTypeName(), " as JSON: ",
        std::string(status.message().data(), status.message().size())));
  }
  return out;
}

bool IsSafeFileName(absl::string_view name) {
  if (name.empty() || name.size() > kMaxIdBytes || name.front() == '.') {
    return false;
  }
  for (char c : name) {
    const bool ok = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') ||
                    (c >= '0' && c <= '9') || c == '_' || c == '.' || c == '-';
    if (!ok) return false;
  }
  return true;
}

bool IsBlank(absl::string_view line) {
  for (char c : line) {
    if (c != ' ' && c != '\t' && c != '\r') return false;
  }
  return true;
}

}  // namespace wentwrong::data_internal
