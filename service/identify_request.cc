// ExpandIdentifyRequest and RunIdentify: a whole episode in one call is the
// stream it stands for, driven through one Session.
#include <utility>

#include "service/session.h"

namespace wentwrong::service {

std::vector<v1::EpisodeRequest> ExpandIdentifyRequest(
    const v1::IdentifyRequest& request) {
  std::vector<v1::EpisodeRequest> out;
  out.reserve(2 + request.observations_size() + request.plan_events_size());
  uint64_t seq = 1;
  v1::EpisodeRequest& start = out.emplace_back();
  start.set_seq(seq++);
  *start.mutable_start() = request.start();
  // Merge by time, a plan event first at equal times: it applies to the
  // observation made at its time. A time that does not compare (NaN) keeps
  // the request in its own list's order; the session refuses it.
  int o = 0, p = 0;
  const int no = request.observations_size();
  const int np = request.plan_events_size();
  while (o < no || p < np) {
    v1::EpisodeRequest& next = out.emplace_back();
    next.set_seq(seq++);
    const bool plan_first =
        p < np &&
        (o >= no || request.plan_events(p).t() <= request.observations(o).t());
    if (plan_first) {
      *next.mutable_plan() = request.plan_events(p++);
    } else {
      *next.mutable_observation() = request.observations(o++);
    }
  }
  v1::EpisodeRequest& end = out.emplace_back();
  end.set_seq(seq);
  end.mutable_end();
  return out;
}

absl::StatusOr<v1::IdentifyResponse> RunIdentify(
    const v1::IdentifyRequest& request,
    std::shared_ptr<const ServingModelSet> models,
    const SessionOptions& options, SessionObserver* observer) {
  absl::StatusOr<std::unique_ptr<Session>> session =
      Session::Create(request.start(), std::move(models), options, observer);
  if (!session.ok()) return session.status();
  v1::IdentifyResponse response;
  *response.mutable_session() = (*session)->info();
  const std::vector<v1::EpisodeRequest> requests =
      ExpandIdentifyRequest(request);
  std::vector<v1::EpisodeResponse> answers;
  for (size_t i = 1; i < requests.size(); ++i) {
    answers.clear();
    (*session)->Handle(requests[i], &answers);
    for (v1::EpisodeResponse& a : answers) {
      switch (a.kind_case()) {
        case v1::EpisodeResponse::kStep:
          if (request.include_steps()) {
            *response.add_steps() = std::move(*a.mutable_step());
          }
          break;
        case v1::EpisodeResponse::kIdentification:
          *response.add_identifications() =
              std::move(*a.mutable_identification());
          break;
        case v1::EpisodeResponse::kError:
          *response.add_errors() = std::move(a);
          break;
        default:
          break;
      }
    }
  }
  return response;
}

}  // namespace wentwrong::service
