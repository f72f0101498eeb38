// frametree-web: a live view of a frametree server's tree. It follows the tree with a Mirror
// (client/mirror.h) and serves
//   * a web page and its JSON API over HTTP (--http_listen; docs/web.md), and
//   * the Foxglove WebSocket protocol (--foxglove_listen): the channel /tf of
//     foxglove.FrameTransforms, for Foxglove's or Lichtblick's 3D panel.
// Both listen on loopback by default; the upstream connection takes the CLI's flags.
#include <atomic>
#include <csignal>
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "absl/flags/declare.h"
#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/flags/usage.h"
#include "absl/synchronization/notification.h"
#include "absl/time/clock.h"
#include "client/exit_codes.h"
#include "client/mirror.h"
#include "web/gateway/foxglove_server.h"
#include "web/gateway/http_server.h"
#include "web/gateway/tree_feed.h"
#include "web/gateway/upstream.h"

ABSL_FLAG(std::string, http_listen, "127.0.0.1:8080",
          "HOST:PORT of the page and its API (an IP address; port 0 picks a free one).");
ABSL_FLAG(std::string, foxglove_listen, "127.0.0.1:8765",
          "HOST:PORT of the Foxglove WebSocket protocol (port 0 picks a free one; empty: off).");
ABSL_FLAG(std::string, root, "", "Follow only this frame's subtree (empty: the whole tree).");
ABSL_FLAG(std::string, web_root, FRAMETREE_WEB_DEFAULT_ROOT,
          "The directory of the page's files (index.html, app.js, app.css).");
ABSL_FLAG(bool, allow_remote, false,
          "Allow a listen address other than loopback (the page and the Foxglove port have no "
          "authentication of their own: anyone who reaches them reads the tree).");

ABSL_DECLARE_FLAG(std::string, server);

namespace {

volatile std::sig_atomic_t g_stop = 0;
void OnSignal(int) { g_stop = 1; }

bool IsLoopback(const std::string& host) {
  return host == "localhost" || host == "::1" || host.rfind("127.", 0) == 0;
}

int Fail(const absl::Status& s) {
  std::fprintf(stderr, "frametree-web: %s: %s\n", frametree::StatusCodeName(s.code()),
               std::string(s.message()).c_str());
  return s.code() == absl::StatusCode::kInvalidArgument ? frametree::client::kExitUsage : 1;
}

}  // namespace

int main(int argc, char** argv) {
  absl::SetProgramUsageMessage(
      "frametree-web [--server=HOST:PORT] [--http_listen=127.0.0.1:8080] "
      "[--foxglove_listen=127.0.0.1:8765]: a web page and the Foxglove WebSocket protocol "
      "showing a frametree server's tree live");
  absl::ParseCommandLine(argc, argv);
  using namespace frametree;
  std::string http_host, fox_host;
  int http_port = 0, fox_port = 0;
  if (absl::Status s = web::ParseListen(absl::GetFlag(FLAGS_http_listen), "--http_listen",
                                        &http_host, &http_port);
      !s.ok()) {
    return Fail(s);
  }
  const bool foxglove = !absl::GetFlag(FLAGS_foxglove_listen).empty();
  if (foxglove) {
    if (absl::Status s = web::ParseListen(absl::GetFlag(FLAGS_foxglove_listen), "--foxglove_listen",
                                          &fox_host, &fox_port);
        !s.ok()) {
      return Fail(s);
    }
  }
  for (const std::string& host : {http_host, fox_host}) {
    if (!host.empty() && !IsLoopback(host) && !absl::GetFlag(FLAGS_allow_remote)) {
      return Fail(absl::InvalidArgumentError("listening on '" + host +
                                             "' (not loopback) needs --allow_remote"));
    }
  }
  absl::StatusOr<std::unique_ptr<Client>> client = web::ConnectUpstream();
  if (!client.ok()) return Fail(client.status());

  // The feed is made before the mirror, so that the mirror's first revision reaches it; the
  // sinks are set once the servers exist (the feed waits for them below).
  std::unique_ptr<web::FoxgloveServer> fox;
  std::unique_ptr<web::HttpServer> http;
  absl::Notification servers_ready;
  std::unique_ptr<Mirror> mirror;
  std::unique_ptr<web::TreeFeed> feed;
  MirrorOptions options;
  options.root = absl::GetFlag(FLAGS_root);
  web::TreeFeed* feed_ptr = nullptr;
  std::atomic<web::TreeFeed*> feed_for_mirror{nullptr};
  options.on_revision = [&feed_for_mirror](int64_t revision) {
    if (web::TreeFeed* f = feed_for_mirror.load()) f->Notify(revision);
  };
  mirror = Mirror::Start(**client, options);
  std::vector<web::TreeFeed::Sink> sinks;
  sinks.push_back([&](std::shared_ptr<const web::Delta> d) {
    servers_ready.WaitForNotification();
    if (fox) fox->Publish(d);
    http->Publish(d);
  });
  feed = std::make_unique<web::TreeFeed>(*mirror, std::move(sinks));
  feed_ptr = feed.get();
  feed_for_mirror = feed_ptr;

  if (foxglove) {
    absl::StatusOr<std::unique_ptr<web::FoxgloveServer>> f =
        web::FoxgloveServer::Start(fox_host, fox_port);
    if (!f.ok()) {
      servers_ready.Notify();
      return Fail(f.status());
    }
    fox = *std::move(f);
  }
  absl::StatusOr<std::unique_ptr<web::HttpServer>> h = web::HttpServer::Start(
      http_host, http_port, absl::GetFlag(FLAGS_web_root), **client, *mirror);
  if (!h.ok()) {
    fox.reset();
    servers_ready.Notify();
    return Fail(h.status());
  }
  http = *std::move(h);
  servers_ready.Notify();
  std::fprintf(stderr, "frametree-web: upstream %s\n", absl::GetFlag(FLAGS_server).c_str());
  std::fprintf(stderr, "frametree-web: http listening on http://%s:%d/\n", http_host.c_str(),
               http->port());
  if (fox) {
    std::fprintf(stderr, "frametree-web: foxglove listening on ws://%s:%d/\n", fox_host.c_str(),
                 fox->port());
  }
  std::fflush(stderr);

  std::signal(SIGINT, OnSignal);
  std::signal(SIGTERM, OnSignal);
  // The upstream's status to the page every second (and at once when its state changes).
  MirrorStatus::State last = MirrorStatus::State::kConnecting;
  absl::Time next_status = absl::Now();
  while (!g_stop) {
    absl::SleepFor(absl::Milliseconds(100));
    const MirrorStatus::State state = mirror->status().state;
    if (state != last || absl::Now() >= next_status) {
      http->PublishStatus();
      last = state;
      next_status = absl::Now() + absl::Seconds(1);
    }
  }
  std::fprintf(stderr, "frametree-web: stopping\n");
  feed_for_mirror = nullptr;
  http.reset();
  fox.reset();
  feed.reset();
  mirror.reset();
  return 0;
}
