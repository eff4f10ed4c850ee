#include "service/http_transport.h"

#include <openssl/err.h>
#include <sys/socket.h>

#include <algorithm>
#include <cerrno>
#include <climits>

namespace wentwrong::service {
namespace {

constexpr auto kSlice = std::chrono::milliseconds(50);

int Clip(size_t size) {
  return static_cast<int>(std::min<size_t>(size, INT_MAX));
}

}  // namespace

bool WaitFor(int fd, short events,
             std::chrono::steady_clock::time_point deadline,
             const std::function<bool()>& give_up) {
  using Clock = std::chrono::steady_clock;
  for (;;) {
    if (give_up()) return false;
    const Clock::time_point now = Clock::now();
    if (now >= deadline) return false;
    const auto slice = std::min<Clock::duration>(deadline - now, kSlice);
    const int ms = static_cast<int>(
        std::chrono::ceil<std::chrono::milliseconds>(slice).count());
    pollfd p{fd, events, 0};
    const int ready = ::poll(&p, 1, std::max(1, ms));
    if (ready > 0) return true;  // errors too: the next read or write says
    if (ready < 0 && errno != EINTR) return false;
  }
}

ssize_t PlainTransport::Read(char* data, size_t size) {
  return Result(::recv(fd_, data, size, 0), POLLIN);
}

ssize_t PlainTransport::Write(const char* data, size_t size) {
  return Result(::send(fd_, data, size, MSG_NOSIGNAL), POLLOUT);
}

void PlainTransport::Shutdown() { ::shutdown(fd_, SHUT_WR); }

ssize_t PlainTransport::Result(ssize_t n, short wait_for) {
  if (n >= 0) return n;
  if (errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR) {
    wanted_ = wait_for;
    return kAgain;
  }
  return kFailed;
}

TlsTransport::~TlsTransport() { SSL_free(ssl_); }

bool TlsTransport::Accept(int fd,
                          std::chrono::steady_clock::time_point deadline,
                          const std::function<bool()>& give_up) {
  for (;;) {
    ERR_clear_error();
    const int done = SSL_accept(ssl_);
    if (done == 1) return true;
    if (Result(done) != kAgain || !WaitFor(fd, wanted_, deadline, give_up)) {
      return false;
    }
  }
}

ssize_t TlsTransport::Read(char* data, size_t size) {
  ERR_clear_error();
  return Result(SSL_read(ssl_, data, Clip(size)));
}

ssize_t TlsTransport::Write(const char* data, size_t size) {
  ERR_clear_error();
  return Result(SSL_write(ssl_, data, Clip(size)));
}

bool TlsTransport::Pending() const { return SSL_pending(ssl_) > 0; }

void TlsTransport::Shutdown() {
  ERR_clear_error();
  (void)SSL_shutdown(ssl_);
  ERR_clear_error();
}

ssize_t TlsTransport::Result(int n) {
  if (n > 0) return n;
  switch (SSL_get_error(ssl_, n)) {
    case SSL_ERROR_WANT_READ:
      wanted_ = POLLIN;
      return kAgain;
    case SSL_ERROR_WANT_WRITE:
      wanted_ = POLLOUT;
      return kAgain;
    case SSL_ERROR_ZERO_RETURN:
      return 0;
    default:
      ERR_clear_error();
      return kFailed;
  }
}

}  // namespace wentwrong::service
