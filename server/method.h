// The RPC methods of frametree.v1.FrameTree, for per-method statistics and authorization.
#ifndef FRAMETREE_SERVER_METHOD_H_
#define FRAMETREE_SERVER_METHOD_H_

#include "absl/strings/string_view.h"

namespace frametree::server {

enum class Method : int {
  kPutFrames,
  kDeleteFrames,
  kListFrames,
  kGetFrame,
  kLookup,
  kLookupBatch,
  kCompose,
  kApply,
  kWatchTree,
  kWatchTransform,
  kGetStats,
  kCount,
};

// The method's name as in the proto ("PutFrames").
absl::string_view MethodName(Method method);

}  // namespace frametree::server

#endif  // FRAMETREE_SERVER_METHOD_H_
