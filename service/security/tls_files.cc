#include "service/security/tls_files.h"

#include <openssl/bio.h>
#include <openssl/err.h>
#include <openssl/evp.h>
#include <openssl/pem.h>
#include <openssl/x509.h>

#include <fstream>
#include <memory>
#include <sstream>
#include <vector>

#include "absl/strings/str_format.h"

namespace wentwrong::service::security {
namespace {

struct BioFree {
  void operator()(BIO* bio) const { BIO_free(bio); }
};
struct X509Free {
  void operator()(X509* x) const { X509_free(x); }
};
struct KeyFree {
  void operator()(EVP_PKEY* key) const { EVP_PKEY_free(key); }
};
using BioPtr = std::unique_ptr<BIO, BioFree>;
using X509Ptr = std::unique_ptr<X509, X509Free>;
using KeyPtr = std::unique_ptr<EVP_PKEY, KeyFree>;

absl::Status Problem(const char* flag, const std::filesystem::path& path,
                     const std::string& problem) {
  return absl::InvalidArgumentError(
      absl::StrFormat("--%s %s: %s", flag, path.string(), problem));
}

// OpenSSL's first queued error as text, and the queue emptied.
std::string OpenSslError() {
  const unsigned long code = ERR_get_error();
  ERR_clear_error();
  if (code == 0) return "";
  char text[256];
  ERR_error_string_n(code, text, sizeof(text));
  return text;
}

absl::StatusOr<std::string> ReadText(const char* flag,
                                     const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return Problem(flag, path, "cannot be read");
  std::stringstream text;
  text << in.rdbuf();
  if (in.bad()) return Problem(flag, path, "error while reading");
  return text.str();
}

BioPtr Bio(const std::string& pem) {
  return BioPtr(BIO_new_mem_buf(pem.data(), static_cast<int>(pem.size())));
}

// The certificates in `pem`, first one first; an error when there is none.
absl::StatusOr<std::vector<X509Ptr>> Certificates(
    const char* flag, const std::filesystem::path& path,
    const std::string& pem) {
  std::vector<X509Ptr> certs;
  BioPtr bio = Bio(pem);
  while (X509* cert = PEM_read_bio_X509(bio.get(), nullptr, nullptr, nullptr)) {
    certs.emplace_back(cert);
  }
  ERR_clear_error();  // the end of the file reads as an error
  if (certs.empty()) {
    return Problem(flag, path, "no PEM certificate in it");
  }
  return certs;
}

}  // namespace

absl::StatusOr<TlsFiles> ReadTlsFiles(const std::filesystem::path& cert,
                                      const std::filesystem::path& key,
                                      const std::filesystem::path& client_ca) {
  TlsFiles files;
  files.cert_path = cert;
  files.key_path = key;
  files.client_ca_path = client_ca;
  absl::StatusOr<std::string> cert_pem = ReadText("tls-cert", cert);
  if (!cert_pem.ok()) return cert_pem.status();
  absl::StatusOr<std::vector<X509Ptr>> chain =
      Certificates("tls-cert", cert, *cert_pem);
  if (!chain.ok()) return chain.status();

  absl::StatusOr<std::string> key_pem = ReadText("tls-key", key);
  if (!key_pem.ok()) return key_pem.status();
  BioPtr key_bio = Bio(*key_pem);
  // An empty passphrase callback: an encrypted key fails to load here
  // rather than prompting on the terminal.
  KeyPtr private_key(PEM_read_bio_PrivateKey(
      key_bio.get(), nullptr, [](char*, int, int, void*) { return 0; },
      nullptr));
  if (private_key == nullptr) {
    const std::string why = OpenSslError();
    return Problem("tls-key", key,
                   "no unencrypted PEM private key in it" +
                       (why.empty() ? "" : " (" + why + ")"));
  }
  if (X509_check_private_key(chain->front().get(), private_key.get()) != 1) {
    ERR_clear_error();
    return Problem("tls-key", key,
                   absl::StrFormat("is not the key of the certificate in %s "
                                   "(--tls-cert)",
                                   cert.string()));
  }
  files.cert_chain_pem = *std::move(cert_pem);
  files.private_key_pem = *std::move(key_pem);

  if (!client_ca.empty()) {
    absl::StatusOr<std::string> ca_pem = ReadText("tls-client-ca", client_ca);
    if (!ca_pem.ok()) return ca_pem.status();
    absl::StatusOr<std::vector<X509Ptr>> cas =
        Certificates("tls-client-ca", client_ca, *ca_pem);
    if (!cas.ok()) return cas.status();
    files.client_ca_pem = *std::move(ca_pem);
  }
  return files;
}

}  // namespace wentwrong::service::security
