#include "engine/model/model_set.h"

#include <algorithm>
#include <chrono>
#include <system_error>
#include <thread>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "engine/core/status_macros.h"
#include "engine/model/clock.h"
#include "google/protobuf/io/coded_stream.h"
#include "google/protobuf/io/zero_copy_stream_impl_lite.h"
#include "nlohmann/json.hpp"

namespace wentwrong::model {
namespace {

namespace fs = std::filesystem;
using Json = nlohmann::ordered_json;

// How many milliseconds Begin waits at most for a fresh version name.
constexpr int kVersionAttempts = 2000;

std::string SchemaBytes(const v1::FeatureSchema& schema) {
  std::string out;
  google::protobuf::io::StringOutputStream stream(&out);
  google::protobuf::io::CodedOutputStream coded(&stream);
  coded.SetSerializationDeterministic(true);
  schema.SerializeToCodedStream(&coded);
  coded.Trim();
  return out;
}

std::vector<std::string> ClassesOf(const v1::ModelBundle& bundle) {
  return {bundle.classes().begin(), bundle.classes().end()};
}

absl::Status CheckName(const std::string& name) {
  if (name.empty() || name == "." || name == ".." ||
      name.find('/') != std::string::npos || name[0] == '.') {
    return absl::InvalidArgumentError(absl::StrCat(
        "model set name \"", name, "\" is empty or not a plain folder name"));
  }
  return absl::OkStatus();
}

// One bundle entry of MANIFEST, checked.
struct ManifestEntry {
  std::string engine;
  std::string file;
  uint64_t bytes = 0;
  uint32_t crc32c = 0;
};

absl::StatusOr<ManifestEntry> ParseEntry(const Json& b, size_t i,
                                         const std::string& where) {
  if (!b.is_object() || !b.contains("engine") || !b["engine"].is_string() ||
      !b.contains("file") || !b["file"].is_string() || !b.contains("bytes") ||
      !b["bytes"].is_number_unsigned() || !b.contains("crc32c") ||
      !b["crc32c"].is_number_unsigned()) {
    return absl::InvalidArgumentError(absl::StrCat(
        where, ": bundles[", i, "]: needs engine, file, bytes and crc32c"));
  }
  ManifestEntry e{b["engine"].get<std::string>(), b["file"].get<std::string>(),
                  b["bytes"].get<uint64_t>(), b["crc32c"].get<uint32_t>()};
  if (e.file.empty() || e.file.find('/') != std::string::npos ||
      e.file[0] == '.') {
    return absl::InvalidArgumentError(absl::StrCat(
        where, ": bundles[", i, "].file: \"", e.file, "\" is not a file name"));
  }
  return e;
}

bool Reserved(const std::string& key) {
  return key == "format" || key == "name" || key == "version" ||
         key == "created_at" || key == "bundles";
}

struct Manifest {
  std::vector<ManifestEntry> entries;
  std::map<std::string, std::string> fields;  // the others, as JSON
};

absl::StatusOr<Manifest> ParseManifest(const std::string& text,
                                       const std::string& where) {
  Json json = Json::parse(text, nullptr, /*allow_exceptions=*/false);
  if (json.is_discarded() || !json.is_object()) {
    return absl::InvalidArgumentError(absl::StrCat(where, ": not JSON"));
  }
  if (!json.contains("format") || !json["format"].is_string() ||
      json["format"].get<std::string>() != kModelSetFormat) {
    return absl::InvalidArgumentError(
        absl::StrCat(where, ": format is not \"", kModelSetFormat, "\""));
  }
  if (!json.contains("bundles") || !json["bundles"].is_array() ||
      json["bundles"].empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat(where, ": bundles: missing or empty"));
  }
  Manifest manifest;
  for (size_t i = 0; i < json["bundles"].size(); ++i) {
    WW_ASSIGN_OR_RETURN(ManifestEntry e,
                        ParseEntry(json["bundles"][i], i, where));
    manifest.entries.push_back(std::move(e));
  }
  for (const auto& [key, value] : json.items()) {
    if (!Reserved(key)) {
      manifest.fields[key] =
          value.dump(-1, ' ', false, Json::error_handler_t::replace);
    }
  }
  return manifest;
}

absl::StatusOr<v1::ModelBundle> ReadEntry(const fs::path& dir,
                                          const ManifestEntry& entry,
                                          const ModelSetReadOptions& options) {
  const fs::path path = dir / entry.file;
  WW_ASSIGN_OR_RETURN(std::string bytes,
                      ReadFileBytes(path, options.bundle.max_bytes));
  if (bytes.size() != entry.bytes || Crc32c(bytes) != entry.crc32c) {
    return absl::DataLossError(absl::StrCat(
        path.string(), ": size or checksum differs from ", kManifestFile));
  }
  WW_ASSIGN_OR_RETURN(v1::ModelBundle bundle,
                      DecodeBundle(bytes, path.string()));
  if (bundle.engine() != entry.engine) {
    return absl::InvalidArgumentError(
        absl::StrCat(path.string(), ": engine is \"", bundle.engine(),
                     "\" but ", kManifestFile, " says \"", entry.engine, "\""));
  }
  return bundle;
}

}  // namespace

absl::StatusOr<VersionWriter> VersionWriter::Begin(const fs::path& root,
                                                   const std::string& name) {
  WW_RETURN_IF_ERROR(CheckName(name));
  const fs::path base = root / name;
  std::error_code ec;
  fs::create_directories(base, ec);
  if (ec) {
    return absl::InternalError(
        absl::StrCat(base.string(), ": cannot create: ", ec.message()));
  }
  WW_ASSIGN_OR_RETURN(std::vector<std::string> existing,
                      ListVersions(root, name));
  const std::string newest = existing.empty() ? "" : existing.back();
  for (int attempt = 0; attempt < kVersionAttempts; ++attempt) {
    std::string version = FormatVersionName(std::chrono::system_clock::now());
    // A clock behind the newest version still yields a later name.
    if (version <= newest) version = absl::StrCat(newest, "-", attempt + 1);
    if (fs::create_directory(base / version, ec) && !ec) {
      return VersionWriter(name, version, base / version);
    }
    if (ec) {
      return absl::InternalError(absl::StrCat(
          (base / version).string(), ": cannot create: ", ec.message()));
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  return absl::InternalError(
      absl::StrCat(base.string(), ": no free version name"));
}

absl::Status VersionWriter::Add(const v1::ModelBundle& bundle) {
  if (committed_) {
    return absl::FailedPreconditionError(
        absl::StrCat(dir_.string(), ": version already committed"));
  }
  WW_ASSIGN_OR_RETURN(std::string bytes, EncodeBundle(bundle));
  for (const Entry& e : entries_) {
    if (e.engine == bundle.engine()) {
      return absl::InvalidArgumentError(absl::StrCat(
          dir_.string(), ": engine \"", e.engine, "\" added twice"));
    }
  }
  const std::string schema = SchemaBytes(bundle.schema());
  if (!entries_.empty() &&
      (schema != schema_bytes_ || ClassesOf(bundle) != classes_)) {
    return absl::InvalidArgumentError(absl::StrCat(
        dir_.string(), ": bundle \"", bundle.engine(),
        "\" has another schema or class list than the bundles before it"));
  }
  const std::string file = bundle.engine() + ".pb";
  WW_RETURN_IF_ERROR(WriteFileAtomically(dir_ / file, bytes));
  if (entries_.empty()) {
    schema_bytes_ = schema;
    classes_ = ClassesOf(bundle);
  }
  entries_.push_back({bundle.engine(), file, bytes.size(), Crc32c(bytes)});
  return absl::OkStatus();
}

absl::Status VersionWriter::SetField(const std::string& key,
                                     const std::string& json) {
  if (Reserved(key) || key.empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat(kManifestFile, " field \"", key, "\" is reserved"));
  }
  if (!Json::accept(json)) {
    return absl::InvalidArgumentError(absl::StrCat(
        kManifestFile, " field \"", key, "\": the value is not JSON"));
  }
  for (auto& [k, v] : fields_) {
    if (k == key) {
      v = json;
      return absl::OkStatus();
    }
  }
  fields_.emplace_back(key, json);
  return absl::OkStatus();
}

absl::Status VersionWriter::Commit() {
  if (committed_ || entries_.empty()) {
    return absl::FailedPreconditionError(absl::StrCat(
        dir_.string(), committed_ ? ": already committed" : ": no bundles"));
  }
  Json json;
  json["format"] = kModelSetFormat;
  json["name"] = name_;
  json["version"] = version_;
  json["created_at"] = FormatRfc3339(std::chrono::system_clock::now());
  json["bundles"] = Json::array();
  for (const Entry& e : entries_) {
    json["bundles"].push_back({{"engine", e.engine},
                               {"file", e.file},
                               {"bytes", e.bytes},
                               {"crc32c", e.crc32c}});
  }
  for (const auto& [key, value] : fields_) json[key] = Json::parse(value);
  WW_RETURN_IF_ERROR(WriteFileAtomically(
      dir_ / kManifestFile,
      json.dump(2, ' ', false, Json::error_handler_t::replace) + "\n"));
  committed_ = true;
  return absl::OkStatus();
}

absl::StatusOr<std::vector<std::string>> ListVersions(const fs::path& root,
                                                      const std::string& name) {
  WW_RETURN_IF_ERROR(CheckName(name));
  const fs::path base = root / name;
  std::error_code ec;
  if (!fs::is_directory(base, ec)) {
    return absl::NotFoundError(
        absl::StrCat(base.string(), ": no such model set folder"));
  }
  std::vector<std::string> versions;
  for (const fs::directory_entry& entry : fs::directory_iterator(base, ec)) {
    const std::string v = entry.path().filename().string();
    std::error_code entry_ec;
    if (!v.empty() && v[0] != '.' && entry.is_directory(entry_ec)) {
      versions.push_back(v);
    }
  }
  if (ec) {
    return absl::InternalError(
        absl::StrCat(base.string(), ": cannot list: ", ec.message()));
  }
  std::sort(versions.begin(), versions.end());
  return versions;
}

absl::StatusOr<ModelSetVersion> ReadVersion(
    const fs::path& dir, const ModelSetReadOptions& options) {
  const fs::path manifest = dir / kManifestFile;
  std::error_code ec;
  if (!fs::exists(manifest, ec)) {
    return absl::FailedPreconditionError(
        absl::StrCat(dir.string(), ": incomplete (no ", kManifestFile, ")"));
  }
  WW_ASSIGN_OR_RETURN(std::string text,
                      ReadFileBytes(manifest, options.max_manifest_bytes));
  WW_ASSIGN_OR_RETURN(Manifest parsed, ParseManifest(text, manifest.string()));
  const std::vector<ManifestEntry>& entries = parsed.entries;
  ModelSetVersion set;
  set.fields = std::move(parsed.fields);
  set.dir = dir;
  set.version = dir.filename().string();
  set.name = dir.parent_path().filename().string();
  for (const ManifestEntry& entry : entries) {
    WW_ASSIGN_OR_RETURN(v1::ModelBundle bundle, ReadEntry(dir, entry, options));
    if (!set.bundles.empty() &&
        (SchemaBytes(bundle.schema()) != SchemaBytes(set.bundles[0].schema()) ||
         ClassesOf(bundle) != ClassesOf(set.bundles[0]))) {
      return absl::InvalidArgumentError(absl::StrCat(
          (dir / entry.file).string(), ": schema or classes differ from ",
          set.bundles[0].engine(), ".pb"));
    }
    set.bundles.push_back(std::move(bundle));
  }
  return set;
}

absl::StatusOr<ModelSetVersion> FindNewestComplete(
    const fs::path& root, const std::string& name,
    const ModelSetReadOptions& options,
    std::vector<std::pair<std::string, std::string>>* skipped) {
  WW_ASSIGN_OR_RETURN(std::vector<std::string> versions,
                      ListVersions(root, name));
  std::vector<std::string> reasons;
  for (auto it = versions.rbegin(); it != versions.rend(); ++it) {
    absl::StatusOr<ModelSetVersion> set =
        ReadVersion(root / name / *it, options);
    if (set.ok()) return set;
    reasons.push_back(absl::StrCat(*it, ": ", set.status().message()));
    if (skipped != nullptr) {
      skipped->emplace_back(*it, std::string(set.status().message()));
    }
  }
  return absl::NotFoundError(
      absl::StrCat((root / name).string(), ": no complete version",
                   reasons.empty() ? "" : " (", absl::StrJoin(reasons, "; "),
                   reasons.empty() ? "" : ")"));
}

}  // namespace wentwrong::model
