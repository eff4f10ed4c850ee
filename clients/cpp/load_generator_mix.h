// The clients a soak mixes in with the robots of the load generator: idle
// clients, which open a stream and go silent until the server's idle
// timeout ends it, and misbehaving clients, which send bad requests one
// stream at a time and check that each gets its clear error. Each runs on
// a thread of its own, on the synchronous gRPC API, over a channel of its
// own; the robots' channels are not touched.
#pragma once

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "clients/cpp/episode_client.h"
#include "engine/data/dataset.h"
#include "grpcpp/grpcpp.h"
#include "wentwrong/v1/service.grpc.pb.h"

namespace wentwrong::client {

// What the mixed-in clients saw. Every stream one of them opened ends up in
// exactly one of: an idle eviction told why, a misbehaviour answered with
// its expected error, or an unexpected outcome (with an example); streams
// cut at the end of the run are not counted.
struct MixReport {
  // Idle clients' streams the server ended; of those, the ones ended with
  // DEADLINE_EXCEEDED and a message naming --idle-timeout (the others are
  // unexpected).
  uint64_t idle_streams = 0;
  uint64_t idle_told_why = 0;
  // Misbehaviour (Misbehaviour names) -> streams that got the expected
  // error and (for those the session survives) went on to End.
  std::map<std::string, uint64_t> misbehaved;
  // Outcomes that were not the expected ones, and the first few of them,
  // "<client>: <what happened>".
  uint64_t unexpected = 0;
  std::vector<std::string> unexpected_examples;

  uint64_t misbehaved_total() const;
  // Adds `other`'s counts (examples up to the usual few).
  void Merge(const MixReport& other);
};

struct MixOptions {
  // Idle and misbehaving clients (each >= 0). Default 0.
  int idle_clients = 0;
  int misbehaving_clients = 0;
  // Start.engines and model_set of the streams that are to succeed. Default
  // empty: every engine of the default set.
  std::string model_set;
  std::vector<std::string> engines;
  // The server's --max-message-bytes: the oversize misbehaviour sends a
  // request 64 KiB larger. Default 4 MiB (wentwrongd's default).
  int server_max_message_bytes = 4 << 20;
  // TLS and the bearer token of the clients' channels (episode_client.h);
  // RunLoad passes LoadOptions.security. Default: plaintext, no token.
  ChannelSecurity security;
  // The server's --max-id-bytes and --max-note-bytes: the maximal-strings
  // client sends every name and note at these lengths. Default wentwrongd's
  // (128 and 1024).
  int max_id_bytes = 128;
  int max_note_bytes = 1024;
  // Seconds a misbehaving client waits between its streams (>= 0).
  // Default 1.
  double misbehave_pause_seconds = 1;
  // Seconds the client that does not read waits, reading nothing, after
  // its last write before it reads what came (>= 0): set it above the
  // server's --idle-timeout. Default 70.
  double not_reading_seconds = 70;
  // Seconds any stream of these clients may last before it counts as
  // unexpected and is cancelled (> 0): set it above the server's
  // --idle-timeout and not_reading_seconds. Default 120.
  double give_up_seconds = 120;
};

// The misbehaviours, in the order each misbehaving client cycles through
// them (client k starts at the k-th): an observation before Start
// (FAILED_PRECONDITION, "must be Start"); an earlier request sent again, seq
// and t going back (a RequestError on observation.t, then the episode goes
// on to End); a NaN gripper force (a RequestError "must be finite", the
// episode goes on); an unknown engine in Start (NOT_FOUND naming it); a
// request larger than the server's limit (RESOURCE_EXHAUSTED); a client
// that streams a long episode (3,000 observations) as fast as it can and
// reads none of its answers for not_reading_seconds: either they fit the
// flow-control windows and it then reads them all and the End
// identification, or the server, blocked writing to it, stops reading and
// ends it at its idle timeout (DEADLINE_EXCEEDED naming --idle-timeout);
// a whole episode with every string at its limit (the episode id at 256
// bytes, names at max_id_bytes, notes at max_note_bytes) and one object id
// a byte over (every request answered, one RequestError naming
// observation.manipulation.objects[0].id with a bounded message, then the
// End identification). The oversize and non-reading clients use a
// connection of their own for each such stream.
const std::vector<std::string>& Misbehaviours();

// Runs the clients against `target` from Start() to Stop(). Thread-safe
// report(); Start and Stop from one thread.
class MixClients {
 public:
  // `episodes` (not empty) must outlive this object.
  MixClients(std::string target, const std::vector<Episode>* episodes,
             MixOptions options);
  ~MixClients();  // Stop()s
  MixClients(const MixClients&) = delete;
  MixClients& operator=(const MixClients&) = delete;

  // Starts the client threads (once).
  void Start();
  // Cancels the streams still open (not counted) and joins the threads.
  void Stop();
  // The counts so far.
  MixReport report() const;

 private:
  // A channel (a connection of its own) with room for the oversize request.
  std::shared_ptr<grpc::Channel> NewChannel() const;
  void Idle(int index);
  void Misbehave(int index);
  // The stream's context, cancellable by Stop() while registered.
  bool Register(grpc::ClientContext* context);
  void Unregister(grpc::ClientContext* context);
  void Count(const std::string& client, bool expected, const std::string& what);
  void SleepFor(double seconds);

  const std::string target_;
  const std::vector<Episode>* const episodes_;
  const MixOptions options_;
  std::unique_ptr<v1::AnomalyService::Stub> stub_;
  std::vector<std::thread> threads_;
  std::atomic<bool> stop_{false};

  mutable std::mutex mu_;
  std::set<grpc::ClientContext*> live_;  // guarded by mu_
  MixReport report_;                     // guarded by mu_
  std::condition_variable wake_;
};

}  // namespace wentwrong::client
