// Checks of an HTTP request made from its line and headers alone, before
// any of its body is read: whether it may carry a body, how the body is
// framed and how large it says it is, and its media type.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>

namespace httplib {
struct Request;
}  // namespace httplib

namespace wentwrong::service {

// An answer that refuses the request: the HTTP status, the error's code
// name ("INVALID_ARGUMENT") and a message naming what was wrong.
struct HttpRefusal {
  int status = 400;
  std::string code;
  std::string message;
};

// Whether `path` (decoded: %00 is a NUL) holds a control character
// (0x00-0x1f or 0x7f).
bool HasControlCharacter(std::string_view path);

// Whether the request has a body: a Content-Length other than 0 or a
// Transfer-Encoding.
bool HasBody(const httplib::Request& req);

// Whether httplib reads a body for `method` (POST, PUT, PATCH, DELETE,
// PRI), framed or not.
bool ReadsBody(std::string_view method);

// The framing of a body that is to be read: Transfer-Encoding: chunked
// (and no Content-Length), or one Content-Length of at most
// `max_body_bytes`. Refusals: 411 without either, 413 over the limit
// (naming --max-message-bytes), 501 for another transfer coding, 400 for
// both headers, several lengths or one that is not a number.
std::optional<HttpRefusal> CheckBodyFraming(const httplib::Request& req,
                                            uint32_t max_body_bytes);

// A JSON body: Content-Type application/json (any case, with parameters;
// a charset must be UTF-8) and no Content-Encoding but identity, gzip,
// deflate or br. Refusals are 415 naming the type or coding sent.
std::optional<HttpRefusal> CheckJsonContentType(const httplib::Request& req);

}  // namespace wentwrong::service
