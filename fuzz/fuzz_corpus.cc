// fuzz_corpus DATA MODELS OUT: writes the seed corpora of the fuzz targets
// into OUT/<target>/ from a data set folder DATA (with its raw/ folder if
// it has one: `wentwrong simulate ... --raw`) and a model set version
// folder MODELS (its *.pb bundle files). Each seed is cut to about
// kBudget bytes so that libFuzzer mutates small inputs. Exits 1 with a
// message on an unreadable input.
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "clients/cpp/episode_requests.h"
#include "engine/data/dataset.h"
#include "engine/data/raw_stream.h"
#include "engine/model/bundle_file.h"
#include "google/protobuf/util/json_util.h"
#include "wentwrong/v1/service.pb.h"

namespace fs = std::filesystem;

namespace {

constexpr size_t kBudget = 16 << 10;

int Fail(const std::string& what) {
  std::fprintf(stderr, "fuzz_corpus: %s\n", what.c_str());
  return 1;
}

bool WriteFile(const fs::path& path, const std::string& bytes) {
  fs::create_directories(path.parent_path());
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  return static_cast<bool>(out);
}

// The requests from `from` on (Start always kept first), as session_fuzz
// reads them: 2-byte little-endian length, then the message; at most
// kBudget bytes, then End.
std::string SessionSeed(const std::vector<wentwrong::v1::EpisodeRequest>& all,
                        size_t from) {
  std::string out;
  auto add = [&out](const wentwrong::v1::EpisodeRequest& r) {
    const std::string bytes = r.SerializeAsString();
    if (bytes.size() > 0xffff) return;
    out.push_back(static_cast<char>(bytes.size() & 0xff));
    out.push_back(static_cast<char>(bytes.size() >> 8));
    out += bytes;
  };
  if (all.empty()) return out;
  add(all.front());
  for (size_t i = std::max<size_t>(from, 1); i + 1 < all.size(); ++i) {
    if (out.size() > kBudget) break;
    add(all[i]);
  }
  add(all.back());
  return out;
}

// The same requests as an IdentifyRequest in JSON (the HTTP body).
std::string IdentifySeed(const std::vector<wentwrong::v1::EpisodeRequest>& all,
                         size_t from) {
  wentwrong::v1::IdentifyRequest request;
  if (!all.empty()) *request.mutable_start() = all.front().start();
  for (size_t i = std::max<size_t>(from, 1); i < all.size(); ++i) {
    if (request.ByteSizeLong() > kBudget / 2) break;
    const wentwrong::v1::EpisodeRequest& r = all[i];
    if (r.has_observation()) *request.add_observations() = r.observation();
    if (r.has_plan()) *request.add_plan_events() = r.plan();
    if (r.has_raw()) *request.add_raw_samples() = r.raw();
    for (const auto& s : r.raw_batch().samples()) {
      *request.add_raw_samples() = s;
    }
  }
  std::string json;
  (void)google::protobuf::util::MessageToJsonString(request, &json);
  return json;
}

std::vector<std::string> Lines(const fs::path& path) {
  std::vector<std::string> lines;
  std::ifstream in(path);
  for (std::string line; std::getline(in, line);) lines.push_back(line);
  return lines;
}

// Small CSVs in the shape csv_import_fuzz asks for.
const char* const kCsvSeeds[] = {
    "episode,time,label,phase,x\n"
    "a,0.0,SAFE,reach,1.5\n"
    "a,0.1,SAFE,grasp,1.25\n"
    "a,0.2,JAM,grasp,-3e-2\n"
    "b,0.0,SAFE,reach,2\n",
    "\xEF\xBB\xBF\"episode\",time,x,label,phase\r\n"
    "\"a, \"\"one\"\"\",0,\"1.5\",SAFE,\"multi\nline\"\r\n"
    "\"a, \"\"one\"\"\",1,2,DROP,p\r\n",
    "time,episode,label,phase\n1,e,SAFE,x\n2,e,B,y\n3,e,A,x\n",
};

}  // namespace

int main(int argc, char** argv) {
  if (argc != 4) return Fail("usage: fuzz_corpus DATA MODELS OUT");
  const fs::path data = argv[1], models = argv[2], out = argv[3];
  absl::StatusOr<wentwrong::Dataset> dataset = wentwrong::ReadDataset(data);
  if (!dataset.ok()) return Fail(std::string(dataset.status().message()));

  int seeds = 0;
  auto write = [&](const std::string& target, const std::string& name,
                   const std::string& bytes) {
    if (!WriteFile(out / target / name, bytes)) return false;
    ++seeds;
    return true;
  };
  wentwrong::client::EpisodeRequestOptions options;
  options.plan_events = true;
  for (const wentwrong::Episode& episode : dataset->episodes) {
    const std::string id = episode.info.id();
    const auto fused = wentwrong::client::EpisodeRequests(episode, options);
    // From the start, and from just before the onset (where the detector
    // and the engines have something to say).
    const size_t onset =
        episode.info.onset_step() > 20 ? episode.info.onset_step() - 20 : 1;
    bool ok = write("session", id + "-start", SessionSeed(fused, 1)) &&
              write("session", id + "-onset", SessionSeed(fused, onset)) &&
              write("identify_json", id + ".json", IdentifySeed(fused, 1));
    const std::vector<std::string> lines =
        Lines(data / "episodes" / (id + ".jsonl"));
    for (size_t i = 0; ok && i < lines.size(); i += 60) {
      ok = write("jsonl_step", id + "-" + std::to_string(i), lines[i]);
    }
    const fs::path raw_path = wentwrong::RawStreamPath(data, id);
    if (ok && fs::exists(raw_path)) {
      absl::StatusOr<std::vector<wentwrong::v1::RawSample>> raw =
          wentwrong::ReadRawStream(raw_path);
      if (!raw.ok()) return Fail(std::string(raw.status().message()));
      auto batched = options;
      batched.raw_batch_seconds = wentwrong::client::kRawBatchSeconds;
      const auto single =
          wentwrong::client::RawEpisodeRequests(episode, *raw, options);
      const auto batches =
          wentwrong::client::RawEpisodeRequests(episode, *raw, batched);
      ok = write("session", id + "-raw", SessionSeed(single, 1)) &&
           write("session", id + "-raw-batch", SessionSeed(batches, 1)) &&
           write("identify_json", id + "-raw.json", IdentifySeed(single, 1));
      // Pieces of the raw stream file: its first samples and some from the
      // middle, written as WriteRawStream writes them.
      for (size_t from : {size_t{0}, raw->size() / 2}) {
        std::vector<wentwrong::v1::RawSample> piece;
        size_t bytes = 0;
        for (size_t i = from; i < raw->size() && bytes < kBudget; ++i) {
          piece.push_back((*raw)[i]);
          bytes += (*raw)[i].ByteSizeLong();
        }
        const fs::path path =
            out / "raw_stream" / (id + "-" + std::to_string(from) + ".rawpb");
        fs::create_directories(path.parent_path());
        if (!wentwrong::WriteRawStream(path, piece).ok()) {
          return Fail("cannot write " + path.string());
        }
        ++seeds;
      }
    }
    if (!ok) return Fail("cannot write under " + out.string());
  }
  for (size_t i = 0; i < std::size(kCsvSeeds); ++i) {
    if (!write("csv_import", "seed-" + std::to_string(i), kCsvSeeds[i])) {
      return Fail("cannot write under " + out.string());
    }
  }
  // Bundles: the file as it is (first byte even: bundle_fuzz takes the
  // rest as the file), and its payload alone (first byte odd: bundle_fuzz
  // appends a correct trailer).
  for (const auto& entry : fs::directory_iterator(models)) {
    if (entry.path().extension() != ".pb") continue;
    absl::StatusOr<std::string> bytes =
        wentwrong::model::ReadFileBytes(entry.path(), 1 << 30);
    if (!bytes.ok()) return Fail(std::string(bytes.status().message()));
    const std::string name = entry.path().stem().string();
    constexpr size_t kTrailerBytes = 22;
    if (!write("bundle", name + "-file", std::string(1, '\0') + *bytes) ||
        (bytes->size() > kTrailerBytes &&
         !write("bundle", name + "-payload",
                std::string(1, '\1') +
                    bytes->substr(0, bytes->size() - kTrailerBytes)))) {
      return Fail("cannot write under " + out.string());
    }
  }
  std::printf("fuzz_corpus: %d seeds under %s\n", seeds, out.c_str());
  return 0;
}
