// The end-to-end verdict's part of the report (results.json's "verdict",
// the printed table's rows, report.md's section). Private to report.cc.
#pragma once

#include <string>
#include <vector>

#include "engine/eval/verdict_summary.h"
#include "nlohmann/json.hpp"

namespace wentwrong::eval::report_internal {

// results.json's "verdict": the options, the figures at End and at the
// first detection, and every test episode's answers.
nlohmann::ordered_json VerdictJson(const VerdictSummary& v,
                                   const std::vector<std::string>& classes);

// The printed table's rows: the verdict beside the engines' ungated case
// accuracies.
void AppendVerdictRows(const VerdictSummary& v, std::string* out);

// report.md's section: the figures and the confusion at End.
void AppendVerdictMarkdown(const VerdictSummary& v,
                           const std::vector<std::string>& classes,
                           std::string* out);

}  // namespace wentwrong::eval::report_internal
