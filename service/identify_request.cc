// ExpandIdentifyRequest and RunIdentify: a whole episode in one call is the
// stream it stands for, driven through one Session.
#include <utility>

#include "absl/strings/str_cat.h"
#include "service/session.h"

namespace wentwrong::service {

std::vector<v1::EpisodeRequest> ExpandIdentifyRequest(
    const v1::IdentifyRequest& request) {
  std::vector<v1::EpisodeRequest> out;
  out.reserve(2 + request.observations_size() + request.plan_events_size() +
              request.raw_samples_size());
  uint64_t seq = 1;
  v1::EpisodeRequest& start = out.emplace_back();
  start.set_seq(seq++);
  *start.mutable_start() = request.start();
  // Merge by time; at equal times a plan event first (it applies to the
  // observation made at its time), then an observation, then a raw
  // sample. A time that does not compare (NaN) keeps the request in its
  // own list's order; the session refuses it.
  int o = 0, p = 0, r = 0;
  const int no = request.observations_size();
  const int np = request.plan_events_size();
  const int nr = request.raw_samples_size();
  // Does the head of one list go before that of a later list (in the
  // order plan, observation, raw)?
  const auto before = [](bool here, double t, bool there, double u) {
    return here && (!there || t <= u);
  };
  while (o < no || p < np || r < nr) {
    const bool has_p = p < np, has_o = o < no, has_r = r < nr;
    const double tp = has_p ? request.plan_events(p).t() : 0;
    const double to = has_o ? request.observations(o).t() : 0;
    const double tr = has_r ? request.raw_samples(r).t() : 0;
    v1::EpisodeRequest& next = out.emplace_back();
    next.set_seq(seq++);
    if (before(has_p, tp, has_o, to) && before(has_p, tp, has_r, tr)) {
      *next.mutable_plan() = request.plan_events(p++);
    } else if (before(has_o, to, has_r, tr)) {
      *next.mutable_observation() = request.observations(o++);
    } else {
      *next.mutable_raw() = request.raw_samples(r++);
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
  // The answer's size so far: it may not pass what a client accepts.
  size_t bytes = response.ByteSizeLong();
  size_t steps = 0, errors = 0;
  for (size_t i = 1; i < requests.size(); ++i) {
    answers.clear();
    (*session)->Handle(requests[i], &answers);
    for (v1::EpisodeResponse& a : answers) {
      const bool kept = a.kind_case() != v1::EpisodeResponse::kStep ||
                        request.include_steps();
      if (kept) {
        // Each element costs its bytes and at most 6 of tag and length.
        bytes += 6 + (a.kind_case() == v1::EpisodeResponse::kStep
                          ? a.step().ByteSizeLong()
                      : a.kind_case() == v1::EpisodeResponse::kIdentification
                          ? a.identification().ByteSizeLong()
                          : a.ByteSizeLong());
        steps += a.kind_case() == v1::EpisodeResponse::kStep;
        errors += a.kind_case() == v1::EpisodeResponse::kError;
      }
      if (bytes > kMaxAnswerBytes) {
        return absl::ResourceExhaustedError(absl::StrCat(
            "the answer would be more than ", kMaxAnswerBytes,
            " bytes, the most a client accepts (", steps, " steps",
            request.include_steps() ? " with include_steps" : "", ", ", errors,
            " refused requests so far, at request ", i + 1, " of ",
            requests.size(),
            "); ask without include_steps, send fewer "
            "refused requests, or stream the episode (StreamEpisode)"));
      }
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
