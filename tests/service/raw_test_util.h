// Simulated episodes with their raw sensor streams, for the tests of raw
// samples in sessions and through the server.
#pragma once

#include <vector>

#include "engine/data/dataset.h"
#include "wentwrong/v1/raw.pb.h"
#include "wentwrong/v1/service.pb.h"

namespace wentwrong::testing {

struct RawEpisode {
  Episode episode;                 // as recorded (fused observations)
  std::vector<v1::RawSample> raw;  // the raw streams behind it, in order
};

// Three simulated episodes (seed 11: one DIS, one LOC, one UNB), made once
// per process; their raw streams are sim::MakeRawStreams' with its
// default options.
const std::vector<RawEpisode>& RawEpisodes();

// The episode's raw form: Start (seq 1), its raw samples and the plan
// events derived from its recorded actions merged by time, End
// (client::RawEpisodeRequests).
std::vector<v1::EpisodeRequest> RawStream(const RawEpisode& e);

}  // namespace wentwrong::testing
