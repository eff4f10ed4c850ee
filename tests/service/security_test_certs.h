// Certificates the security tests make themselves (OpenSSL): a CA, and
// server and client certificates it signs, as PEM text and files.
#pragma once

#include <filesystem>
#include <string>

namespace wentwrong::testing {

struct Pem {
  std::string cert;  // PEM certificate
  std::string key;   // PEM private key (unencrypted, P-256)
};

// A self-signed CA certificate named `name`, valid for a day.
Pem MakeCa(const std::string& name);

// A certificate for `name` signed by `ca`; a server certificate carries
// the names localhost and 127.0.0.1 (subjectAltName), a client one the
// clientAuth usage.
Pem MakeLeaf(const Pem& ca, const std::string& name, bool server);

// The PEM files of one test: ca.pem, server.pem/-key.pem, client.pem/
// -key.pem (signed by the CA), other-ca.pem and other-client.pem/-key.pem
// (a second CA the server does not trust), in `dir` (made).
struct TestPki {
  std::filesystem::path dir;
  std::filesystem::path ca, server_cert, server_key, client_cert, client_key;
  std::filesystem::path other_ca, other_client_cert, other_client_key;
};
TestPki WriteTestPki(const std::filesystem::path& dir);

void WriteText(const std::filesystem::path& path, const std::string& text);
std::string ReadText(const std::filesystem::path& path);

}  // namespace wentwrong::testing
