#include "engine/data/fast_json.h"

#include <cfloat>
#include <cmath>
#include <cstdint>
#include <limits>
#include <string>
#include <vector>

#include "absl/strings/numbers.h"
#include "google/protobuf/descriptor.h"

namespace wentwrong::data_internal {
namespace {

using google::protobuf::Descriptor;
using google::protobuf::FieldDescriptor;
using google::protobuf::Message;
using google::protobuf::Reflection;

constexpr int kMaxDepth = 32;

class Parser {
 public:
  explicit Parser(absl::string_view text)
      : p_(text.data()), end_(text.data() + text.size()) {}

  bool ParseTop(Message* message) {
    if (!ParseMessage(message, 0)) return false;
    SkipSpace();
    return p_ == end_;
  }

 private:
  void SkipSpace() {
    while (p_ < end_ &&
           (*p_ == ' ' || *p_ == '\t' || *p_ == '\n' || *p_ == '\r')) {
      ++p_;
    }
  }
  bool Consume(char c) {
    SkipSpace();
    if (p_ < end_ && *p_ == c) {
      ++p_;
      return true;
    }
    return false;
  }
  bool Peek(char c) {
    SkipSpace();
    return p_ < end_ && *p_ == c;
  }

  bool ParseMessage(Message* message, int depth);
  bool ParseField(Message* message, const FieldDescriptor* field, int depth);
  bool ParseMap(Message* message, const FieldDescriptor* field, int depth);
  // Parses one value of `field` into message (added when repeated).
  bool ParseSingular(Message* message, const FieldDescriptor* field, int depth);
  bool ParseBool(Message* message, const FieldDescriptor* field);
  // Numbers: doubles, floats and integers in range; anything else (quoted,
  // "NaN", fractions for integers) is protobuf's to judge.
  bool ParseNumeric(Message* message, const FieldDescriptor* field);
  bool ParseString(std::string* out);
  bool ParseEscape(std::string* out);
  bool ParseHex4(uint32_t* code);
  // A JSON number token; *integral when it has no fraction or exponent.
  bool ParseNumber(absl::string_view* token, bool* integral);

  const char* p_;
  const char* const end_;
  std::string key_;
};

const FieldDescriptor* FindField(const Descriptor* type,
                                 const std::string& key) {
  const FieldDescriptor* field = type->FindFieldByName(key);
  if (field != nullptr) return field;
  field = type->FindFieldByCamelcaseName(key);
  if (field != nullptr && field->json_name() == key) return field;
  return nullptr;
}

bool Parser::ParseMessage(Message* message, int depth) {
  if (depth > kMaxDepth || !Consume('{')) return false;
  const Descriptor* type = message->GetDescriptor();
  if (type->field_count() > 64) return false;
  uint64_t seen = 0;
  if (Consume('}')) return true;
  do {
    SkipSpace();
    if (!ParseString(&key_) || !Consume(':')) return false;
    const FieldDescriptor* field = FindField(type, key_);
    if (field == nullptr) return false;  // unknown: protobuf words the error
    const uint64_t bit = uint64_t{1} << field->index();
    if ((seen & bit) != 0) return false;
    seen |= bit;
    if (field->containing_oneof() != nullptr &&
        message->GetReflection()->HasOneof(*message,
                                           field->containing_oneof())) {
      return false;
    }
    if (!ParseField(message, field, depth)) return false;
  } while (Consume(','));
  return Consume('}');
}

bool Parser::ParseField(Message* message, const FieldDescriptor* field,
                        int depth) {
  SkipSpace();
  if (p_ < end_ && *p_ == 'n') return false;  // null
  if (field->is_map()) return ParseMap(message, field, depth);
  if (!field->is_repeated()) return ParseSingular(message, field, depth);
  if (!Consume('[')) return false;
  if (Consume(']')) return true;
  do {
    if (!ParseSingular(message, field, depth)) return false;
  } while (Consume(','));
  return Consume(']');
}

bool Parser::ParseMap(Message* message, const FieldDescriptor* field,
                      int depth) {
  const Descriptor* entry_type = field->message_type();
  const FieldDescriptor* key_field = entry_type->map_key();
  const FieldDescriptor* value_field = entry_type->map_value();
  if (key_field->cpp_type() != FieldDescriptor::CPPTYPE_STRING ||
      !Consume('{')) {
    return false;
  }
  if (Consume('}')) return true;
  std::vector<std::string> keys;
  do {
    SkipSpace();
    std::string key;
    if (!ParseString(&key) || !Consume(':')) return false;
    for (const std::string& k : keys) {
      if (k == key) return false;
    }
    SkipSpace();
    if (p_ < end_ && *p_ == 'n') return false;
    Message* entry = message->GetReflection()->AddMessage(message, field);
    entry->GetReflection()->SetString(entry, key_field, key);
    if (!ParseSingular(entry, value_field, depth + 1)) return false;
    keys.push_back(std::move(key));
  } while (Consume(','));
  return Consume('}');
}

bool Parser::ParseSingular(Message* message, const FieldDescriptor* field,
                           int depth) {
  const Reflection* r = message->GetReflection();
  const bool add = field->is_repeated();
  SkipSpace();
  switch (field->cpp_type()) {
    case FieldDescriptor::CPPTYPE_MESSAGE: {
      const std::string& file = field->message_type()->file()->name();
      if (file.rfind("google/protobuf/", 0) == 0) return false;  // WKTs
      Message* sub = add ? r->AddMessage(message, field)
                         : r->MutableMessage(message, field);
      return ParseMessage(sub, depth + 1);
    }
    case FieldDescriptor::CPPTYPE_STRING: {
      if (field->type() == FieldDescriptor::TYPE_BYTES) return false;
      std::string value;
      if (!ParseString(&value)) return false;
      add ? r->AddString(message, field, std::move(value))
          : r->SetString(message, field, std::move(value));
      return true;
    }
    case FieldDescriptor::CPPTYPE_ENUM: {
      std::string name;
      if (!ParseString(&name)) return false;
      const auto* value = field->enum_type()->FindValueByName(name);
      if (value == nullptr) return false;
      add ? r->AddEnumValue(message, field, value->number())
          : r->SetEnumValue(message, field, value->number());
      return true;
    }
    case FieldDescriptor::CPPTYPE_BOOL:
      return ParseBool(message, field);
    default:
      return ParseNumeric(message, field);
  }
}

bool Parser::ParseBool(Message* message, const FieldDescriptor* field) {
  bool value;
  if (end_ - p_ >= 4 && absl::string_view(p_, 4) == "true") {
    value = true;
    p_ += 4;
  } else if (end_ - p_ >= 5 && absl::string_view(p_, 5) == "false") {
    value = false;
    p_ += 5;
  } else {
    return false;
  }
  const Reflection* r = message->GetReflection();
  field->is_repeated() ? r->AddBool(message, field, value)
                       : r->SetBool(message, field, value);
  return true;
}

bool Parser::ParseNumeric(Message* message, const FieldDescriptor* field) {
  absl::string_view token;
  bool integral = false;
  if (!ParseNumber(&token, &integral)) return false;
  const Reflection* r = message->GetReflection();
  const bool add = field->is_repeated();
  double d;
  int64_t i;
  uint64_t u;
  switch (field->cpp_type()) {
    case FieldDescriptor::CPPTYPE_DOUBLE:
      if (!absl::SimpleAtod(token, &d) || !std::isfinite(d)) return false;
      // As in protobuf's parser, the integer -0 reads as 0 but -0.0, -0e0
      // and the like keep their sign.
      if (integral) d += 0.0;
      add ? r->AddDouble(message, field, d) : r->SetDouble(message, field, d);
      return true;
    case FieldDescriptor::CPPTYPE_FLOAT:
      if (!absl::SimpleAtod(token, &d) || !(std::fabs(d) <= FLT_MAX)) {
        return false;
      }
      if (integral) d += 0.0;
      add ? r->AddFloat(message, field, static_cast<float>(d))
          : r->SetFloat(message, field, static_cast<float>(d));
      return true;
    case FieldDescriptor::CPPTYPE_INT64:
      if (!integral || !absl::SimpleAtoi(token, &i)) return false;
      add ? r->AddInt64(message, field, i) : r->SetInt64(message, field, i);
      return true;
    case FieldDescriptor::CPPTYPE_INT32:
      if (!integral || !absl::SimpleAtoi(token, &i) ||
          i < std::numeric_limits<int32_t>::min() ||
          i > std::numeric_limits<int32_t>::max()) {
        return false;
      }
      add ? r->AddInt32(message, field, static_cast<int32_t>(i))
          : r->SetInt32(message, field, static_cast<int32_t>(i));
      return true;
    case FieldDescriptor::CPPTYPE_UINT64:
      if (!integral || token[0] == '-' || !absl::SimpleAtoi(token, &u)) {
        return false;
      }
      add ? r->AddUInt64(message, field, u) : r->SetUInt64(message, field, u);
      return true;
    case FieldDescriptor::CPPTYPE_UINT32:
      if (!integral || token[0] == '-' || !absl::SimpleAtoi(token, &u) ||
          u > std::numeric_limits<uint32_t>::max()) {
        return false;
      }
      add ? r->AddUInt32(message, field, static_cast<uint32_t>(u))
          : r->SetUInt32(message, field, static_cast<uint32_t>(u));
      return true;
    default:
      return false;
  }
}

bool Parser::ParseNumber(absl::string_view* token, bool* integral) {
  const char* start = p_;
  auto digits = [&] {
    const char* from = p_;
    while (p_ < end_ && *p_ >= '0' && *p_ <= '9') ++p_;
    return p_ - from;
  };
  if (p_ < end_ && *p_ == '-') ++p_;
  if (p_ < end_ && *p_ == '0') {
    ++p_;
  } else if (digits() == 0) {
    return false;
  }
  *integral = true;
  if (p_ < end_ && *p_ == '.') {
    ++p_;
    *integral = false;
    if (digits() == 0) return false;
  }
  if (p_ < end_ && (*p_ == 'e' || *p_ == 'E')) {
    ++p_;
    *integral = false;
    if (p_ < end_ && (*p_ == '+' || *p_ == '-')) ++p_;
    if (digits() == 0) return false;
  }
  *token = absl::string_view(start, p_ - start);
  return true;
}

bool Parser::ParseString(std::string* out) {
  out->clear();
  if (p_ >= end_ || *p_ != '"') return false;
  ++p_;
  while (p_ < end_) {
    const char* run = p_;
    // Control characters are errors, other bytes than ASCII need a UTF-8
    // check: both are left to protobuf's parser.
    while (p_ < end_ && *p_ != '"' && *p_ != '\\' &&
           static_cast<unsigned char>(*p_) >= 0x20 &&
           static_cast<unsigned char>(*p_) < 0x80) {
      ++p_;
    }
    out->append(run, p_ - run);
    if (p_ >= end_ || (*p_ != '"' && *p_ != '\\')) return false;
    if (*p_ == '"') {
      ++p_;
      return true;
    }
    ++p_;  // the backslash
    if (!ParseEscape(out)) return false;
  }
  return false;
}

bool Parser::ParseHex4(uint32_t* code) {
  if (end_ - p_ < 4) return false;
  *code = 0;
  for (int i = 0; i < 4; ++i, ++p_) {
    const char c = *p_;
    const int v = c >= '0' && c <= '9'   ? c - '0'
                  : c >= 'a' && c <= 'f' ? c - 'a' + 10
                  : c >= 'A' && c <= 'F' ? c - 'A' + 10
                                         : -1;
    if (v < 0) return false;
    *code = *code * 16 + static_cast<uint32_t>(v);
  }
  return true;
}

bool Parser::ParseEscape(std::string* out) {
  if (p_ >= end_) return false;
  const char c = *p_++;
  // The escapes \" \\ \/ \b \f \n \r \t, then \uXXXX.
  constexpr absl::string_view kFrom = "\"\\/bfnrt";
  constexpr absl::string_view kTo = "\"\\/\b\f\n\r\t";
  const size_t simple = kFrom.find(c);
  if (simple != absl::string_view::npos) {
    out->push_back(kTo[simple]);
    return true;
  }
  if (c != 'u') return false;
  uint32_t code;
  if (!ParseHex4(&code)) return false;
  // Surrogates and NUL: leave them to protobuf's parser.
  if (code == 0 || (code >= 0xD800 && code <= 0xDFFF)) return false;
  if (code < 0x80) {
    out->push_back(static_cast<char>(code));
  } else if (code < 0x800) {
    out->push_back(static_cast<char>(0xC0 | (code >> 6)));
    out->push_back(static_cast<char>(0x80 | (code & 0x3F)));
  } else {
    out->push_back(static_cast<char>(0xE0 | (code >> 12)));
    out->push_back(static_cast<char>(0x80 | ((code >> 6) & 0x3F)));
    out->push_back(static_cast<char>(0x80 | (code & 0x3F)));
  }
  return true;
}

}  // namespace

bool FastParseJson(absl::string_view text, Message* message) {
  return Parser(text).ParseTop(message);
}

}  // namespace wentwrong::data_internal
