#include "clients/cli/channel_flags.h"

#include "absl/strings/str_cat.h"

namespace wentwrong::cli {

void AddChannelFlags(FlagSet& flags, ChannelFlags* f) {
  flags.AddString("tls-ca", &f->tls_ca,
                  "PEM CA certificates to check the server's certificate "
                  "with: the channel speaks TLS (empty: plaintext)");
  flags.AddString("tls-cert", &f->tls_cert,
                  "PEM client certificate chain, for a server asking for "
                  "one (mutual TLS; needs --tls-key)");
  flags.AddString("tls-key", &f->tls_key, "PEM private key of --tls-cert");
  flags.AddString("tls-server-name", &f->tls_server_name,
                  "name the server's certificate must carry when it is not "
                  "the --server host (empty: that host)");
  flags.AddString("token-file", &f->token_file,
                  "file holding a bearer token sent on every call (empty: "
                  "none)");
}

absl::StatusOr<client::ChannelSecurity> ToChannelSecurity(
    const ChannelFlags& f) {
  if (f.tls_cert.empty() != f.tls_key.empty()) {
    return absl::InvalidArgumentError(f.tls_key.empty()
                                          ? "--tls-cert needs --tls-key"
                                          : "--tls-key needs --tls-cert");
  }
  client::ChannelSecurity security;
  security.tls_ca = f.tls_ca;
  security.tls_cert = f.tls_cert;
  security.tls_key = f.tls_key;
  security.tls_server_name = f.tls_server_name;
  if (!security.tls_server_name.empty() && !security.tls()) {
    return absl::InvalidArgumentError(
        "--tls-server-name needs TLS (--tls-ca or --tls-cert)");
  }
  if (!f.token_file.empty()) {
    absl::StatusOr<std::string> token = client::ReadTokenFile(f.token_file);
    if (!token.ok()) {
      return absl::InvalidArgumentError(
          absl::StrCat("--token-file: ", token.status().message()));
    }
    security.token = *std::move(token);
  }
  return security;
}

}  // namespace wentwrong::cli
