// Bytes in and out of a connection's non-blocking socket, plain or TLS
// (OpenSSL on httplib's SSL_CTX), and the wait for it to be ready: the
// parts of service/http_connection.cc that know sockets.
#pragma once

#include <openssl/ssl.h>
#include <poll.h>
#include <sys/types.h>

#include <chrono>
#include <cstddef>
#include <functional>

namespace wentwrong::service {

// Waits until `fd` is ready for `events` (POLLIN, POLLOUT); false at
// `deadline` or when `give_up` says so, which is looked at every 50 ms.
bool WaitFor(int fd, short events,
             std::chrono::steady_clock::time_point deadline,
             const std::function<bool()>& give_up);

constexpr ssize_t kAgain = -1;   // wait for wanted(), then retry
constexpr ssize_t kFailed = -2;  // the connection is broken

class Transport {
 public:
  virtual ~Transport() = default;
  // Bytes moved (> 0), 0 when the peer closed, kAgain or kFailed.
  virtual ssize_t Read(char* data, size_t size) = 0;
  virtual ssize_t Write(const char* data, size_t size) = 0;
  // Decoded bytes waiting to be read (TLS).
  virtual bool Pending() const { return false; }
  // Says the server sends no more.
  virtual void Shutdown() = 0;
  // What the last kAgain waits for.
  short wanted() const { return wanted_; }

 protected:
  short wanted_ = POLLIN;
};

class PlainTransport final : public Transport {
 public:
  explicit PlainTransport(int fd) : fd_(fd) {}
  ssize_t Read(char* data, size_t size) override;
  ssize_t Write(const char* data, size_t size) override;
  void Shutdown() override;

 private:
  ssize_t Result(ssize_t n, short wait_for);
  const int fd_;
};

// Owns `ssl` (SSL_free), set on the socket before Accept.
class TlsTransport final : public Transport {
 public:
  explicit TlsTransport(SSL* ssl) : ssl_(ssl) {}
  ~TlsTransport() override;
  TlsTransport(const TlsTransport&) = delete;
  TlsTransport& operator=(const TlsTransport&) = delete;

  // The handshake on `fd`, until `deadline` (WaitFor's `give_up`).
  bool Accept(int fd, std::chrono::steady_clock::time_point deadline,
              const std::function<bool()>& give_up);
  ssize_t Read(char* data, size_t size) override;
  ssize_t Write(const char* data, size_t size) override;
  bool Pending() const override;
  void Shutdown() override;

 private:
  ssize_t Result(int n);
  SSL* const ssl_;
};

}  // namespace wentwrong::service
