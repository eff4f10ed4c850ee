#include "common/flags.h"

#include <cerrno>
#include <cmath>
#include <cstdlib>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"

namespace wentwrong {
namespace {

absl::Status BadValue(const std::string& name, const std::string& text,
                      const char* want) {
  return absl::InvalidArgumentError(
      absl::StrCat("--", name, ": \"", text, "\" is not ", want));
}

}  // namespace

void FlagSet::AddString(const std::string& name, std::string* value,
                        const std::string& help) {
  flags_[name] = {Type::kString, value, help, "\"" + *value + "\""};
  order_.push_back(name);
}

void FlagSet::AddInt(const std::string& name, int64_t* value,
                     const std::string& help) {
  flags_[name] = {Type::kInt, value, help, absl::StrCat(*value)};
  order_.push_back(name);
}

void FlagSet::AddDouble(const std::string& name, double* value,
                        const std::string& help) {
  flags_[name] = {Type::kDouble, value, help, absl::StrCat(*value)};
  order_.push_back(name);
}

void FlagSet::AddBool(const std::string& name, bool* value,
                      const std::string& help) {
  flags_[name] = {Type::kBool, value, help, *value ? "true" : "false"};
  order_.push_back(name);
}

void FlagSet::AddKeyValues(const std::string& name,
                           std::map<std::string, std::string>* values,
                           const std::string& help) {
  flags_[name] = {Type::kKeyValues, values, help, "none"};
  order_.push_back(name);
}

void FlagSet::Require(const std::string& name) {
  auto it = flags_.find(name);
  if (it != flags_.end()) it->second.required = true;
}

bool FlagSet::was_set(const std::string& name) const {
  auto it = flags_.find(name);
  return it != flags_.end() && it->second.set;
}

absl::Status FlagSet::SetValue(const std::string& name, Flag& flag,
                               const std::string& text) {
  switch (flag.type) {
    case Type::kString:
      *static_cast<std::string*>(flag.value) = text;
      break;
    case Type::kInt:
      if (!absl::SimpleAtoi(text, static_cast<int64_t*>(flag.value))) {
        return BadValue(name, text, "an integer");
      }
      break;
    case Type::kDouble: {
      double v;
      if (!absl::SimpleAtod(text, &v) || !std::isfinite(v)) {
        return BadValue(name, text, "a finite number");
      }
      *static_cast<double*>(flag.value) = v;
      break;
    }
    case Type::kBool:
      if (text == "true" || text == "1") {
        *static_cast<bool*>(flag.value) = true;
      } else if (text == "false" || text == "0") {
        *static_cast<bool*>(flag.value) = false;
      } else {
        return BadValue(name, text, "true or false");
      }
      break;
    case Type::kKeyValues: {
      const size_t eq = text.find('=');
      if (eq == std::string::npos || eq == 0) {
        return BadValue(name, text, "of the form key=value");
      }
      (*static_cast<std::map<std::string, std::string>*>(
          flag.value))[text.substr(0, eq)] = text.substr(eq + 1);
      break;
    }
  }
  flag.set = true;
  return absl::OkStatus();
}

absl::Status FlagSet::Parse(const std::vector<std::string>& args) {
  for (size_t i = 0; i < args.size(); ++i) {
    const std::string& arg = args[i];
    if (arg == "--help" || arg == "-h") {
      help_requested_ = true;
      return absl::OkStatus();
    }
    if (arg.size() < 3 || arg.compare(0, 2, "--") != 0) {
      return absl::InvalidArgumentError(absl::StrCat(
          "unexpected argument \"", arg, "\" (flags start with --)"));
    }
    std::string name = arg.substr(2);
    std::string value;
    bool has_value = false;
    if (const size_t eq = name.find('='); eq != std::string::npos) {
      value = name.substr(eq + 1);
      name = name.substr(0, eq);
      has_value = true;
    }
    auto it = flags_.find(name);
    if (it == flags_.end() && !has_value && name.compare(0, 2, "no") == 0) {
      auto negated = flags_.find(name.substr(2));
      if (negated != flags_.end() && negated->second.type == Type::kBool) {
        *static_cast<bool*>(negated->second.value) = false;
        negated->second.set = true;
        continue;
      }
    }
    if (it == flags_.end()) {
      return absl::InvalidArgumentError(
          absl::StrCat("unknown flag --", name, " (see --help)"));
    }
    if (!has_value && it->second.type == Type::kBool) {
      value = "true";
      has_value = true;
    }
    if (!has_value) {
      if (i + 1 >= args.size()) {
        return absl::InvalidArgumentError(
            absl::StrCat("--", name, " needs a value"));
      }
      value = args[++i];
    }
    const absl::Status s = SetValue(name, it->second, value);
    if (!s.ok()) return s;
  }
  for (const std::string& name : order_) {
    const Flag& flag = flags_.at(name);
    if (flag.required && !flag.set) {
      return absl::InvalidArgumentError(
          absl::StrCat("missing required flag --", name));
    }
  }
  return absl::OkStatus();
}

std::string FlagSet::Usage() const {
  std::string out = absl::StrCat("usage: ", usage_, "\n\nflags:\n");
  for (const std::string& name : order_) {
    const Flag& flag = flags_.at(name);
    absl::StrAppendFormat(
        &out, "  --%-22s %s (%s)\n", name, flag.help,
        flag.required ? "required" : "default " + flag.default_text);
  }
  return out;
}

}  // namespace wentwrong
