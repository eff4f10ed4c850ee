#include "service/http_server.h"

#include <httplib.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <optional>
#include <regex>
#include <string>
#include <utility>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/time/time.h"
#include "google/protobuf/util/json_util.h"
#include "service/http_history_params.h"
#include "service/http_request_checks.h"
#include "service/status_codes.h"
#include "service/store/history.h"

namespace wentwrong::service {
namespace {

constexpr char kJson[] = "application/json";

// A JSON string literal of `text` (quotes, backslashes and control
// characters escaped; UTF-8 passes through).
std::string JsonString(const std::string& text) {
  std::string out = "\"";
  for (const char c : text) {
    if (c == '"' || c == '\\') {
      out += '\\';
      out += c;
    } else if (static_cast<unsigned char>(c) < 0x20) {
      out += absl::StrFormat("\\u%04x", static_cast<int>(c));
    } else {
      out += c;
    }
  }
  return out + "\"";
}

std::string ErrorJson(const std::string& code, const std::string& message) {
  return absl::StrFormat("{\"error\":{\"code\":%s,\"message\":%s}}",
                         JsonString(code), JsonString(message));
}

void SetError(const absl::Status& status, httplib::Response& res) {
  res.status = HttpStatusFor(status.code());
  res.set_content(ErrorJson(GrpcCodeName(static_cast<int>(status.code())),
                            std::string(status.message())),
                  kJson);
}

void SetMessage(const google::protobuf::Message& message,
                httplib::Response& res) {
  std::string json;
  google::protobuf::util::Status status =
      google::protobuf::util::MessageToJsonString(message, &json);
  if (!status.ok()) {
    SetError(absl::InternalError("cannot write the answer as JSON: " +
                                 status.ToString()),
             res);
    return;
  }
  res.status = 200;
  res.set_content(json, kJson);
}

void SetRefusal(const HttpRefusal& refusal, httplib::Response& res) {
  res.status = refusal.status;
  res.set_content(ErrorJson(refusal.code, refusal.message), kJson);
}

// "host:port" (the host may be [v6]); InvalidArgument without a port.
absl::StatusOr<std::pair<std::string, int>> SplitAddress(
    const std::string& address, const std::string& flag) {
  const size_t colon = address.rfind(':');
  int port = -1;
  if (colon == std::string::npos ||
      !absl::SimpleAtoi(address.substr(colon + 1), &port) || port < 0 ||
      port > 65535) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "--%s \"%s\": want host:port (port 0 picks one)", flag, address));
  }
  std::string host = address.substr(0, colon);
  if (host.size() >= 2 && host.front() == '[' && host.back() == ']') {
    host = host.substr(1, host.size() - 2);
  }
  return std::make_pair(host, port);
}

// Answers `answer` as JSON, or its error.
template <typename Message>
void Answer(const absl::StatusOr<Message>& answer, httplib::Response& res) {
  if (answer.ok()) {
    SetMessage(*answer, res);
  } else {
    SetError(answer.status(), res);
  }
}

}  // namespace

HttpServer::HttpServer(ServiceCore* core, HttpServerOptions options)
    : core_(core), options_(WithWireLimit(std::move(options))) {
  server_ = NewHttpServer(
      options_.connection, std::max<uint32_t>(1, options_.threads),
      options_.tls_cert, options_.tls_key, options_.tls_client_ca);
  // Bodies are read by the /v1/identify handler, which bounds them
  // however they are framed; this is httplib's own cap besides.
  server_->set_payload_max_length(options_.max_body_bytes);
  server_->set_pre_routing_handler(
      [this](const httplib::Request& req, httplib::Response& res) {
        return PreRoute(req, res) ? httplib::Server::HandlerResponse::Handled
                                  : httplib::Server::HandlerResponse::Unhandled;
      });
  // httplib answers `Expect: 100-continue` before routing: the same checks
  // first, so that a refused client is told before it sends its body.
  server_->set_expect_100_continue_handler(
      [this](const httplib::Request& req, httplib::Response& res) {
        security::Principal principal;
        if (PreRoute(req, res)) return res.status;
        if (const std::optional<security::Scope> scope = BodyScope(req);
            scope.has_value() && !AdmitBody(req, *scope, res, &principal)) {
          CloseAfterResponse(res, /*body_unread=*/true);
          return res.status;
        }
        return 100;
      });
  Route();
  if (options_.serve_api) {
    RouteIdentify();
    RouteDashboard();
    RouteHistory();
  }
}

HttpServer::~HttpServer() { Stop(); }

HttpServerOptions HttpServer::WithWireLimit(HttpServerOptions options) {
  // Chunk framing may double a body (small chunks); trailers and chunk
  // extensions fit in a header's worth.
  options.connection.max_body_wire_bytes =
      2 * static_cast<uint64_t>(options.max_body_bytes) +
      options.connection.max_header_bytes;
  return options;
}

bool HttpServer::PreRoute(const httplib::Request& req,
                          httplib::Response& res) const {
  const bool body = HasBody(req);
  if (HasControlCharacter(req.path)) {
    SetRefusal({400, "INVALID_ARGUMENT",
                "the path has a control character (%00-%1F or %7F)"},
               res);
  } else if (req.get_header_value("Range").find(',') != std::string::npos) {
    // httplib answers several ranges with a multipart body made in
    // memory, a copy of the answer each: a header of thousands would make
    // it thousands of times the answer (the connection drops the ranges).
    SetRefusal(
        {416, "INVALID_ARGUMENT", "one byte range at most (Range has several)"},
        res);
  } else if (BodyScope(req).has_value()) {
    return false;  // its handler reads the body, bounded
  } else if (ReadsBody(req.method)) {
    SetRefusal(
        {404, "NOT_FOUND",
         absl::StrFormat("no such endpoint: %s %s", req.method, req.path)},
        res);
  } else if (body) {
    SetRefusal({400, "INVALID_ARGUMENT",
                absl::StrFormat("a %s request carries no body", req.method)},
               res);
  } else {
    return false;
  }
  // The body, if any, is not read: it must not be taken for a request.
  if (body || ReadsBody(req.method)) CloseAfterResponse(res, body);
  return true;
}

std::optional<security::Principal> HttpServer::Authorize(
    const httplib::Request& req, security::Scope scope,
    httplib::Response& res) const {
  const security::Gate* const gate = options_.gate;
  if (gate == nullptr) {
    return security::Principal{"anonymous", security::kAllScopes, {}};
  }
  std::optional<std::string_view> authorization;
  if (req.has_header("Authorization")) {
    // Valid while req lives: a reference into its headers.
    const auto it = req.headers.find("Authorization");
    authorization = it->second;
  }
  absl::StatusOr<security::Principal> principal =
      gate->Check(security::Transport::kHttp, authorization, scope);
  if (!principal.ok()) {
    if (absl::IsUnauthenticated(principal.status())) {
      res.set_header("WWW-Authenticate", "Bearer");
    }
    SetError(principal.status(), res);
    return std::nullopt;
  }
  return *std::move(principal);
}

std::function<void(const httplib::Request&, httplib::Response&)>
HttpServer::Guarded(security::Scope scope, Handler handler) const {
  return [this, scope, handler = std::move(handler)](
             const httplib::Request& req, httplib::Response& res) {
    if (std::optional<security::Principal> principal =
            Authorize(req, scope, res)) {
      handler(req, res, *principal);
    }
  };
}

std::optional<security::Scope> HttpServer::BodyScope(
    const httplib::Request& req) const {
  if (!options_.serve_api || req.method != "POST") return std::nullopt;
  if (req.path == "/v1/identify") return security::Scope::kStream;
  static const std::regex kFeedback(R"(/v1/history/[^/]+/feedback)");
  if (std::regex_match(req.path, kFeedback)) return security::Scope::kLabel;
  return std::nullopt;
}

bool HttpServer::AdmitBody(const httplib::Request& req, security::Scope scope,
                           httplib::Response& res,
                           security::Principal* principal) const {
  std::optional<security::Principal> caller = Authorize(req, scope, res);
  if (!caller.has_value()) return false;
  *principal = *std::move(caller);
  std::optional<HttpRefusal> refusal = CheckJsonContentType(req);
  if (!refusal.has_value()) {
    refusal = CheckBodyFraming(req, options_.max_body_bytes);
  }
  if (refusal.has_value()) {
    SetRefusal(*refusal, res);
    return false;
  }
  return true;
}

std::optional<std::string> HttpServer::ReadBody(
    const httplib::Request& req, security::Scope scope,
    const httplib::ContentReader& content, httplib::Response& res,
    security::Principal* principal) const {
  if (!AdmitBody(req, scope, res, principal)) {
    CloseAfterResponse(res, HasBody(req));  // its body was not read
    return std::nullopt;
  }
  // The body as it comes (Content-Length or chunked, decoded), cut at
  // the limit: nothing past it is kept.
  const size_t max_body = options_.max_body_bytes;
  std::string body;
  bool over = false;
  const bool read = content([&](const char* data, size_t size) {
    if (size > max_body - body.size()) {
      over = true;
      return false;
    }
    body.append(data, size);
    return true;
  });
  if (read && !over) return body;
  const ReadTrouble trouble = CurrentReadTrouble();
  if (over || trouble == ReadTrouble::kBodyTooLarge) {
    SetRefusal({413, "RESOURCE_EXHAUSTED",
                absl::StrFormat("the body is larger than %d bytes "
                                "(--max-message-bytes)",
                                max_body)},
               res);
  } else if (trouble == ReadTrouble::kBodyTimeout) {
    SetRefusal({408, "DEADLINE_EXCEEDED",
                absl::StrFormat("the body did not arrive within %g s "
                                "(--http-body-timeout)",
                                options_.connection.body_timeout_s)},
               res);
  } else {
    SetRefusal({400, "INVALID_ARGUMENT",
                "the body could not be read: bad chunked framing or "
                "content coding, or the connection closed"},
               res);
  }
  CloseAfterResponse(res, /*body_unread=*/true);
  return std::nullopt;
}

void HttpServer::Route() {
  if (options_.serve_metrics) {
    server_->Get("/metrics",
                 Guarded(security::Scope::kMetrics,
                         [this](const httplib::Request&, httplib::Response& res,
                                const security::Principal&) {
                           res.set_content(core_->metrics().Serialize(),
                                           "text/plain; version=0.0.4");
                         }));
  }
  server_->set_error_handler([this](const httplib::Request&,
                                    httplib::Response& res) {
    if (!res.body.empty()) return;
    const HttpConnectionOptions& connection = options_.connection;
    switch (CurrentReadTrouble()) {
      case ReadTrouble::kHeaderTimeout:
        SetRefusal({408, "DEADLINE_EXCEEDED",
                    absl::StrFormat("the request's headers did not arrive "
                                    "within %g s (--http-header-timeout)",
                                    connection.header_timeout_s)},
                   res);
        return;
      case ReadTrouble::kHeaderTooLarge:
        SetRefusal({431, "RESOURCE_EXHAUSTED",
                    absl::StrFormat("the request line and headers are "
                                    "larger than %d bytes "
                                    "(--http-max-header-bytes)",
                                    connection.max_header_bytes)},
                   res);
        return;
      default:
        break;
    }
    if (res.status == 413) {
      // Only httplib's own cap can get here (bodies are refused with
      // their message before httplib reads them).
      res.set_content(
          ErrorJson("RESOURCE_EXHAUSTED",
                    absl::StrFormat("the body is larger than %d bytes "
                                    "(--max-message-bytes)",
                                    options_.max_body_bytes)),
          kJson);
    } else if (res.status == 404) {
      res.set_content(ErrorJson("NOT_FOUND", "no such endpoint"), kJson);
    } else if (res.status == 414) {
      res.set_content(ErrorJson("INVALID_ARGUMENT",
                                "the request line is longer than 8192 bytes"),
                      kJson);
    } else if (res.status == 400) {
      res.set_content(ErrorJson("INVALID_ARGUMENT", "malformed HTTP request"),
                      kJson);
    }
  });
  if (!options_.serve_api && !options_.serve_probes) return;
  server_->Get("/healthz", [](const httplib::Request&, httplib::Response& res) {
    res.set_content("ok\n", "text/plain");
  });
  server_->Get("/readyz", [this](const httplib::Request&,
                                 httplib::Response& res) {
    std::string reason;
    if (core_->draining()) {
      reason = "draining";
    } else if (absl::StatusOr<std::shared_ptr<const ServingModelSet>> set =
                   core_->models().Find("");
               !set.ok()) {
      reason = "the default model set is not loaded: " +
               std::string(set.status().message());
    }
    res.status = reason.empty() ? 200 : 503;
    res.set_content(reason.empty() ? "ready\n" : reason + "\n", "text/plain");
  });
  if (!options_.serve_api) return;
  server_->Get("/v1/models",
               Guarded(security::Scope::kRead,
                       [this](const httplib::Request&, httplib::Response& res,
                              const security::Principal&) {
                         SetMessage(core_->ListModels(), res);
                       }));
}

void HttpServer::RouteIdentify() {
  server_->Post("/v1/identify", [this](const httplib::Request& req,
                                       httplib::Response& res,
                                       const httplib::ContentReader& content) {
    security::Principal principal;
    const std::optional<std::string> body =
        ReadBody(req, security::Scope::kStream, content, res, &principal);
    if (!body.has_value()) return;
    if (options_.limits != nullptr) {
      if (absl::Status limited = options_.limits->Charge(
              absl::StrCat(req.remote_addr, ":", req.remote_port), principal,
              body->size());
          !limited.ok()) {
        SetError(limited, res);
        return;
      }
    }
    v1::IdentifyRequest request;
    google::protobuf::util::Status parsed =
        google::protobuf::util::JsonStringToMessage(*body, &request);
    if (!parsed.ok()) {
      SetError(absl::InvalidArgumentError(
                   "the body is not an IdentifyRequest in JSON: " +
                   std::string(parsed.message())),
               res);
      return;
    }
    absl::StatusOr<v1::IdentifyResponse> answer =
        core_->Identify(request, principal.name);
    if (!answer.ok()) {
      SetError(answer.status(), res);
      return;
    }
    SetMessage(*answer, res);
  });
}

void HttpServer::RouteDashboard() {
  // The page: httplib's static file handler, which answers directories
  // with their index.html and refuses paths that leave the folder. It runs
  // before the handlers below and lets them answer when no file matches.
  if (!options_.dashboard_dir.empty()) {
    server_->set_mount_point("/", options_.dashboard_dir.string());
    server_->set_file_extension_and_mimetype_mapping("map", kJson);
  }
  EpisodeFeed* const feed = core_->feed();
  if (feed == nullptr) return;
  server_->Get("/v1/episodes",
               Guarded(security::Scope::kRead,
                       [feed](const httplib::Request&, httplib::Response& res,
                              const security::Principal&) {
                         res.set_content(feed->ActiveJson(), kJson);
                       }));
  server_->Get("/v1/identifications",
               Guarded(security::Scope::kRead,
                       [feed](const httplib::Request&, httplib::Response& res,
                              const security::Principal&) {
                         res.set_content(feed->RecentJson(), kJson);
                       }));
  const auto keepalive = std::chrono::milliseconds(
      std::max<uint32_t>(1, options_.event_keepalive_ms));
  server_->Get(
      R"(/v1/episodes/([^/]+)/events)",
      Guarded(security::Scope::kRead, [this, feed, keepalive](
                                          const httplib::Request& req,
                                          httplib::Response& res,
                                          const security::Principal&) {
        absl::StatusOr<std::unique_ptr<FeedWatcher>> watched =
            feed->Watch(req.matches[1]);
        if (!watched.ok()) {
          // 404 or 429: the connection goes, so that its worker is not
          // kept waiting for the refused watcher's next request.
          SetError(watched.status(), res);
          CloseAfterResponse(res, /*body_unread=*/false);
          return;
        }
        // Shared by the provider and the response: the watcher goes (and the
        // session's watch flag with it) when httplib drops the response.
        std::shared_ptr<FeedWatcher> watcher = *std::move(watched);
        res.set_header("Cache-Control", "no-cache");
        res.set_header("X-Accel-Buffering", "no");
        res.set_chunked_content_provider(
            "text/event-stream",
            [this, watcher, keepalive](size_t, httplib::DataSink& sink) {
              std::vector<FeedEvent> events;
              const bool more =
                  !stopping_.load() && watcher->Next(keepalive, &events);
              std::string text;
              for (const FeedEvent& event : events) {
                text +=
                    "event: " + event.type + "\ndata: " + *event.data + "\n\n";
              }
              if (text.empty() && more) text = ": keepalive\n\n";
              // A failed write is a watcher that went away: end the response.
              if (!text.empty() && !sink.write(text.data(), text.size())) {
                return false;
              }
              if (!more) sink.done();
              return true;
            });
      }));
}

void HttpServer::RouteHistory() {
  store::Recorder* const recorder = core_->recorder();
  server_->Get(
      "/v1/history",
      Guarded(security::Scope::kRead, [recorder](const httplib::Request& req,
                                                 httplib::Response& res,
                                                 const security::Principal&) {
        absl::StatusOr<v1::ListHistoryRequest> query = HistoryListParams(req);
        if (!query.ok()) {
          SetError(query.status(), res);
          return;
        }
        Answer(store::ListHistory(recorder, *query), res);
      }));
  // Before /v1/history/{id}, which would take "summary" for an episode id
  // (an episode of that id is still #<record id>).
  server_->Get("/v1/history/summary",
               Guarded(security::Scope::kRead,
                       [this, recorder](const httplib::Request& req,
                                        httplib::Response& res,
                                        const security::Principal&) {
                         absl::StatusOr<v1::HistorySummaryRequest> query =
                             HistorySummaryParams(req);
                         if (!query.ok()) {
                           SetError(query.status(), res);
                           return;
                         }
                         Answer(store::SummarizeHistory(
                                    recorder, *query,
                                    store::SafeClassesOf(core_->ListModels())),
                                res);
                       }));
  server_->Get(
      R"(/v1/history/([^/]+))",
      Guarded(security::Scope::kRead,
              [recorder](const httplib::Request& req, httplib::Response& res,
                         const security::Principal&) {
                v1::GetHistoryRequest request;
                request.set_id(req.matches[1]);
                Answer(store::GetHistory(recorder, request), res);
              }));
  server_->Post(
      R"(/v1/history/([^/]+)/feedback)",
      [this, recorder](const httplib::Request& req, httplib::Response& res,
                       const httplib::ContentReader& content) {
        security::Principal principal;
        const std::optional<std::string> body =
            ReadBody(req, security::Scope::kLabel, content, res, &principal);
        if (!body.has_value()) return;
        // The body's fields: cause, onset_seconds, note.
        v1::FeedbackRequest request;
        google::protobuf::util::JsonParseOptions strict;
        if (google::protobuf::util::Status parsed =
                google::protobuf::util::JsonStringToMessage(*body, &request,
                                                            strict);
            !parsed.ok()) {
          SetError(absl::InvalidArgumentError(
                       "the body is not feedback JSON ({\"cause\": "
                       "..., \"onset_seconds\": ..., \"note\": "
                       "...}): " +
                       std::string(parsed.message())),
                   res);
          return;
        }
        request.set_id(req.matches[1]);
        Answer(store::AddFeedback(recorder, request, principal.name), res);
      });
}

absl::StatusOr<int> HttpServer::Start() {
  absl::StatusOr<std::pair<std::string, int>> address =
      SplitAddress(options_.address, options_.address_flag);
  if (!address.ok()) return address.status();
  if (!server_->is_valid()) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "cannot serve HTTPS on %s (--%s) with --tls-cert %s, --tls-key %s%s",
        options_.address, options_.address_flag, options_.tls_cert.string(),
        options_.tls_key.string(),
        options_.tls_client_ca.empty()
            ? ""
            : ", --tls-client-ca " + options_.tls_client_ca.string()));
  }
  const auto& [host, port] = *address;
  int bound = port;
  if (port == 0) {
    bound = server_->bind_to_any_port(host);
  } else if (!server_->bind_to_port(host, port)) {
    bound = -1;
  }
  if (bound <= 0) {
    return absl::UnavailableError(absl::StrFormat(
        "cannot listen on %s (--%s)", options_.address, options_.address_flag));
  }
  thread_ = std::thread([this] { server_->listen_after_bind(); });
  return bound;
}

void HttpServer::Stop() {
  stopping_.store(true);
  if (!thread_.joinable()) return;
  // stop() does nothing before the loop runs; give it a moment to start.
  for (int i = 0; i < 1000 && !server_->is_running(); ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  server_->stop();
  thread_.join();
}

}  // namespace wentwrong::service
