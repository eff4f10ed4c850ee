#include "tests/service/raw_http.h"

#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <cstdlib>

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_format.h"

namespace wentwrong::testing {

RawHttp::RawHttp(int port) {
  fd_ = ::socket(AF_INET, SOCK_STREAM, 0);
  if (fd_ < 0) return;
  sockaddr_in address{};
  address.sin_family = AF_INET;
  address.sin_port = htons(static_cast<uint16_t>(port));
  address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  if (::connect(fd_, reinterpret_cast<sockaddr*>(&address), sizeof address) !=
      0) {
    ::close(fd_);
    fd_ = -1;
  }
}

RawHttp::~RawHttp() {
  if (fd_ >= 0) ::close(fd_);
}

bool RawHttp::Send(std::string_view bytes) {
  while (!bytes.empty()) {
    const ssize_t n = ::send(fd_, bytes.data(), bytes.size(), MSG_NOSIGNAL);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) return false;
    bytes.remove_prefix(static_cast<size_t>(n));
  }
  return true;
}

bool RawHttp::Readable() {
  if (!buffer_.empty()) return true;
  pollfd p{fd_, POLLIN, 0};
  return ::poll(&p, 1, 0) > 0;
}

bool RawHttp::Fill(std::chrono::seconds timeout) {
  pollfd p{fd_, POLLIN, 0};
  const int ready = ::poll(&p, 1, static_cast<int>(timeout.count() * 1000));
  if (ready <= 0) return false;
  char data[16 * 1024];
  const ssize_t n = ::recv(fd_, data, sizeof data, 0);
  if (n <= 0) return false;
  buffer_.append(data, static_cast<size_t>(n));
  return true;
}

std::optional<std::string> RawHttp::Line(std::chrono::seconds timeout) {
  for (;;) {
    const size_t end = buffer_.find("\r\n");
    if (end != std::string::npos) {
      std::string line = buffer_.substr(0, end);
      buffer_.erase(0, end + 2);
      return line;
    }
    if (!Fill(timeout)) return std::nullopt;
  }
}

std::optional<RawResponse> RawHttp::Read(std::chrono::seconds timeout) {
  RawResponse response;
  std::optional<std::string> status = Line(timeout);
  // "HTTP/1.1 200 OK"
  if (!status.has_value() || status->size() < 12 ||
      !absl::SimpleAtoi(status->substr(9, 3), &response.status)) {
    return std::nullopt;
  }
  for (;;) {
    std::optional<std::string> line = Line(timeout);
    if (!line.has_value()) return std::nullopt;
    if (line->empty()) break;
    const size_t colon = line->find(':');
    if (colon == std::string::npos) continue;
    response.headers[absl::AsciiStrToLower(line->substr(0, colon))] =
        std::string(absl::StripAsciiWhitespace(line->substr(colon + 1)));
  }
  const auto header = [&](const std::string& name) {
    const auto it = response.headers.find(name);
    return it == response.headers.end() ? std::string() : it->second;
  };
  if (absl::EqualsIgnoreCase(header("transfer-encoding"), "chunked")) {
    for (;;) {
      std::optional<std::string> size_line = Line(timeout);
      if (!size_line.has_value()) return std::nullopt;
      const size_t size = std::strtoul(size_line->c_str(), nullptr, 16);
      while (buffer_.size() < size + 2) {
        if (!Fill(timeout)) return std::nullopt;
      }
      response.body += buffer_.substr(0, size);
      buffer_.erase(0, size + 2);
      if (size == 0) return response;
    }
  }
  size_t length = 0;
  if (absl::SimpleAtoi(header("content-length"), &length)) {
    while (buffer_.size() < length) {
      if (!Fill(timeout)) return std::nullopt;
    }
  } else {
    while (Fill(timeout)) {
    }
    length = buffer_.size();
  }
  response.body = buffer_.substr(0, length);
  buffer_.erase(0, length);
  return response;
}

bool RawHttp::ClosedByServer(std::chrono::seconds timeout) {
  buffer_.clear();
  for (;;) {
    pollfd p{fd_, POLLIN, 0};
    if (::poll(&p, 1, static_cast<int>(timeout.count() * 1000)) <= 0) {
      return false;
    }
    char data[16 * 1024];
    const ssize_t n = ::recv(fd_, data, sizeof data, 0);
    if (n <= 0) return true;  // the close, or a reset
  }
}

std::string Chunk(std::string_view data) {
  return absl::StrFormat("%x\r\n%s\r\n", data.size(), data);
}

}  // namespace wentwrong::testing
