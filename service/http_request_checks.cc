#include "service/http_request_checks.h"

#include <algorithm>
#include <vector>

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_split.h"

// Last: the <resolv.h> it includes defines _res.
#include <httplib.h>

namespace wentwrong::service {
namespace {

constexpr char kInvalid[] = "INVALID_ARGUMENT";

// At most 64 characters of a client's header value, for a message.
std::string Quoted(absl::string_view value) {
  std::string out;
  for (const char c : value.substr(0, 64)) {
    out += absl::ascii_isprint(static_cast<unsigned char>(c)) ? c : '?';
  }
  return "\"" + out + (value.size() > 64 ? "...\"" : "\"");
}

}  // namespace

bool HasControlCharacter(std::string_view path) {
  for (const char c : path) {
    const auto byte = static_cast<unsigned char>(c);
    if (byte < 0x20 || byte == 0x7f) return true;
  }
  return false;
}

bool HasBody(const httplib::Request& req) {
  return req.has_header("Transfer-Encoding") ||
         (req.has_header("Content-Length") &&
          req.get_header_value("Content-Length") != "0");
}

bool ReadsBody(std::string_view method) {
  return method == "POST" || method == "PUT" || method == "PATCH" ||
         method == "DELETE" || method == "PRI";
}

std::optional<HttpRefusal> CheckBodyFraming(const httplib::Request& req,
                                            uint32_t max_body_bytes) {
  const size_t codings = req.get_header_value_count("Transfer-Encoding");
  const size_t lengths = req.get_header_value_count("Content-Length");
  if (codings > 0 && lengths > 0) {
    return HttpRefusal{400, kInvalid,
                       "the request has both Content-Length and "
                       "Transfer-Encoding; send one"};
  }
  if (codings > 0) {
    const std::string coding = req.get_header_value("Transfer-Encoding");
    if (codings > 1 || !absl::EqualsIgnoreCase(
                           absl::StripAsciiWhitespace(coding), "chunked")) {
      return HttpRefusal{
          501, "UNIMPLEMENTED",
          absl::StrFormat("Transfer-Encoding %s is not supported: send "
                          "Content-Length or Transfer-Encoding: chunked",
                          Quoted(coding))};
    }
    return std::nullopt;
  }
  if (lengths == 0) {
    return HttpRefusal{411, kInvalid,
                       "the body needs a Content-Length or "
                       "Transfer-Encoding: chunked"};
  }
  const std::string text = req.get_header_value("Content-Length");
  uint64_t length = 0;
  if (lengths > 1 || text.empty() ||
      !std::all_of(text.begin(), text.end(), absl::ascii_isdigit) ||
      !absl::SimpleAtoi(text, &length)) {
    return HttpRefusal{
        400, kInvalid,
        absl::StrFormat("Content-Length %s is not one number of bytes",
                        Quoted(text))};
  }
  if (length > max_body_bytes) {
    return HttpRefusal{
        413, "RESOURCE_EXHAUSTED",
        absl::StrFormat("the body is %d bytes, larger than %d bytes "
                        "(--max-message-bytes)",
                        length, max_body_bytes)};
  }
  return std::nullopt;
}

std::optional<HttpRefusal> CheckJsonContentType(const httplib::Request& req) {
  const std::string type = req.get_header_value("Content-Type");
  const std::vector<absl::string_view> parts = absl::StrSplit(type, ';');
  bool json = absl::EqualsIgnoreCase(
      absl::StripAsciiWhitespace(parts.empty() ? "" : parts[0]),
      "application/json");
  for (size_t i = 1; json && i < parts.size(); ++i) {
    const std::pair<absl::string_view, absl::string_view> parameter =
        absl::StrSplit(parts[i], absl::MaxSplits('=', 1));
    if (!absl::EqualsIgnoreCase(absl::StripAsciiWhitespace(parameter.first),
                                "charset")) {
      continue;
    }
    absl::string_view charset = absl::StripAsciiWhitespace(parameter.second);
    if (charset.size() >= 2 && charset.front() == '"' &&
        charset.back() == '"') {
      charset = charset.substr(1, charset.size() - 2);
    }
    json = absl::EqualsIgnoreCase(charset, "utf-8") ||
           absl::EqualsIgnoreCase(charset, "utf8");
  }
  if (!json) {
    return HttpRefusal{415, kInvalid,
                       absl::StrFormat("Content-Type %s: the body must be "
                                       "application/json (UTF-8), e.g. curl -H "
                                       "'Content-Type: application/json'",
                                       type.empty() ? "(none)" : Quoted(type))};
  }
  if (req.has_header("Content-Encoding")) {
    const std::string coding = absl::AsciiStrToLower(
        absl::StripAsciiWhitespace(req.get_header_value("Content-Encoding")));
    if (req.get_header_value_count("Content-Encoding") > 1 ||
        (coding != "identity" && coding != "gzip" && coding != "deflate" &&
         coding != "br")) {
      return HttpRefusal{
          415, kInvalid,
          absl::StrFormat("Content-Encoding %s is not supported (identity, "
                          "gzip, deflate or br)",
                          Quoted(req.get_header_value("Content-Encoding")))};
    }
  }
  return std::nullopt;
}

}  // namespace wentwrong::service
