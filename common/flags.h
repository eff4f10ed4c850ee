// A small flag parser for wentwrongd and the `wentwrong` subcommands:
// --name value or --name=value, typed, with defaults and a usage text.
// Below every other library (it needs only Abseil), so that the server
// and the clients share it without one depending on the other.
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "absl/status/status.h"

namespace wentwrong {

class FlagSet {
 public:
  // `usage` is the synopsis line, e.g. "wentwrong simulate --out DIR".
  explicit FlagSet(std::string usage) : usage_(std::move(usage)) {}

  // Each Add* registers --name with a default and a help line; the pointer
  // must outlive Parse and holds the default until a flag overrides it.
  void AddString(const std::string& name, std::string* value,
                 const std::string& help);
  void AddInt(const std::string& name, int64_t* value, const std::string& help);
  void AddDouble(const std::string& name, double* value,
                 const std::string& help);
  // --name, --name=true|false, --noname.
  void AddBool(const std::string& name, bool* value, const std::string& help);
  // A flag that may repeat: --param a=1 --param b=2 (key=value pairs).
  void AddKeyValues(const std::string& name,
                    std::map<std::string, std::string>* values,
                    const std::string& help);
  // Marks --name as required: Parse fails naming it when it is absent.
  void Require(const std::string& name);

  // Parses args (without the program and subcommand names). InvalidArgument
  // naming the flag for an unknown flag, a missing value, a value of the
  // wrong type or a missing required flag. A positional argument is an
  // error. --help sets help_requested() and returns OK.
  [[nodiscard]] absl::Status Parse(const std::vector<std::string>& args);
  bool help_requested() const { return help_requested_; }
  bool was_set(const std::string& name) const;

  // The synopsis and one line per flag with its default.
  std::string Usage() const;

 private:
  enum class Type { kString, kInt, kDouble, kBool, kKeyValues };
  struct Flag {
    Type type;
    void* value;
    std::string help;
    std::string default_text;
    bool required = false;
    bool set = false;
  };
  [[nodiscard]] absl::Status SetValue(const std::string& name, Flag& flag,
                                      const std::string& text);

  std::string usage_;
  std::map<std::string, Flag> flags_;
  std::vector<std::string> order_;
  bool help_requested_ = false;
};

}  // namespace wentwrong
