// The frame-tree kinds of the vectors schema, evaluated in their own file (tree_cases.cc) so
// that they can be routed through the FrameTree without touching the rest of the runner.
#ifndef FRAMETREE_TESTS_CONFORMANCE_TREE_CASES_H_
#define FRAMETREE_TESTS_CONFORMANCE_TREE_CASES_H_

#include <string>

#include "case_common.h"
#include "nlohmann/json.hpp"

namespace frametree::conformance {

// True for the case kinds that EvaluateTreeCase handles (for now: "tree").
bool IsTreeKind(const std::string& kind);
// Evaluates one case whose kind satisfies IsTreeKind.
CaseOutcome EvaluateTreeCase(const nlohmann::json& test_case);

}  // namespace frametree::conformance

#endif  // FRAMETREE_TESTS_CONFORMANCE_TREE_CASES_H_
