// The tokens file (parse errors naming the line, scopes, limits), the
// token store's checks and reloads, and the TLS files' checks, without a
// server.
#include <unistd.h>
#include <filesystem>
#include <string>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "prometheus/registry.h"
#include "prometheus/text_serializer.h"
#include "service/security/gate.h"
#include "service/security/tls_files.h"
#include "service/security/token_store.h"
#include "tests/engine/data/test_episodes.h"
#include "tests/service/security_test_certs.h"

namespace wentwrong::testing {
namespace {

namespace fs = std::filesystem;
using service::security::ParseTokens;
using service::security::Principal;
using service::security::ReadTlsFiles;
using service::security::Scope;
using service::security::TokenStore;
using service::security::TokenStoreOptions;
using ::testing::HasSubstr;

constexpr char kTokens[] =
    "# fleet tokens\n"
    "\n"
    "robots   robots-secret-0123456789  stream  max_streams=3 "
    "max_messages_per_second=12.5 max_message_bytes=65536\n"
    "dash     dash-secret-0123456789    read,metrics   # the dashboard\n"
    "admin    admin-secret-0123456789   *\n";

std::string ErrorOf(const std::string& text) {
  absl::StatusOr<service::security::TokenTable> table =
      ParseTokens(text, "tokens.txt");
  EXPECT_FALSE(table.ok()) << text;
  return table.ok() ? "" : std::string(table.status().message());
}

TEST(TokensFileTest, ReadsNamesScopesAndLimits) {
  absl::StatusOr<service::security::TokenTable> table =
      ParseTokens(kTokens, "tokens.txt");
  ASSERT_TRUE(table.ok()) << table.status();
  ASSERT_EQ(table->by_digest.size(), 3u);
  const Principal& robots = table->by_digest.at(
      service::security::TokenDigest("robots-secret-0123456789"));
  EXPECT_EQ(robots.name, "robots");
  EXPECT_TRUE(robots.Allows(Scope::kStream));
  EXPECT_FALSE(robots.Allows(Scope::kRead));
  EXPECT_EQ(robots.limits.max_streams, 3u);
  EXPECT_DOUBLE_EQ(robots.limits.max_messages_per_second, 12.5);
  EXPECT_EQ(robots.limits.max_message_bytes, 65536u);
  const Principal& dash = table->by_digest.at(
      service::security::TokenDigest("dash-secret-0123456789"));
  EXPECT_TRUE(dash.Allows(Scope::kRead));
  EXPECT_TRUE(dash.Allows(Scope::kMetrics));
  EXPECT_FALSE(dash.Allows(Scope::kStream));
  EXPECT_EQ(dash.limits.max_streams, 0u);
  const Principal& admin = table->by_digest.at(
      service::security::TokenDigest("admin-secret-0123456789"));
  EXPECT_EQ(admin.scopes, service::security::kAllScopes);
  EXPECT_TRUE(admin.Allows(Scope::kLabel));
}

TEST(TokensFileTest, TheLabelScopeIsItsOwn) {
  absl::StatusOr<service::security::TokenTable> table = ParseTokens(
      "operator operator-secret-0123456789 read,label\n"
      "viewer   viewer-secret-0123456789   read\n",
      "tokens.txt");
  ASSERT_TRUE(table.ok()) << table.status();
  const Principal& op = table->by_digest.at(
      service::security::TokenDigest("operator-secret-0123456789"));
  EXPECT_TRUE(op.Allows(Scope::kLabel));
  EXPECT_TRUE(op.Allows(Scope::kRead));
  const Principal& viewer = table->by_digest.at(
      service::security::TokenDigest("viewer-secret-0123456789"));
  EXPECT_FALSE(viewer.Allows(Scope::kLabel));
  EXPECT_STREQ(service::security::ScopeName(Scope::kLabel), "label");
}

TEST(TokensFileTest, ErrorsNameTheFileLineAndProblem) {
  const std::string ok = "a aaaaaaaaaaaaaaaaaaaa stream\n";
  EXPECT_THAT(ErrorOf(ok + "b bbbbbbbbbbbbbbbbbbbb\n"),
              HasSubstr("tokens.txt:2: want <name> <token> <scopes>"));
  EXPECT_THAT(ErrorOf(ok + "b bbbbbbbbbbbbbbbbbbbb write\n"),
              HasSubstr("tokens.txt:2: unknown scope \"write\""));
  EXPECT_THAT(ErrorOf(ok + "\n# c\nb bbbbbbbbbbbbbbbbbbbb stream,\n"),
              HasSubstr("tokens.txt:4: unknown scope \"\""));
  EXPECT_THAT(ErrorOf(ok + "a bbbbbbbbbbbbbbbbbbbb read\n"),
              HasSubstr("tokens.txt:2: name \"a\" is already on line 1"));
  EXPECT_THAT(ErrorOf(ok + "b aaaaaaaaaaaaaaaaaaaa read\n"),
              HasSubstr("tokens.txt:2: the token of \"b\" is also the token "
                        "of \"a\""));
  EXPECT_THAT(ErrorOf("b short stream\n"),
              HasSubstr("tokens.txt:1: the token of \"b\" has 5 characters: "
                        "want at least 16"));
  EXPECT_THAT(
      ErrorOf("b bbbbbbbbbbbbbbbbbbbb stream max_streams=0\n"),
      HasSubstr("tokens.txt:1: max_streams=\"0\": want a whole number"));
  EXPECT_THAT(ErrorOf("b bbbbbbbbbbbbbbbbbbbb stream "
                      "max_messages_per_second=-1\n"),
              HasSubstr("tokens.txt:1: max_messages_per_second=\"-1\""));
  EXPECT_THAT(ErrorOf("b bbbbbbbbbbbbbbbbbbbb stream burst=3\n"),
              HasSubstr("tokens.txt:1: unknown field \"burst\""));
  EXPECT_THAT(ErrorOf("b bbbbbbbbbbbbbbbbbbbb stream max_streams=1 "
                      "max_streams=2\n"),
              HasSubstr("tokens.txt:1: max_streams is given twice"));
  EXPECT_THAT(ErrorOf("b/c bbbbbbbbbbbbbbbbbbbb stream\n"),
              HasSubstr("tokens.txt:1: name \"b/c\""));
  // A token never appears in an error, even when the line is wrong or
  // the token is in another column.
  EXPECT_THAT(ErrorOf("b bbbbbbbbbbbbbbbbbbbb nope\n"),
              ::testing::Not(HasSubstr("bbbbbbbbbbbbbbbbbbbb")));
  const std::string swapped = ErrorOf(
      "b stream cccccccccccccccccccccccc\n"
      "dddddddddddddddddddddddd eeeeeeeeeeeeeeeeeeeeeeee read\n");
  EXPECT_THAT(ErrorOf("b bbbbbbbbbbbbbbbbbbbb cccccccccccccccccccccccc\n"),
              HasSubstr("tokens.txt:1: unknown scope of 24 characters (not "
                        "shown: it could be a token)"));
  EXPECT_THAT(ErrorOf("dddddddddddddddddddd/ eeeeeeeeeeeeeeeeeeeeeeee read\n"),
              HasSubstr("tokens.txt:1: name of 21 characters (not shown"));
  EXPECT_THAT(ErrorOf("b bbbbbbbbbbbbbbbbbbbb read cccccccccccccccccccccccc\n"),
              HasSubstr("tokens.txt:1: field of 24 characters (not shown"));
  EXPECT_THAT(swapped, ::testing::Not(HasSubstr("cccccccccccc")));
}

TEST(TokenStoreTest, WithoutAFileEveryCallerIsAnonymous) {
  absl::StatusOr<std::unique_ptr<TokenStore>> store =
      TokenStore::Open(TokenStoreOptions{});
  ASSERT_TRUE(store.ok());
  EXPECT_FALSE((*store)->enabled());
  absl::StatusOr<Principal> principal =
      (*store)->Authorize(std::nullopt, Scope::kMetrics);
  ASSERT_TRUE(principal.ok());
  EXPECT_EQ(principal->name, "anonymous");
  EXPECT_EQ(principal->scopes, service::security::kAllScopes);
}

TEST(TokenStoreTest, RefusesMissingUnknownAndUnscopedTokens) {
  const fs::path dir = FreshDir();
  fs::create_directories(dir);
  WriteText(dir / "tokens", kTokens);
  TokenStoreOptions options;
  options.path = dir / "tokens";
  options.reload_every_s = 0;
  absl::StatusOr<std::unique_ptr<TokenStore>> opened =
      TokenStore::Open(options);
  ASSERT_TRUE(opened.ok()) << opened.status();
  const TokenStore& store = **opened;

  absl::StatusOr<Principal> none = store.Authorize(std::nullopt, Scope::kRead);
  EXPECT_TRUE(absl::IsUnauthenticated(none.status()));
  EXPECT_EQ(none.status().message(), "missing bearer token");
  for (const char* header : {"", "Bearer", "Bearer   ",
                             "Basic ZGFzaDpzZWNyZXQ=", "dash-secret-0123456789",
                             "Bearerdash-secret-0123456789"}) {
    absl::StatusOr<Principal> bad = store.Authorize(header, Scope::kRead);
    EXPECT_EQ(bad.status().message(), "missing bearer token") << header;
  }
  absl::StatusOr<Principal> unknown =
      store.Authorize("Bearer not-a-token-of-the-file", Scope::kRead);
  EXPECT_TRUE(absl::IsUnauthenticated(unknown.status()));
  EXPECT_EQ(unknown.status().message(), "unknown token");

  absl::StatusOr<Principal> unscoped =
      store.Authorize("Bearer dash-secret-0123456789", Scope::kStream);
  EXPECT_TRUE(absl::IsPermissionDenied(unscoped.status()));
  EXPECT_EQ(unscoped.status().message(), "token 'dash' lacks scope 'stream'");

  // The scheme is case-insensitive (RFC 6750), spaces around are fine.
  absl::StatusOr<Principal> dash =
      store.Authorize("  bearer  dash-secret-0123456789 ", Scope::kMetrics);
  ASSERT_TRUE(dash.ok()) << dash.status();
  EXPECT_EQ(dash->name, "dash");
}

TEST(TokenStoreTest, ReloadsAChangedFileAndKeepsTheOldTokensOnABadOne) {
  const fs::path dir = FreshDir();
  fs::create_directories(dir);
  WriteText(dir / "tokens", "old old-secret-0123456789 stream\n");
  int ok = 0, failed = 0;
  std::vector<std::string> logged;
  TokenStoreOptions options;
  options.path = dir / "tokens";
  options.reload_every_s = 0;  // reloaded by hand below
  options.on_reload = [&](bool success) { ++(success ? ok : failed); };
  options.log = [&](const std::string& line) { logged.push_back(line); };
  absl::StatusOr<std::unique_ptr<TokenStore>> opened =
      TokenStore::Open(options);
  ASSERT_TRUE(opened.ok()) << opened.status();
  TokenStore& store = **opened;

  EXPECT_TRUE(store.ReloadIfChanged().ok());  // unchanged: nothing
  EXPECT_EQ(ok + failed, 0);

  // Written aside and renamed into place, as a deployment would.
  WriteText(dir / "tokens.new", "new new-secret-0123456789 stream\n");
  fs::rename(dir / "tokens.new", dir / "tokens");
  EXPECT_TRUE(store.ReloadIfChanged().ok());
  EXPECT_EQ(ok, 1);
  EXPECT_TRUE(
      store.Authorize("Bearer new-secret-0123456789", Scope::kStream).ok());
  EXPECT_EQ(store.Authorize("Bearer old-secret-0123456789", Scope::kStream)
                .status()
                .message(),
            "unknown token");

  // A broken rewrite: refused, logged with its line, the tokens stay.
  WriteText(dir / "tokens", "new new-secret-0123456789 stream\nbroken line\n");
  absl::Status bad = store.ReloadIfChanged();
  EXPECT_THAT(bad.message(), HasSubstr(":2: want <name> <token> <scopes>"));
  EXPECT_EQ(failed, 1);
  ASSERT_FALSE(logged.empty());
  EXPECT_THAT(logged.back(), HasSubstr("keeping the 1 tokens served"));
  EXPECT_THAT(logged.back(), ::testing::Not(HasSubstr("new-secret")));
  EXPECT_TRUE(
      store.Authorize("Bearer new-secret-0123456789", Scope::kStream).ok());
  // A removed file is a bad file too.
  fs::remove(dir / "tokens");
  EXPECT_FALSE(store.ReloadIfChanged().ok());
  EXPECT_EQ(failed, 2);
  EXPECT_TRUE(
      store.Authorize("Bearer new-secret-0123456789", Scope::kStream).ok());
}

TEST(TokenStoreTest, OpenRefusesABadFileNamingIt) {
  const fs::path dir = FreshDir();
  fs::create_directories(dir);
  WriteText(dir / "tokens", "a aaaaaaaaaaaaaaaaaaaa stream\nb x\n");
  TokenStoreOptions options;
  options.path = dir / "tokens";
  absl::StatusOr<std::unique_ptr<TokenStore>> store = TokenStore::Open(options);
  ASSERT_FALSE(store.ok());
  EXPECT_THAT(store.status().message(),
              HasSubstr((dir / "tokens").string() + ":2:"));
  options.path = dir / "missing";
  store = TokenStore::Open(options);
  ASSERT_FALSE(store.ok());
  EXPECT_THAT(store.status().message(), HasSubstr("missing: cannot read"));
}

TEST(GateTest, CountsRefusalsAndReloads) {
  const fs::path dir = FreshDir();
  fs::create_directories(dir);
  WriteText(dir / "tokens", kTokens);
  prometheus::Registry registry;
  service::security::Gate gate(registry);
  TokenStoreOptions options;
  options.path = dir / "tokens";
  options.reload_every_s = 0;
  options.log = [](const std::string&) {};
  ASSERT_TRUE(gate.Open(options).ok());
  using service::security::Transport;
  EXPECT_FALSE(gate.Check(Transport::kHttp, std::nullopt, Scope::kRead).ok());
  EXPECT_FALSE(gate.Check(Transport::kGrpc, "Bearer dash-secret-0123456789",
                          Scope::kStream)
                   .ok());
  EXPECT_TRUE(gate.Check(Transport::kGrpc, "Bearer dash-secret-0123456789",
                         Scope::kRead)
                  .ok());
  WriteText(dir / "tokens", "bad\n");
  EXPECT_FALSE(gate.store().ReloadIfChanged().ok());
  const std::string text =
      prometheus::TextSerializer().Serialize(registry.Collect());
  EXPECT_THAT(text, HasSubstr("wentwrong_auth_refusals_total{code="
                              "\"UNAUTHENTICATED\",transport=\"http\"} 1"));
  EXPECT_THAT(text, HasSubstr("wentwrong_auth_refusals_total{code="
                              "\"PERMISSION_DENIED\",transport=\"grpc\"} 1"));
  EXPECT_THAT(text,
              HasSubstr("wentwrong_tokens_reloads_total{outcome=\"error\"} 1"));
  EXPECT_THAT(text,
              HasSubstr("wentwrong_tokens_reloads_total{outcome=\"ok\"} 0"));
}

TEST(TlsFilesTest, ReadsAMatchingPairAndNamesEachBadFile) {
  const fs::path dir = FreshDir();
  fs::create_directories(dir);
  const TestPki pki = WriteTestPki(dir);
  absl::StatusOr<service::security::TlsFiles> files =
      ReadTlsFiles(pki.server_cert, pki.server_key, pki.ca);
  ASSERT_TRUE(files.ok()) << files.status();
  EXPECT_THAT(files->cert_chain_pem, HasSubstr("BEGIN CERTIFICATE"));
  EXPECT_THAT(files->client_ca_pem, HasSubstr("BEGIN CERTIFICATE"));

  const auto error = [](const absl::StatusOr<service::security::TlsFiles>& r) {
    EXPECT_FALSE(r.ok());
    return r.ok() ? "" : std::string(r.status().message());
  };
  EXPECT_THAT(error(ReadTlsFiles(pki.dir / "nope.pem", pki.server_key, "")),
              HasSubstr("--tls-cert " + (pki.dir / "nope.pem").string() +
                        ": cannot be read"));
  EXPECT_THAT(error(ReadTlsFiles(pki.server_key, pki.server_key, "")),
              HasSubstr("--tls-cert " + pki.server_key.string() +
                        ": no PEM certificate in it"));
  EXPECT_THAT(error(ReadTlsFiles(pki.server_cert, pki.server_cert, "")),
              HasSubstr("--tls-key " + pki.server_cert.string() +
                        ": no unencrypted PEM private key"));
  EXPECT_THAT(error(ReadTlsFiles(pki.server_cert, pki.client_key, "")),
              HasSubstr("--tls-key " + pki.client_key.string() +
                        ": is not the key of the certificate"));
  EXPECT_THAT(
      error(ReadTlsFiles(pki.server_cert, pki.server_key, pki.server_key)),
      HasSubstr("--tls-client-ca " + pki.server_key.string() +
                ": no PEM certificate in it"));
}

}  // namespace
}  // namespace wentwrong::testing
