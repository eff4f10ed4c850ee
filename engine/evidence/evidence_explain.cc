// Choosing: the symptoms that support a cause near its onset.
#include <algorithm>
#include <cmath>
#include <limits>

#include "engine/evidence/evidence.h"
#include "engine/evidence/evidence_state.h"

namespace wentwrong::evidence {
namespace {

constexpr int kExcluded = std::numeric_limits<int>::max();

// How strongly a symptom supports `cause` (lower: stronger; kExcluded: not
// at all). DIS: an object vanishing; LOC: an object moving; UNB: a drop and
// blocks scattering (its placement is chosen apart); any other cause:
// everything, an object's change the robot did not cause first.
int Rank(const std::string& cause, const Symptom& s) {
  const bool untouched = !s.touched;
  switch (s.item.kind()) {
    case v1::Evidence::KIND_EXISTENCE: {
      const bool vanished = s.item.value() == 0;
      if (cause == "DIS") return vanished ? (untouched ? 0 : 1) : 3;
      if (cause == "LOC") return 2;
      if (cause == "UNB") return vanished ? 1 : 2;
      break;
    }
    case v1::Evidence::KIND_DISPLACEMENT:
      if (cause == "DIS") return untouched ? 1 : 4;
      if (cause == "LOC") return untouched ? 0 : 3;
      if (cause == "UNB") return 0;
      break;
    case v1::Evidence::KIND_GRIPPER:
      if (cause == "DIS") return 2;
      if (cause == "LOC") return 1;
      if (cause == "UNB") return kExcluded;
      break;
    case v1::Evidence::KIND_SOUND:
      if (cause == "DIS") return 3;
      if (cause == "LOC") return 2;
      if (cause == "UNB") return 0;
      break;
    case v1::Evidence::KIND_PLACEMENT:
      if (cause == "DIS" || cause == "LOC" || cause == "UNB") return kExcluded;
      break;
    default:
      break;
  }
  return untouched ? 0 : 1;
}

// UNB: the placement whose offset made the tower fall: of those released
// before the onset, the one with the largest measured offset; when none was
// measured (the tower fell before the placed block was seen), the latest.
const Symptom* OffendingPlacement(const std::deque<Symptom>& symptoms,
                                  int onset_step) {
  const Symptom* measured = nullptr;
  const Symptom* latest = nullptr;
  for (const Symptom& s : symptoms) {
    if (s.item.kind() != v1::Evidence::KIND_PLACEMENT) continue;
    if (static_cast<int64_t>(s.item.step()) >= onset_step) continue;
    if (latest == nullptr || s.item.step() > latest->item.step()) latest = &s;
    if (s.measured &&
        (measured == nullptr || s.item.value() > measured->item.value())) {
      measured = &s;
    }
  }
  return measured != nullptr ? measured : latest;
}

}  // namespace

std::vector<v1::Evidence> EvidenceRecorder::Explain(const std::string& cause,
                                                    int onset_step) const {
  const State& s = *state_;
  const size_t max_items = s.options.max_items;
  std::vector<v1::Evidence> out;
  for (const v1::Evidence& note : s.notes) {
    if (out.size() < max_items) out.push_back(note);
  }
  if (out.size() >= max_items) return out;
  const size_t room = max_items - out.size();
  std::vector<const Symptom*> chosen;
  if (onset_step < 0) {
    // No onset: the newest symptoms of the whole episode.
    for (auto it = s.symptoms.rbegin();
         it != s.symptoms.rend() && chosen.size() < room; ++it) {
      chosen.push_back(&*it);
    }
  } else {
    const double onset_t = s.TimeOf(onset_step);
    const double from = onset_t - s.options.window_before_s;
    const double to = onset_t + s.options.window_after_s;
    const Symptom* placement = nullptr;
    if (cause == "UNB") {
      placement = OffendingPlacement(s.symptoms, onset_step);
      if (placement != nullptr) chosen.push_back(placement);
    }
    std::vector<std::pair<int, const Symptom*>> candidates;
    for (const Symptom& sym : s.symptoms) {
      if (&sym == placement) continue;
      if (sym.item.t() < from || sym.item.t() > to) continue;
      const int rank = Rank(cause, sym);
      if (rank != kExcluded) candidates.emplace_back(rank, &sym);
    }
    std::stable_sort(candidates.begin(), candidates.end(),
                     [onset_t](const auto& a, const auto& b) {
                       if (a.first != b.first) return a.first < b.first;
                       return std::fabs(a.second->item.t() - onset_t) <
                              std::fabs(b.second->item.t() - onset_t);
                     });
    for (const auto& [rank, sym] : candidates) {
      if (chosen.size() >= room) break;
      chosen.push_back(sym);
    }
  }
  std::stable_sort(chosen.begin(), chosen.end(),
                   [](const Symptom* a, const Symptom* b) {
                     if (a->item.t() != b->item.t()) {
                       return a->item.t() < b->item.t();
                     }
                     return a->item.step() < b->item.step();
                   });
  for (const Symptom* sym : chosen) out.push_back(sym->item);
  return out;
}

}  // namespace wentwrong::evidence
