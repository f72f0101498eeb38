// `frametree load FILE`: a whole tree from a YAML or JSON file, as one atomic write batch.
// The format is documented in docs/cli.md, with docs/examples/tree.yaml as its example.
#ifndef FRAMETREE_CLIENT_CLI_LOAD_H_
#define FRAMETREE_CLIENT_CLI_LOAD_H_

#include <string>

#include "absl/status/statusor.h"
#include "frametree/core/frame_tree_types.h"

namespace frametree::cli {

// Parses `text` (JSON if `json`, else YAML; YAML 1.2 is a superset of JSON) into a batch whose
// frames come parents first. Errors name the entry ("frames[2].rpy_deg: ...").
absl::StatusOr<WriteBatch> ParseTreeFile(const std::string& text, bool json);

// Reads and parses a file ("-" = stdin); JSON when the name ends in ".json".
absl::StatusOr<WriteBatch> LoadTreeFile(const std::string& path);

}  // namespace frametree::cli

#endif  // FRAMETREE_CLIENT_CLI_LOAD_H_
