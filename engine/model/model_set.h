// Model sets: a folder of bundles trained together that share a feature
// schema and a class list, models/<name>/<version>/<engine>.pb.
//
// Versions are folder names compared as strings; this build writes UTC
// timestamps of fixed width ("20261214T215211.123Z") so that the newest
// sorts last. A version is complete when its MANIFEST file exists: the
// writer puts the bundles (and any side files, such as training curves) in
// the folder first and writes MANIFEST last, atomically. MANIFEST is JSON:
//   {"format": "wentwrong.modelset.v1", "name": …, "version": …,
//    "created_at": …, "bundles": [{"engine": "lstm", "file": "lstm.pb",
//    "bytes": n, "crc32c": c}, …]}
// and any further fields a writer added (SetField): "data", what the
// version was trained on (wentwrong train), and "promotion", the figures
// wentwrong promote compared (docs/store.md, "Promote").
// A reader trusts a version only when MANIFEST parses, every bundle it lists
// loads (integrity trailer included) with the size and checksum listed, and
// all of them share the schema and the classes.
#pragma once

#include <filesystem>
#include <map>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "engine/model/bundle_file.h"
#include "wentwrong/v1/model.pb.h"

namespace wentwrong::model {

inline constexpr char kManifestFile[] = "MANIFEST";
inline constexpr char kModelSetFormat[] = "wentwrong.modelset.v1";

struct ModelSetReadOptions {
  // Limits for each bundle file (default: BundleReadOptions' defaults).
  BundleReadOptions bundle;
  // Largest MANIFEST accepted, bytes (default 1 MiB).
  uint64_t max_manifest_bytes = 1 << 20;
};

// One complete version, read and checked.
struct ModelSetVersion {
  std::string name;
  std::string version;
  std::filesystem::path dir;
  std::vector<v1::ModelBundle> bundles;  // in MANIFEST order
  // MANIFEST's fields other than format, name, version, created_at and
  // bundles, each as compact JSON text, by key.
  std::map<std::string, std::string> fields;
};

// Writes one new version. Begin creates the folder; Add writes bundles into
// it; Commit writes MANIFEST and so makes the version complete. A writer
// that is dropped without Commit leaves an incomplete version that readers
// skip.
class VersionWriter {
 public:
  // Creates root/name/<new version>/ with a version name later than every
  // existing one. InvalidArgument for an empty or path-like name, Internal
  // if the folder cannot be made.
  [[nodiscard]] static absl::StatusOr<VersionWriter> Begin(
      const std::filesystem::path& root, const std::string& name);

  const std::string& version() const { return version_; }
  const std::filesystem::path& dir() const { return dir_; }

  // Writes `bundle` as <engine>.pb. InvalidArgument if it does not validate,
  // if its engine was already added, or if its schema or classes differ from
  // the bundles added before; Internal for an I/O error.
  [[nodiscard]] absl::Status Add(const v1::ModelBundle& bundle);

  // Adds the top-level MANIFEST field `key` with the value `json` (JSON
  // text), written by Commit; a second call with the same key replaces it.
  // InvalidArgument for a key MANIFEST already has (format, name, version,
  // created_at, bundles) or text that is not JSON.
  [[nodiscard]] absl::Status SetField(const std::string& key,
                                      const std::string& json);

  // Writes MANIFEST. FailedPrecondition if nothing was added or the version
  // was already committed.
  [[nodiscard]] absl::Status Commit();

 private:
  VersionWriter(std::string name, std::string version,
                std::filesystem::path dir)
      : name_(std::move(name)),
        version_(std::move(version)),
        dir_(std::move(dir)) {}

  struct Entry {
    std::string engine;
    std::string file;
    uint64_t bytes = 0;
    uint32_t crc32c = 0;
  };
  std::string name_;
  std::string version_;
  std::filesystem::path dir_;
  std::vector<Entry> entries_;
  std::string schema_bytes_;  // of the first bundle
  std::vector<std::string> classes_;
  std::vector<std::pair<std::string, std::string>> fields_;  // key, JSON
  bool committed_ = false;
};

// Version folder names under root/name, sorted oldest first. NotFound if
// root/name is not a folder. Names starting with '.' are ignored.
[[nodiscard]] absl::StatusOr<std::vector<std::string>> ListVersions(
    const std::filesystem::path& root, const std::string& name);

// Reads and checks the version in `dir` (root/name/version). FailedPrecondition
// if it is incomplete (no MANIFEST); DataLoss or InvalidArgument naming the
// file if a bundle is damaged or the bundles disagree.
[[nodiscard]] absl::StatusOr<ModelSetVersion> ReadVersion(
    const std::filesystem::path& dir, const ModelSetReadOptions& options = {});

// The newest complete version of root/name; incomplete or damaged newer
// versions are skipped and, when `skipped` is given, reported there as
// (version, reason). NotFound if no version is complete, listing why.
[[nodiscard]] absl::StatusOr<ModelSetVersion> FindNewestComplete(
    const std::filesystem::path& root, const std::string& name,
    const ModelSetReadOptions& options = {},
    std::vector<std::pair<std::string, std::string>>* skipped = nullptr);

}  // namespace wentwrong::model
