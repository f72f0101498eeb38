// The page's HTTP server: the page itself (files of --web_root) and its JSON API, documented in
// docs/web.md: /api/tree, /api/poses, /api/lookup, /api/status, and the event streams
// /api/events (the tree's revisions, the upstream's status) and /api/watch (X_AB live, from
// Client::WatchTransform).
#ifndef FRAMETREE_WEB_GATEWAY_HTTP_SERVER_H_
#define FRAMETREE_WEB_GATEWAY_HTTP_SERVER_H_

#include <memory>
#include <string>

#include "absl/status/statusor.h"
#include "client/client.h"
#include "client/mirror.h"
#include "web/gateway/http_streams.h"
#include "web/gateway/tree_feed.h"

namespace frametree::web {

class HttpServer {
 public:
  // Listens on host:port (0: a free port) and serves from threads of its own. `client` (for
  // WatchTransform) and `mirror` must outlive the server. Without `allow_remote` a request
  // whose Host header is not this machine (localhost, a loopback address) is refused (403).
  static absl::StatusOr<std::unique_ptr<HttpServer>> Start(const std::string& host, int port,
                                                           const std::string& web_root,
                                                           Client& client, const Mirror& mirror,
                                                           bool allow_remote);
  ~HttpServer();  // stops listening, ends the streams and joins the threads
  HttpServer(const HttpServer&) = delete;
  HttpServer& operator=(const HttpServer&) = delete;

  int port() const;
  // A TreeFeed sink: one "revision" event per delta to every /api/events stream.
  void Publish(std::shared_ptr<const Delta> delta);
  // One "status" event (the mirror's status) to every /api/events stream.
  void PublishStatus();

  struct Impl;

 private:
  explicit HttpServer(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace frametree::web

#endif  // FRAMETREE_WEB_GATEWAY_HTTP_SERVER_H_
