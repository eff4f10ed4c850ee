#include "engine/model/clock.h"

#include <cstdio>
#include <ctime>

namespace wentwrong::model {
namespace {

struct Parts {
  std::tm tm{};
  int millis = 0;
};

Parts Split(std::chrono::system_clock::time_point t) {
  const auto ms = std::chrono::duration_cast<std::chrono::milliseconds>(
                      t.time_since_epoch())
                      .count();
  Parts p;
  std::time_t seconds = static_cast<std::time_t>(ms / 1000);
  p.millis = static_cast<int>(ms % 1000);
  if (p.millis < 0) {
    p.millis += 1000;
    --seconds;
  }
  gmtime_r(&seconds, &p.tm);
  return p;
}

}  // namespace

std::string FormatRfc3339(std::chrono::system_clock::time_point t) {
  const Parts p = Split(t);
  char buf[96];
  std::snprintf(buf, sizeof(buf), "%04d-%02d-%02dT%02d:%02d:%02d.%03dZ",
                p.tm.tm_year + 1900, p.tm.tm_mon + 1, p.tm.tm_mday,
                p.tm.tm_hour, p.tm.tm_min, p.tm.tm_sec, p.millis);
  return buf;
}

std::string FormatVersionName(std::chrono::system_clock::time_point t) {
  const Parts p = Split(t);
  char buf[96];
  std::snprintf(buf, sizeof(buf), "%04d%02d%02dT%02d%02d%02d.%03dZ",
                p.tm.tm_year + 1900, p.tm.tm_mon + 1, p.tm.tm_mday,
                p.tm.tm_hour, p.tm.tm_min, p.tm.tm_sec, p.millis);
  return buf;
}

}  // namespace wentwrong::model
