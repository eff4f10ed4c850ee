// UTC time stamps for model versions and provenance.
#pragma once

#include <chrono>
#include <string>

namespace wentwrong::model {

// "2026-12-14T21:52:11.123Z" (RFC 3339, UTC, milliseconds).
std::string FormatRfc3339(std::chrono::system_clock::time_point t);

// "20261214T215211.123Z": fixed width, so that later times sort later as
// strings. The model set's version names.
std::string FormatVersionName(std::chrono::system_clock::time_point t);

}  // namespace wentwrong::model
