// Whether this program is built with ThreadSanitizer, for the few tests
// that run less work there (each says why). TSan makes the engines' steps
// tens of times slower; what it checks needs threads, not volume.
#pragma once

namespace wentwrong::testing {

#if defined(__SANITIZE_THREAD__)
inline constexpr bool kThreadSanitizer = true;
#elif defined(__has_feature)
#if __has_feature(thread_sanitizer)
inline constexpr bool kThreadSanitizer = true;
#else
inline constexpr bool kThreadSanitizer = false;
#endif
#else
inline constexpr bool kThreadSanitizer = false;
#endif

}  // namespace wentwrong::testing
