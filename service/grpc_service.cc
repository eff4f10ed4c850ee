#include "service/grpc_service.h"

#include <optional>
#include <string>
#include <string_view>
#include <utility>

#include "service/status_codes.h"
#include "service/store/history.h"

namespace wentwrong::service {
namespace {

// A stream refused before it began: finishes with the refusal, reads
// nothing.
class RefusedStream final
    : public grpc::ServerBidiReactor<v1::EpisodeRequest, v1::EpisodeResponse> {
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

grpc::ServerBidiReactor<v1::EpisodeRequest, v1::EpisodeResponse>*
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
    grpc::CallbackServerContext* context, const v1::IdentifyRequest* request,
    v1::IdentifyResponse* response) {
  grpc::ServerUnaryReactor* reactor = context->DefaultReactor();
  absl::StatusOr<security::Principal> principal =
      Authorize(*context, security::Scope::kStream);
  if (!principal.ok()) {
    reactor->Finish(ToGrpcStatus(principal.status()));
    return reactor;
  }
  if (absl::Status limited = limits_->Charge(
          context->peer(), *principal,
          principal->limits.max_message_bytes != 0 ? request->ByteSizeLong()
                                                   : 0);
      !limited.ok()) {
    reactor->Finish(ToGrpcStatus(limited));
    return reactor;
  }
  absl::StatusOr<v1::IdentifyResponse> answer =
      core_->Identify(*request, principal->name);
  if (answer.ok()) *response = *std::move(answer);
  if (absl::IsUnavailable(answer.status()) && core_->draining()) {
    context->AddTrailingMetadata(
        ServiceCore::kRetryPushbackKey,
        std::to_string(ServiceCore::kDrainRetryPushbackMs));
  }
  reactor->Finish(ToGrpcStatus(answer.status()));
  return reactor;
}

grpc::ServerUnaryReactor* AnomalyServiceImpl::ListModels(
    grpc::CallbackServerContext* context,
    const v1::ListModelsRequest* /*request*/,
    v1::ListModelsResponse* response) {
  grpc::ServerUnaryReactor* reactor = context->DefaultReactor();
  if (absl::StatusOr<security::Principal> principal =
          Authorize(*context, security::Scope::kRead);
      !principal.ok()) {
    reactor->Finish(ToGrpcStatus(principal.status()));
    return reactor;
  }
  *response = core_->ListModels();
  reactor->Finish(grpc::Status::OK);
  return reactor;
}

namespace {

// A unary call answered by `run` (the response or its error) once the
// caller is allowed `scope`.
template <typename Response, typename Run>
grpc::ServerUnaryReactor* Unary(
    grpc::CallbackServerContext* context,
    const absl::StatusOr<security::Principal>& principal, Response* response,
    Run run) {
  grpc::ServerUnaryReactor* reactor = context->DefaultReactor();
  if (!principal.ok()) {
    reactor->Finish(ToGrpcStatus(principal.status()));
    return reactor;
  }
  absl::StatusOr<Response> answer = run(*principal);
  if (answer.ok()) *response = *std::move(answer);
  reactor->Finish(ToGrpcStatus(answer.status()));
  return reactor;
}

}  // namespace

grpc::ServerUnaryReactor* AnomalyServiceImpl::ListHistory(
    grpc::CallbackServerContext* context, const v1::ListHistoryRequest* request,
    v1::ListHistoryResponse* response) {
  return Unary(context, Authorize(*context, security::Scope::kRead), response,
               [&](const security::Principal&) {
                 return store::ListHistory(core_->recorder(), *request);
               });
}

grpc::ServerUnaryReactor* AnomalyServiceImpl::GetHistory(
    grpc::CallbackServerContext* context, const v1::GetHistoryRequest* request,
    v1::GetHistoryResponse* response) {
  return Unary(context, Authorize(*context, security::Scope::kRead), response,
               [&](const security::Principal&) {
                 return store::GetHistory(core_->recorder(), *request);
               });
}

grpc::ServerUnaryReactor* AnomalyServiceImpl::Feedback(
    grpc::CallbackServerContext* context, const v1::FeedbackRequest* request,
    v1::FeedbackResponse* response) {
  return Unary(context, Authorize(*context, security::Scope::kLabel), response,
               [&](const security::Principal& principal) {
                 return store::AddFeedback(core_->recorder(), *request,
                                           principal.name);
               });
}

}  // namespace wentwrong::service
