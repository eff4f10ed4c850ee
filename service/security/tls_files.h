// The PEM files of the server's TLS (--tls-cert, --tls-key,
// --tls-client-ca), read and checked before anything listens, so that a
// bad file is refused with its name and problem rather than by a failed
// handshake later.
#pragma once

#include <filesystem>
#include <string>

#include "absl/status/statusor.h"

namespace wentwrong::service::security {

struct TlsFiles {
  // The paths, as given (for httplib::SSLServer, which reads them itself).
  std::filesystem::path cert_path;
  std::filesystem::path key_path;
  std::filesystem::path client_ca_path;  // empty: no client certificates
  // Their PEM text (for grpc::SslServerCredentials).
  std::string cert_chain_pem;
  std::string private_key_pem;
  std::string client_ca_pem;
};

// Reads the certificate chain (at least one certificate), the private key
// (unencrypted) and, when `client_ca` is not empty, the client CA
// certificates, and checks that the key is the certificate's.
// InvalidArgument "<flag> <path>: <problem>" (cannot be read, no
// certificate in it, not a private key, the key does not match the
// certificate).
[[nodiscard]] absl::StatusOr<TlsFiles> ReadTlsFiles(
    const std::filesystem::path& cert, const std::filesystem::path& key,
    const std::filesystem::path& client_ca);

}  // namespace wentwrong::service::security
