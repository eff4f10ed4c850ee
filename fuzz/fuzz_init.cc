// Shared by every fuzz target: protobuf's parse errors (invalid UTF-8 in a
// string field and the like) are logged to stderr by protobuf itself; the
// targets check the returned status instead, so the log is silenced.
#include "google/protobuf/stubs/logging.h"

extern "C" int LLVMFuzzerInitialize(int* argc, char*** argv) {
  (void)argc, (void)argv;
  google::protobuf::SetLogHandler(nullptr);
  return 0;
}
