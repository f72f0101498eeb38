// The Foxglove WebSocket protocol (subprotocol foxglove.websocket.v1) on its own port, for
// Foxglove's and Lichtblick's 3D panel: one channel, /tf, schema foxglove.FrameTransforms in
// JSON, one message per committed revision with the edges (X_parent_child) that changed; a
// subscription first gets every edge of the current tree in one message.
#ifndef FRAMETREE_WEB_GATEWAY_FOXGLOVE_SERVER_H_
#define FRAMETREE_WEB_GATEWAY_FOXGLOVE_SERVER_H_

#include <functional>
#include <memory>
#include <string>

#include "absl/status/statusor.h"
#include "web/gateway/tree_feed.h"

namespace frametree::web {

class FoxgloveServer {
 public:
  // Listens on host:port (port 0: a free one); serves from a thread of its own. Publish must
  // get every delta of the feed from its first on: the server keeps the edges they leave, which
  // a new subscription gets first.
  // `accept_origin` decides on a handshake's Origin header ("" when none).
  static absl::StatusOr<std::unique_ptr<FoxgloveServer>> Start(
      const std::string& host, int port, std::function<bool(const std::string&)> accept_origin);
  ~FoxgloveServer();  // closes every connection and joins the thread
  FoxgloveServer(const FoxgloveServer&) = delete;
  FoxgloveServer& operator=(const FoxgloveServer&) = delete;

  int port() const;
  // A TreeFeed sink: the delta to every subscription of /tf (thread-safe; queued to the
  // server's thread).
  void Publish(std::shared_ptr<const Delta> delta);

  struct Impl;

 private:
  explicit FoxgloveServer(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace frametree::web

#endif  // FRAMETREE_WEB_GATEWAY_FOXGLOVE_SERVER_H_
