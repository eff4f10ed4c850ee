#include "service/grpc_service.h"

#include <string>
#include <utility>

#include "service/status_codes.h"

namespace wentwrong::service {

grpc::ServerBidiReactor<v1::EpisodeRequest, v1::EpisodeResponse>*
AnomalyServiceImpl::StreamEpisode(grpc::CallbackServerContext* context) {
  return new EpisodeReactor(context, core_, streams_);
}

grpc::ServerUnaryReactor* AnomalyServiceImpl::Identify(
    grpc::CallbackServerContext* context, const v1::IdentifyRequest* request,
    v1::IdentifyResponse* response) {
  grpc::ServerUnaryReactor* reactor = context->DefaultReactor();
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
