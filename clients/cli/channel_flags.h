// The flags of the commands that call wentwrongd over gRPC (replay, load):
// TLS (--tls-ca, --tls-cert, --tls-key, --tls-server-name) and a bearer
// token (--token-file).
#pragma once

#include <string>

#include "absl/status/statusor.h"
#include "clients/cpp/episode_client.h"
#include "common/flags.h"

namespace wentwrong::cli {

struct ChannelFlags {
  std::string tls_ca;
  std::string tls_cert;
  std::string tls_key;
  std::string tls_server_name;
  std::string token_file;
};

// Registers the flags above on `flags`; `f` must outlive the parse.
void AddChannelFlags(FlagSet& flags, ChannelFlags* f);

// The channel security the flags ask for (the token read from
// --token-file). InvalidArgument naming the flag: --tls-cert without
// --tls-key (or the reverse), --tls-server-name without TLS, a token file
// that cannot be read or is empty.
[[nodiscard]] absl::StatusOr<client::ChannelSecurity> ToChannelSecurity(
    const ChannelFlags& f);

}  // namespace wentwrong::cli
