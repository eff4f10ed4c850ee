#include "service/grpc_service.h"

#include <string>
#include <utility>

#include "service/status_codes.h"

namespace wentwrong::service {
namespace {

// Every caller, until credentials are checked.
security::Principal Anonymous() {
  security::Principal anonymous;
  anonymous.name = "anonymous";
  return anonymous;
}

// A stream refused before it began: finishes with the refusal, reads
// nothing.
class RefusedStream final
    : public grpc::ServerBidiReactor<v1::EpisodeRequest, v1::EpisodeResponse> {
 public:
  explicit RefusedStream(const grpc::Status& status) { Finish(status); }
  void OnDone() override { delete this; }
};

}  // namespace

grpc::ServerBidiReactor<v1::EpisodeRequest, v1::EpisodeResponse>*
AnomalyServiceImpl::StreamEpisode(grpc::CallbackServerContext* context) {
  absl::StatusOr<security::Limits::Lease> lease =
      limits_->Acquire(context->peer(), Anonymous());
  if (!lease.ok()) return new RefusedStream(ToGrpcStatus(lease.status()));
  return new EpisodeReactor(context, core_, streams_, *std::move(lease));
}

grpc::ServerUnaryReactor* AnomalyServiceImpl::Identify(
    grpc::CallbackServerContext* context, const v1::IdentifyRequest* request,
    v1::IdentifyResponse* response) {
  grpc::ServerUnaryReactor* reactor = context->DefaultReactor();
  if (absl::Status limited = limits_->Charge(context->peer(), Anonymous(), 0);
      !limited.ok()) {
    reactor->Finish(ToGrpcStatus(limited));
    return reactor;
  }
  absl::StatusOr<v1::IdentifyResponse> answer = core_->Identify(*request);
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
  *response = core_->ListModels();
  reactor->Finish(grpc::Status::OK);
  return reactor;
}

}  // namespace wentwrong::service
