// Quoting what a client sent in an error message or a log line. A client's
// string may be as long as its message allows (megabytes); an error or a log
// line that names it quotes a bounded prefix, so that no answer and no log
// grows with what the client sent. Header-only; thread-safe.
#pragma once

#include <cstddef>
#include <string>
#include "absl/strings/string_view.h"

#include "absl/strings/str_cat.h"

namespace wentwrong {

// Most bytes of a client's string an error or a log line quotes.
inline constexpr size_t kMaxQuotedBytes = 48;

// `s` in double quotes when it has at most kMaxQuotedBytes bytes; else its
// first bytes (cut at a UTF-8 character boundary, so that the message stays
// valid UTF-8 for protobuf) and the length: "abc…" (1048576 bytes).
// At most kMaxQuotedBytes + 32 bytes whatever `s` is.
inline std::string QuoteClient(absl::string_view s) {
  if (s.size() <= kMaxQuotedBytes) return absl::StrCat("\"", s, "\"");
  size_t cut = kMaxQuotedBytes;
  // Back off continuation bytes (10xxxxxx) to the start of a character.
  while (cut > 0 && (static_cast<unsigned char>(s[cut]) & 0xC0) == 0x80) --cut;
  return absl::StrCat("\"", s.substr(0, cut), "\xE2\x80\xA6\" (", s.size(),
                      " bytes)");
}

}  // namespace wentwrong
