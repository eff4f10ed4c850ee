#include "service/grpc_service.h"

#include <optional>
#include <string>
#include <string_view>
#include <utility>

#include "service/raw_messages.h"
#include "service/status_codes.h"
#include "service/store/history.h"

namespace wentwrong::service {
namespace {

// A stream refused before it began: finishes with the refusal, reads
// nothing.
class RefusedStream final
    : public grpc::ServerBidiReactor<grpc::ByteBuffer, grpc::ByteBuffer> {
 public:
  explicit RefusedStream(const grpc::Status& status) { Finish(status); }
  void OnDone() override { delete this; }
};

}  // namespace

absl::StatusOr<security::Principal> AnomalyServiceImpl::Authorize(
    const grpc::CallbackServerContext& context, security::Scope scope) const {
  const auto& metadata = context.client_metadata();
  std::optional<std::string_view> authorization;
  if (const auto it = metadata.find("authorization"); it != metadata.end()) {
    authorization = std::string_view(it->second.data(), it->second.size());
  }
  return gate_->Check(security::Transport::kGrpc, authorization, scope);
}

grpc::ServerBidiReactor<grpc::ByteBuffer, grpc::ByteBuffer>*
AnomalyServiceImpl::StreamEpisode(grpc::CallbackServerContext* context) {
  absl::StatusOr<security::Principal> principal =
      Authorize(*context, security::Scope::kStream);
  if (!principal.ok()) {
    return new RefusedStream(ToGrpcStatus(principal.status()));
  }
  absl::StatusOr<security::Limits::Lease> lease =
      limits_->Acquire(context->peer(), *principal);
  if (!lease.ok()) return new RefusedStream(ToGrpcStatus(lease.status()));
  return new EpisodeReactor(context, core_, streams_, *std::move(principal),
                            *std::move(lease));
}

grpc::ServerUnaryReactor* AnomalyServiceImpl::Identify(
    grpc::CallbackServerContext* context, const grpc::ByteBuffer* request,
    grpc::ByteBuffer* response) {
  grpc::ServerUnaryReactor* reactor = context->DefaultReactor();
  absl::StatusOr<security::Principal> principal =
      Authorize(*context, security::Scope::kStream);
  if (!principal.ok()) {
    reactor->Finish(ToGrpcStatus(principal.status()));
    return reactor;
  }
  const size_t bytes = request->Length();
  if (absl::Status limited =
          limits_->Charge(context->peer(), *principal,
                          principal->limits.max_message_bytes != 0 ? bytes : 0);
      !limited.ok()) {
    reactor->Finish(ToGrpcStatus(limited));
    return reactor;
  }
  v1::IdentifyRequest parsed;
  // gRPC hands the request to the handler; parsing empties a copy.
  grpc::ByteBuffer copy(*request);
  if (!ParseBuffer(&copy, &parsed)) {
    core_->metrics().MalformedMessage("Identify");
    reactor->Finish(Malformed("wentwrong.v1.IdentifyRequest", bytes, ""));
    return reactor;
  }
  absl::StatusOr<v1::IdentifyResponse> answer =
      core_->Identify(parsed, principal->name);
  grpc::Status status = ToGrpcStatus(answer.status());
  if (answer.ok()) status = SerializeBuffer(*answer, response);
  if (absl::IsUnavailable(answer.status()) && core_->draining()) {
    context->AddTrailingMetadata(
        ServiceCore::kRetryPushbackKey,
        std::to_string(ServiceCore::kDrainRetryPushbackMs));
  }
  reactor->Finish(status);
  return reactor;
}

grpc::ServerUnaryReactor* AnomalyServiceImpl::ListModels(
    grpc::CallbackServerContext* context, const grpc::ByteBuffer* request,
    grpc::ByteBuffer* response) {
  grpc::ServerUnaryReactor* reactor = context->DefaultReactor();
  if (absl::StatusOr<security::Principal> principal =
          Authorize(*context, security::Scope::kRead);
      !principal.ok()) {
    reactor->Finish(ToGrpcStatus(principal.status()));
    return reactor;
  }
  v1::ListModelsRequest parsed;
  grpc::ByteBuffer copy(*request);
  if (!ParseBuffer(&copy, &parsed)) {
    core_->metrics().MalformedMessage("ListModels");
    reactor->Finish(
        Malformed("wentwrong.v1.ListModelsRequest", request->Length(), ""));
    return reactor;
  }
  reactor->Finish(SerializeBuffer(core_->ListModels(), response));
  return reactor;
}

namespace {

// A unary call on raw bytes answered by `run` (the response or its error)
// once the caller is allowed `scope` and the request parses as a
// `Request` (otherwise INVALID_ARGUMENT, counted under `method`).
template <typename Request, typename Response, typename Run>
grpc::ServerUnaryReactor* Unary(
    grpc::CallbackServerContext* context, ServiceCore* core, const char* method,
    const grpc::ByteBuffer* request,
    const absl::StatusOr<security::Principal>& principal,
    grpc::ByteBuffer* response, Run run) {
  grpc::ServerUnaryReactor* reactor = context->DefaultReactor();
  if (!principal.ok()) {
    reactor->Finish(ToGrpcStatus(principal.status()));
    return reactor;
  }
  Request parsed;
  grpc::ByteBuffer copy(*request);
  if (!ParseBuffer(&copy, &parsed)) {
    core->metrics().MalformedMessage(method);
    reactor->Finish(
        Malformed(Request::descriptor()->full_name(), request->Length(), ""));
    return reactor;
  }
  absl::StatusOr<Response> answer = run(parsed, *principal);
  grpc::Status status = ToGrpcStatus(answer.status());
  if (answer.ok()) status = SerializeBuffer(*answer, response);
  reactor->Finish(status);
  return reactor;
}

}  // namespace

grpc::ServerUnaryReactor* AnomalyServiceImpl::ListHistory(
    grpc::CallbackServerContext* context, const grpc::ByteBuffer* request,
    grpc::ByteBuffer* response) {
  return Unary<v1::ListHistoryRequest, v1::ListHistoryResponse>(
      context, core_, "ListHistory", request,
      Authorize(*context, security::Scope::kRead), response,
      [&](const v1::ListHistoryRequest& parsed, const security::Principal&) {
        return store::ListHistory(core_->recorder(), parsed);
      });
}

grpc::ServerUnaryReactor* AnomalyServiceImpl::GetHistory(
    grpc::CallbackServerContext* context, const grpc::ByteBuffer* request,
    grpc::ByteBuffer* response) {
  return Unary<v1::GetHistoryRequest, v1::GetHistoryResponse>(
      context, core_, "GetHistory", request,
      Authorize(*context, security::Scope::kRead), response,
      [&](const v1::GetHistoryRequest& parsed, const security::Principal&) {
        return store::GetHistory(core_->recorder(), parsed);
      });
}

grpc::ServerUnaryReactor* AnomalyServiceImpl::SummarizeHistory(
    grpc::CallbackServerContext* context, const grpc::ByteBuffer* request,
    grpc::ByteBuffer* response) {
  return Unary<v1::HistorySummaryRequest, v1::HistorySummaryResponse>(
      context, core_, "SummarizeHistory", request,
      Authorize(*context, security::Scope::kRead), response,
      [&](const v1::HistorySummaryRequest& parsed, const security::Principal&) {
        return store::SummarizeHistory(
            core_->recorder(), parsed,
            store::SafeClassesOf(core_->ListModels()));
      });
}

grpc::ServerUnaryReactor* AnomalyServiceImpl::Feedback(
    grpc::CallbackServerContext* context, const grpc::ByteBuffer* request,
    grpc::ByteBuffer* response) {
  return Unary<v1::FeedbackRequest, v1::FeedbackResponse>(
      context, core_, "Feedback", request,
      Authorize(*context, security::Scope::kLabel), response,
      [&](const v1::FeedbackRequest& parsed,
          const security::Principal& principal) {
        return store::AddFeedback(core_->recorder(), parsed, principal.name);
      });
}

}  // namespace wentwrong::service
