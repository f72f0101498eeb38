// frametree-web: a live view of a frametree server's tree. It follows the tree with a Mirror
// (client/mirror.h) and serves
//   * a web page and its JSON API over HTTP (--http_listen; docs/web.md), and
//   * the Foxglove WebSocket protocol (--foxglove_listen): the channel /tf of
//     foxglove.FrameTransforms, for Foxglove's or Lichtblick's 3D panel.
// Both listen on loopback by default; the upstream connection takes the CLI's flags.
#include <atomic>
#include <csignal>
#include <cstdio>
#include <functional>
#include <memory>
#include <mutex>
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

ABSL_FLAG(std::vector<std::string>, allowed_origins, {},
          "Origins (e.g. https://app.foxglove.dev) whose pages may open the Foxglove port, "
          "besides loopback ones (comma-separated; --allow_remote allows every one).");

ABSL_DECLARE_FLAG(std::string, server);

namespace {

volatile std::sig_atomic_t g_stop = 0;
void OnSignal(int) { g_stop = 1; }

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
    if (!host.empty() && !web::IsLoopbackAddress(host) && !absl::GetFlag(FLAGS_allow_remote)) {
      return Fail(absl::InvalidArgumentError("listening on '" + host +
                                             "' (not loopback) needs --allow_remote"));
    }
  }
  absl::StatusOr<std::unique_ptr<Client>> client = web::ConnectUpstream();
  if (!client.ok()) return Fail(client.status());

  // The feed is made before the servers, so that the mirror's first revision reaches it; the
  // sinks see the servers once they exist (the feed waits for them below). Every exit, the
  // error paths included, tears down in one order (the guard below): the mirror's callback
  // stops reaching the feed, the feed's thread ends (no sink runs any more), then the
  // servers, then the mirror.
  std::unique_ptr<web::FoxgloveServer> fox;
  std::unique_ptr<web::HttpServer> http;
  absl::Notification servers_ready;
  std::unique_ptr<Mirror> mirror;
  std::unique_ptr<web::TreeFeed> feed;
  MirrorOptions options;
  options.root = absl::GetFlag(FLAGS_root);
  // The feed as the mirror's threads see it; guarded by feed_mu, so that once it is null no
  // on_revision is inside Notify.
  std::mutex feed_mu;
  web::TreeFeed* feed_for_mirror = nullptr;
  options.on_revision = [&feed_mu, &feed_for_mirror](int64_t revision) {
    std::lock_guard<std::mutex> lock(feed_mu);
    if (feed_for_mirror != nullptr) feed_for_mirror->Notify(revision);
  };
  struct Teardown {
    std::function<void()> run;
    ~Teardown() { run(); }
  } teardown{[&] {
    {
      std::lock_guard<std::mutex> lock(feed_mu);
      feed_for_mirror = nullptr;
    }
    if (!servers_ready.HasBeenNotified()) servers_ready.Notify();
    feed.reset();
    http.reset();
    fox.reset();
    mirror.reset();
  }};
  mirror = Mirror::Start(**client, options);
  std::vector<web::TreeFeed::Sink> sinks;
  sinks.push_back([&](std::shared_ptr<const web::Delta> d) {
    servers_ready.WaitForNotification();
    if (fox) fox->Publish(d);
    if (http) http->Publish(d);
  });
  feed = std::make_unique<web::TreeFeed>(*mirror, std::move(sinks));
  {
    std::lock_guard<std::mutex> lock(feed_mu);
    feed_for_mirror = feed.get();
  }

  if (foxglove) {
    absl::StatusOr<std::unique_ptr<web::FoxgloveServer>> f =
        web::FoxgloveServer::Start(fox_host, fox_port, [](const std::string& origin) {
          if (origin.empty() || absl::GetFlag(FLAGS_allow_remote)) return true;
          if (web::IsLoopbackAuthority(origin)) return true;
          for (const std::string& o : absl::GetFlag(FLAGS_allowed_origins)) {
            if (o == origin) return true;
          }
          return false;
        });
    if (!f.ok()) return Fail(f.status());
    fox = *std::move(f);
  }
  absl::StatusOr<std::unique_ptr<web::HttpServer>> h =
      web::HttpServer::Start(http_host, http_port, absl::GetFlag(FLAGS_web_root), **client, *mirror,
                             absl::GetFlag(FLAGS_allow_remote));
  if (!h.ok()) return Fail(h.status());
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
  return 0;  // the teardown guard stops the feed, the servers and the mirror, in that order
}
