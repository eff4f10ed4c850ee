#include "service/http_connection.h"

#include <fcntl.h>
#include <netdb.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstring>
#include <deque>
#include <functional>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "service/http_transport.h"

// Last: the <resolv.h> it includes defines _res.
#include <httplib.h>

namespace wentwrong::service {
namespace {

using Clock = std::chrono::steady_clock;

// A connection closed after a refused body reads and drops what the client
// still sends for up to this long or this many bytes, so that the client
// reads the answer rather than a reset.
constexpr auto kLinger = std::chrono::seconds(1);
constexpr size_t kLingerBytes = 1 << 20;

Clock::time_point After(double seconds, Clock::time_point from = Clock::now()) {
  return from +
         std::chrono::duration_cast<Clock::duration>(
             std::chrono::duration<double>(std::clamp(seconds, 0.0, 1e7)));
}

struct ConnectionState {
  bool close_after = false;
  bool linger = false;
  ReadTrouble trouble = ReadTrouble::kNone;
};

// The connection the calling worker serves.
thread_local ConnectionState* current_connection = nullptr;
// When the socket the calling worker serves was accepted (queued).
thread_local Clock::time_point current_accepted_at;

// httplib's task queue, which also tells how many accepted connections
// wait for a worker.
class WorkerPool final : public httplib::TaskQueue {
 public:
  explicit WorkerPool(size_t threads) {
    for (size_t i = 0; i < std::max<size_t>(1, threads); ++i) {
      workers_.emplace_back([this] { Work(); });
    }
  }
  ~WorkerPool() override { shutdown(); }

  void enqueue(std::function<void()> job) override {
    {
      std::lock_guard<std::mutex> lock(mu_);
      jobs_.push_back({Clock::now(), std::move(job)});
      waiting_.store(jobs_.size(), std::memory_order_relaxed);
    }
    wake_.notify_one();
  }

  // Runs the jobs still queued (each closes its socket), then joins.
  void shutdown() override {
    {
      std::lock_guard<std::mutex> lock(mu_);
      stopping_ = true;
    }
    wake_.notify_all();
    for (std::thread& worker : workers_) {
      if (worker.joinable()) worker.join();
    }
  }

  size_t waiting() const { return waiting_.load(std::memory_order_relaxed); }

 private:
  void Work() {
    for (;;) {
      Job job;
      {
        std::unique_lock<std::mutex> lock(mu_);
        wake_.wait(lock, [this] { return stopping_ || !jobs_.empty(); });
        if (jobs_.empty()) return;
        job = std::move(jobs_.front());
        jobs_.pop_front();
        waiting_.store(jobs_.size(), std::memory_order_relaxed);
      }
      current_accepted_at = job.queued;
      job.run();
    }
  }

  std::mutex mu_;
  std::condition_variable wake_;
  struct Job {
    Clock::time_point queued;
    std::function<void()> run;  // httplib's process_and_close_socket
  };
  std::deque<Job> jobs_;
  bool stopping_ = false;
  std::atomic<size_t> waiting_{0};
  std::vector<std::thread> workers_;
};

// What httplib reads requests from and writes answers to: a buffered
// transport whose reads fail past the deadline and byte budget of the
// current phase (request head, or body), marking the connection's trouble.
class ConnectionStream final : public httplib::Stream {
 public:
  ConnectionStream(int fd, Transport& transport, double write_timeout_s,
                   std::function<bool()> stopping, ConnectionState& state)
      : fd_(fd),
        transport_(transport),
        write_timeout_s_(write_timeout_s),
        stopping_(std::move(stopping)),
        state_(state) {}

  void Begin(Clock::time_point deadline, uint64_t budget, ReadTrouble timeout,
             ReadTrouble too_large) {
    deadline_ = deadline;
    budget_ = budget;
    timeout_ = timeout;
    too_large_ = too_large;
  }
  bool Buffered() const { return begin_ < end_ || transport_.Pending(); }
  // Waits for the first byte of a request; false when none came by
  // `deadline` or `give_up` said so.
  bool WaitRequest(Clock::time_point deadline,
                   const std::function<bool()>& give_up) {
    return Buffered() || WaitFor(fd_, POLLIN, deadline, give_up);
  }

  bool is_readable() const override {
    return Buffered() || WaitFor(fd_, POLLIN, deadline_, stopping_);
  }
  bool is_writable() const override {
    return WaitFor(fd_, POLLOUT, After(write_timeout_s_), stopping_);
  }

  ssize_t read(char* ptr, size_t size) override {
    if (size == 0) return 0;
    if (budget_ == 0) return Fail(too_large_);
    if (begin_ == end_) {
      for (;;) {
        const ssize_t n = transport_.Read(buffer_, sizeof buffer_);
        if (n > 0) {
          begin_ = 0;
          end_ = static_cast<size_t>(n);
          break;
        }
        if (n == 0) return 0;
        if (n == kFailed) return -1;
        if (!WaitFor(fd_, transport_.wanted(), deadline_, stopping_)) {
          return stopping_() ? -1 : Fail(timeout_);
        }
      }
    }
    const size_t n =
        static_cast<size_t>(std::min<uint64_t>({size, end_ - begin_, budget_}));
    std::memcpy(ptr, buffer_ + begin_, n);
    begin_ += n;
    budget_ -= n;
    return static_cast<ssize_t>(n);
  }

  ssize_t write(const char* ptr, size_t size) override {
    if (size == 0) return 0;
    const Clock::time_point deadline = After(write_timeout_s_);
    for (;;) {
      const ssize_t n = transport_.Write(ptr, size);
      if (n > 0) return n;
      if (n != kAgain ||
          !WaitFor(fd_, transport_.wanted(), deadline, stopping_)) {
        return -1;
      }
    }
  }

  void get_remote_ip_and_port(std::string& ip, int& port) const override {
    Address(true, ip, port);
  }
  void get_local_ip_and_port(std::string& ip, int& port) const override {
    Address(false, ip, port);
  }
  socket_t socket() const override { return fd_; }

 private:
  ssize_t Fail(ReadTrouble trouble) {
    if (state_.trouble == ReadTrouble::kNone) state_.trouble = trouble;
    return -1;
  }
  void Address(bool peer, std::string& ip, int& port) const {
    sockaddr_storage address{};
    socklen_t length = sizeof address;
    sockaddr* const raw = reinterpret_cast<sockaddr*>(&address);
    if ((peer ? ::getpeername(fd_, raw, &length)
              : ::getsockname(fd_, raw, &length)) != 0) {
      return;
    }
    char host[NI_MAXHOST];
    char service[NI_MAXSERV];
    if (::getnameinfo(raw, length, host, sizeof host, service, sizeof service,
                      NI_NUMERICHOST | NI_NUMERICSERV) == 0) {
      ip = host;
      port = std::atoi(service);
    }
  }

  const int fd_;
  Transport& transport_;
  const double write_timeout_s_;
  const std::function<bool()> stopping_;
  ConnectionState& state_;
  char buffer_[16 * 1024];
  size_t begin_ = 0;
  size_t end_ = 0;
  Clock::time_point deadline_ = Clock::now();
  uint64_t budget_ = 0;
  ReadTrouble timeout_ = ReadTrouble::kHeaderTimeout;
  ReadTrouble too_large_ = ReadTrouble::kHeaderTooLarge;
};

using Process =
    std::function<bool(httplib::Stream&, bool last, bool& closed,
                       const std::function<void(httplib::Request&)>& setup)>;

// Stops sending, then reads and drops what the client still sends (up to
// kLinger, kLingerBytes), so that closing does not reset the connection
// under an answer the client has not read yet.
void Linger(int fd, Transport& transport,
            const std::function<bool()>& stopping) {
  transport.Shutdown();
  const Clock::time_point deadline = Clock::now() + kLinger;
  char sink[16 * 1024];
  for (size_t dropped = 0; dropped < kLingerBytes;) {
    const ssize_t n = transport.Read(sink, sizeof sink);
    if (n > 0) {
      dropped += static_cast<size_t>(n);
    } else if (n != kAgain ||
               !WaitFor(fd, transport.wanted(), deadline, stopping)) {
      return;
    }
  }
}

// The requests of one accepted connection, answered by httplib's
// `process` (Server::process_request).
void Serve(int fd, Transport& transport, const HttpConnectionOptions& options,
           Clock::time_point head_deadline, const WorkerPool* pool,
           const std::function<bool()>& stopping, const Process& process) {
  ConnectionState state;
  current_connection = &state;
  ConnectionStream stream(fd, transport, options.write_timeout_s, stopping,
                          state);
  const std::function<bool()> worker_wanted = [&] {
    return stopping() || (pool != nullptr && pool->waiting() > 0);
  };
  const uint32_t most = std::max<uint32_t>(
      1, options.keepalive_timeout_s > 0 ? options.keepalive_max_requests : 1);
  for (uint32_t served = 0; served < most; ++served) {
    if (served > 0) {
      if (!stream.WaitRequest(After(options.keepalive_timeout_s),
                              worker_wanted)) {
        break;
      }
      head_deadline = After(options.header_timeout_s);
    } else if (!stream.WaitRequest(head_deadline, stopping)) {
      break;
    }
    state = ConnectionState{};
    stream.Begin(head_deadline, options.max_header_bytes,
                 ReadTrouble::kHeaderTimeout, ReadTrouble::kHeaderTooLarge);
    // With connections waiting for a worker this one is given up after
    // its answer, and the answer says so (`Connection: close`): a client
    // told is not caught sending its next request into a closing socket.
    const bool last = served + 1 == most || worker_wanted();
    bool closed = false;
    const bool answered =
        process(stream, last, closed, [&](httplib::Request& req) {
          // httplib cuts every answer, errors too, into the ranges asked for,
          // each a copy in memory: several are not served.
          if (req.ranges.size() > 1) req.ranges.clear();
          stream.Begin(After(options.body_timeout_s),
                       options.max_body_wire_bytes, ReadTrouble::kBodyTimeout,
                       ReadTrouble::kBodyTooLarge);
        });
    if (!answered || closed || last || state.close_after ||
        state.trouble != ReadTrouble::kNone) {
      break;
    }
  }
  // A client that took too long is not waited for again; one that sent too
  // much may still be sending, and should read its answer.
  if (state.linger || state.trouble == ReadTrouble::kHeaderTooLarge ||
      state.trouble == ReadTrouble::kBodyTooLarge) {
    Linger(fd, transport, stopping);
  }
  current_connection = nullptr;
}

// The first request's deadline counts from the accept, its time in the
// queue included: no accepted connection waits for a worker longer than
// about --http-header-timeout behind slow clients.
Clock::time_point HeadDeadline(const HttpConnectionOptions& options) {
  return After(options.header_timeout_s, current_accepted_at);
}

// Non-blocking (every wait has a deadline), and no Nagle delay.
void Prepare(int fd) {
  const int flags = ::fcntl(fd, F_GETFL, 0);
  if (flags >= 0) ::fcntl(fd, F_SETFL, flags | O_NONBLOCK);
  const int on = 1;
  ::setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &on, sizeof on);
}

// httplib's task queue factory (called by its listen loop): a WorkerPool
// of `threads`, kept in `pool` for the connections to look at.
std::function<httplib::TaskQueue*()> PoolFactory(
    size_t threads, std::atomic<WorkerPool*>* pool) {
  return [threads, pool] {
    WorkerPool* const made = new WorkerPool(threads);
    pool->store(made);
    return made;
  };
}

// The two servers: httplib's, with process_and_close_socket (which httplib
// calls on a worker for each accepted socket) replaced by Serve.
class PlainServer final : public httplib::Server {
 public:
  PlainServer(const HttpConnectionOptions& options, size_t threads)
      : options_(options) {
    new_task_queue = PoolFactory(threads, &pool_);
  }

 private:
  bool process_and_close_socket(socket_t sock) override {
    const Clock::time_point head_deadline = HeadDeadline(options_);
    Prepare(sock);
    PlainTransport transport(sock);
    Serve(
        sock, transport, options_, head_deadline, pool_.load(),
        [this] { return svr_sock_ == INVALID_SOCKET; },
        [this](httplib::Stream& stream, bool last, bool& closed,
               const std::function<void(httplib::Request&)>& setup) {
          return process_request(stream, last, closed, setup);
        });
    ::close(sock);
    return true;
  }

  const HttpConnectionOptions options_;
  std::atomic<WorkerPool*> pool_{nullptr};
};

class TlsServer final : public httplib::SSLServer {
 public:
  TlsServer(const HttpConnectionOptions& options, size_t threads,
            const std::string& cert, const std::string& key,
            const std::string& client_ca)
      : httplib::SSLServer(cert.c_str(), key.c_str(),
                           client_ca.empty() ? nullptr : client_ca.c_str()),
        options_(options) {
    new_task_queue = PoolFactory(threads, &pool_);
  }

 private:
  bool process_and_close_socket(socket_t sock) override {
    const Clock::time_point head_deadline = HeadDeadline(options_);
    const std::function<bool()> stopping = [this] {
      return svr_sock_ == INVALID_SOCKET;
    };
    Prepare(sock);
    if (SSL* const ssl = SSL_new(ssl_context()); ssl != nullptr) {
      TlsTransport transport(ssl);
      if (SSL_set_fd(ssl, sock) == 1 &&
          transport.Accept(sock, head_deadline, stopping)) {
        Serve(sock, transport, options_, head_deadline, pool_.load(), stopping,
              [this, ssl](httplib::Stream& stream, bool last, bool& closed,
                          const std::function<void(httplib::Request&)>& setup) {
                return process_request(stream, last, closed,
                                       [ssl, &setup](httplib::Request& req) {
                                         req.ssl = ssl;
                                         setup(req);
                                       });
              });
        transport.Shutdown();
      }
    }
    ::close(sock);
    return true;
  }

  const HttpConnectionOptions options_;
  std::atomic<WorkerPool*> pool_{nullptr};
};

}  // namespace

ReadTrouble CurrentReadTrouble() {
  return current_connection == nullptr ? ReadTrouble::kNone
                                       : current_connection->trouble;
}

void CloseAfterResponse(httplib::Response& res, bool body_unread) {
  res.set_header("Connection", "close");
  if (current_connection != nullptr) {
    current_connection->close_after = true;
    current_connection->linger = current_connection->linger || body_unread;
  }
}

std::unique_ptr<httplib::Server> NewHttpServer(
    const HttpConnectionOptions& options, size_t threads,
    const std::filesystem::path& tls_cert, const std::filesystem::path& tls_key,
    const std::filesystem::path& tls_client_ca) {
  std::unique_ptr<httplib::Server> server;
  if (tls_cert.empty()) {
    server = std::make_unique<PlainServer>(options, threads);
  } else {
    server =
        std::make_unique<TlsServer>(options, threads, tls_cert.string(),
                                    tls_key.string(), tls_client_ca.string());
  }
  // What httplib's `Keep-Alive: timeout=T, max=N` answer header says.
  server->set_keep_alive_timeout(
      static_cast<time_t>(std::ceil(options.keepalive_timeout_s)));
  server->set_keep_alive_max_count(options.keepalive_max_requests);
  return server;
}

}  // namespace wentwrong::service
