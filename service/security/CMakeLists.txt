# Who may call the server: bearer tokens (the tokens file and its reloads),
# the checks of a call's credential, and the server's TLS files. No gRPC.
find_package(OpenSSL REQUIRED)
add_library(wentwrong_security
  gate.cc
  tls_files.cc
  token_store.cc)
target_link_libraries(wentwrong_security
  PUBLIC absl::status absl::statusor prometheus-cpp::core
  PRIVATE OpenSSL::Crypto absl::strings absl::str_format Threads::Threads)
