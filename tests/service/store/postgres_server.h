// A real PostgreSQL server for tests: Debian's postgresql binaries, a
// cluster made by initdb in a fresh temporary folder, served by pg_ctl on a
// free loopback port, stopped (and the folder removed) by Stop or the
// destructor. No fsync (a test's data need not survive the machine), but
// every commit is written before it returns, so that a server stopped with
// -m immediate keeps what it acknowledged. As root (sessions and CI) initdb and
// the server run as the package's `postgres` user through runuser, since they
// refuse root.
#pragma once

#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <string>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"

namespace wentwrong::testing {

class PostgresServer {
 public:
  PostgresServer() = default;
  PostgresServer(const PostgresServer&) = delete;
  PostgresServer& operator=(const PostgresServer&) = delete;
  ~PostgresServer() { Destroy(); }

  // Makes the cluster (once) and starts the server. An error names the
  // step that failed and its log.
  absl::Status Start() {
    if (running_) return absl::OkStatus();
    if (dir_.empty()) {
      if (absl::Status s = Init(); !s.ok()) return s;
    }
    const std::string options = absl::StrFormat(
        "-p %d -k %s -c listen_addresses=127.0.0.1 -c fsync=off "
        "-c full_page_writes=off",
        port_, dir_.string());
    if (absl::Status s = Run(absl::StrFormat(
            "%s -D %s/data -l %s/log -w -t 60 -o '%s' start >%s/pg_ctl.out "
            "2>&1",
            Bin("pg_ctl"), dir_.string(), dir_.string(), options,
            dir_.string()));
        !s.ok()) {
      return absl::InternalError(
          absl::StrCat("pg_ctl start failed: ", s.message(), "; ", Log()));
    }
    running_ = true;
    return absl::OkStatus();
  }

  // Stops the server at once (the cluster stays, for Start again).
  absl::Status Stop() {
    if (!running_) return absl::OkStatus();
    running_ = false;
    return Run(
        absl::StrFormat("%s -D %s/data -m immediate -w stop >/dev/null "
                        "2>&1",
                        Bin("pg_ctl"), dir_.string()));
  }

  int port() const { return port_; }
  // A libpq URI of the server's `postgres` database.
  std::string url() const {
    return absl::StrFormat("postgresql://postgres@127.0.0.1:%d/postgres",
                           port_);
  }
  // Runs one SQL statement (no double quotes in it) with psql on
  // database `db`; OK when it succeeded.
  absl::Status Psql(const std::string& sql,
                    const std::string& db = "postgres") const {
    return Run(
        absl::StrFormat("psql -X -q -h 127.0.0.1 -p %d -U postgres -d %s -v "
                        "ON_ERROR_STOP=1 -c \"%s\" >/dev/null 2>&1",
                        port_, db, sql));
  }

 private:
  static std::string Bin(const std::string& name) {
    return "/usr/lib/postgresql/15/bin/" + name;
  }

  // `command` as the postgres user when root.
  absl::Status Run(const std::string& command) const {
    const std::string line =
        ::geteuid() == 0 ? absl::StrCat("runuser -u postgres -- sh -c '",
                                        Escaped(command), "'")
                         : command;
    const int rc = std::system(line.c_str());
    if (rc != 0) {
      return absl::InternalError(
          absl::StrFormat("exit status %d: %s", rc, command));
    }
    return absl::OkStatus();
  }

  // For inside '...' of sh -c.
  static std::string Escaped(const std::string& s) {
    std::string out;
    for (char c : s) {
      if (c == '\'') {
        out += "'\\''";
      } else {
        out += c;
      }
    }
    return out;
  }

  std::string Log() const {
    return absl::StrCat("see ", dir_.string(), "/log and pg_ctl.out");
  }

  static int FreePort() {
    const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
    sockaddr_in address{};
    address.sin_family = AF_INET;
    address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    address.sin_port = 0;
    socklen_t size = sizeof(address);
    int port = 0;
    if (::bind(fd, reinterpret_cast<sockaddr*>(&address), sizeof(address)) ==
            0 &&
        ::getsockname(fd, reinterpret_cast<sockaddr*>(&address), &size) == 0) {
      port = ntohs(address.sin_port);
    }
    ::close(fd);
    return port;
  }

  absl::Status Init() {
    if (!std::filesystem::exists(Bin("initdb"))) {
      return absl::FailedPreconditionError(
          "no " + Bin("initdb") +
          ": install Debian's postgresql (scripts/install-deps.sh)");
    }
    std::string pattern =
        (std::filesystem::temp_directory_path() / "ww_pg_XXXXXX").string();
    if (::mkdtemp(pattern.data()) == nullptr) {
      return absl::InternalError("mkdtemp failed");
    }
    dir_ = pattern;
    if (::geteuid() == 0 &&
        std::system(absl::StrCat("chown postgres ", dir_.string()).c_str()) !=
            0) {
      return absl::InternalError("chown postgres " + dir_.string());
    }
    port_ = FreePort();
    if (absl::Status s = Run(absl::StrFormat(
            "%s -D %s/data -U postgres -A trust --no-sync >%s/initdb.out 2>&1",
            Bin("initdb"), dir_.string(), dir_.string()));
        !s.ok()) {
      return absl::InternalError(absl::StrCat("initdb failed: ", s.message(),
                                              "; see ", dir_.string(),
                                              "/initdb.out"));
    }
    return absl::OkStatus();
  }

  void Destroy() {
    (void)Stop();
    if (!dir_.empty()) {
      std::error_code ignored;
      std::filesystem::remove_all(dir_, ignored);
      dir_.clear();
    }
  }

  std::filesystem::path dir_;
  int port_ = 0;
  bool running_ = false;
};

}  // namespace wentwrong::testing
