#include "web/gateway/http_server.h"

#include <httplib.h>

#include <atomic>
#include <chrono>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "web/gateway/json_out.h"
#include "web/gateway/upstream.h"

namespace frametree::web {
namespace {

using nlohmann::json;

// Threads for requests: every open event stream holds one (a page holds two), so that at most
// kMaxStreams are open at once (more are answered 503) and the rest serve requests.
constexpr int kHttpThreads = 64;
constexpr int kMaxStreams = 16;
// How often an idle event stream gets a comment line (keeps proxies and the browser's
// EventSource from thinking it dead, and finds a closed one).
constexpr std::chrono::milliseconds kStreamIdle(1000);

void SendJson(httplib::Response& res, const json& j, int status = 200) {
  res.status = status;
  res.set_header("Cache-Control", "no-store");
  res.set_content(j.dump(), "application/json");
}

int HttpStatusOf(const absl::Status& s) {
  switch (s.code()) {
    case absl::StatusCode::kInvalidArgument:
      return 400;
    case absl::StatusCode::kNotFound:
      return 404;
    case absl::StatusCode::kFailedPrecondition:
    case absl::StatusCode::kOutOfRange:
      return 409;
    case absl::StatusCode::kPermissionDenied:
      return 403;
    case absl::StatusCode::kUnauthenticated:
      return 401;
    case absl::StatusCode::kUnavailable:
    case absl::StatusCode::kDeadlineExceeded:
      return 503;
    default:
      return 500;
  }
}

void SendError(httplib::Response& res, const absl::Status& s) {
  SendJson(res, {{"error", ErrorJson(s)}}, HttpStatusOf(s));
}

// ?time=NS (absent: latest) and ?revision=R (absent: the newest).
absl::Status ReadTime(const httplib::Request& req, LookupTime* time, int64_t* revision) {
  *time = LookupTime::Latest();
  *revision = 0;
  if (req.has_param("time") && !req.get_param_value("time").empty()) {
    int64_t t = 0;
    if (!absl::SimpleAtoi(req.get_param_value("time"), &t)) {
      return absl::InvalidArgumentError("time: nanoseconds since the Unix epoch expected");
    }
    *time = LookupTime::At(t);
  }
  if (req.has_param("revision") && !req.get_param_value("revision").empty()) {
    if (!absl::SimpleAtoi(req.get_param_value("revision"), revision) || *revision < 0) {
      return absl::InvalidArgumentError("revision: a revision number expected");
    }
  }
  return absl::OkStatus();
}

// With ?clamp=history, a time before the oldest sample of the tree (at `revision`) reads at the
// oldest, one after the newest at the newest: the page's time slider sends its ends as
// doubles, which cannot hold every nanosecond near 1.7e18.
absl::Status ClampToHistory(const httplib::Request& req, const Mirror& mirror, int64_t revision,
                            LookupTime* time) {
  if (time->mode != LookupTime::Mode::kAt || !req.has_param("clamp")) return absl::OkStatus();
  if (req.get_param_value("clamp") != "history") {
    return absl::InvalidArgumentError("clamp: 'history' expected");
  }
  absl::StatusOr<FrameList> list = mirror.ListFrames("", revision);
  if (!list.ok()) return list.status();
  std::optional<TimeNs> lo, hi;
  for (const FrameInfo& f : list->frames) {
    if (f.oldest_stamp_ns && (!lo || *f.oldest_stamp_ns < *lo)) lo = f.oldest_stamp_ns;
    if (f.newest_stamp_ns && (!hi || *f.newest_stamp_ns > *hi)) hi = f.newest_stamp_ns;
  }
  if (lo && time->time_ns < *lo) time->time_ns = *lo;
  if (hi && time->time_ns > *hi) time->time_ns = *hi;
  return absl::OkStatus();
}

json TimeJson(const LookupTime& t) {
  return t.mode == LookupTime::Mode::kAt ? json(t.time_ns) : json();
}

// Server-Sent Events: one "data:" line per event; a comment when idle. Ends (false) when the
// peer has gone.
bool WriteEvents(httplib::DataSink& sink, const std::vector<std::string>& events, bool lost) {
  std::string out;
  if (lost) out += "data: {\"type\":\"lost\"}\n\n";
  for (const std::string& e : events) absl::StrAppend(&out, "data: ", e, "\n\n");
  if (out.empty()) out = ": idle\n\n";
  return sink.write(out.data(), out.size());
}

// One open event stream counted in `open`: taken before the stream starts, given back when the
// response (which holds it) is destroyed.
struct StreamSlot {
  explicit StreamSlot(std::atomic<int>* o) : open(o) {}
  StreamSlot(const StreamSlot&) = delete;
  StreamSlot& operator=(const StreamSlot&) = delete;
  ~StreamSlot() { open->fetch_sub(1); }
  std::atomic<int>* open;
};
std::shared_ptr<StreamSlot> TakeStreamSlot(std::atomic<int>* open) {
  if (open->fetch_add(1) >= kMaxStreams) {
    open->fetch_sub(1);
    return nullptr;
  }
  return std::make_shared<StreamSlot>(open);
}
absl::Status TooManyStreams() {
  return absl::UnavailableError(
      absl::StrCat("too many open event streams (at most ", kMaxStreams, "); close one"));
}

void StartStream(httplib::Response& res, std::shared_ptr<EventQueue> queue,
                 std::shared_ptr<StreamSlot> slot, std::shared_ptr<void> keep,
                 const std::atomic<bool>* stopping) {
  res.set_header("Cache-Control", "no-store");
  res.set_header("X-Accel-Buffering", "no");
  res.set_chunked_content_provider(
      "text/event-stream", [queue, slot, keep, stopping](size_t, httplib::DataSink& sink) {
        if (stopping->load()) return false;
        bool lost = false;
        std::vector<std::string> events = queue->Pop(kStreamIdle, &lost);
        return WriteEvents(sink, events, lost);
      });
}

}  // namespace

struct HttpServer::Impl {
  httplib::Server http;
  Client* client = nullptr;
  const Mirror* mirror = nullptr;
  EventHub events;
  std::thread thread;
  int port = 0;
  std::atomic<bool> stopping{false};
  std::atomic<int> open_streams{0};

  bool Routes(const std::string& web_root);
  void Tree(const httplib::Request& req, httplib::Response& res);
  void Poses(const httplib::Request& req, httplib::Response& res);
  void Lookup(const httplib::Request& req, httplib::Response& res);
  void Watch(const httplib::Request& req, httplib::Response& res);
};

// False when `web_root` is not a directory.
bool HttpServer::Impl::Routes(const std::string& web_root) {
  if (!web_root.empty() && !http.set_mount_point("/", web_root)) return false;
  http.Get("/api/status", [this](const httplib::Request&, httplib::Response& res) {
    SendJson(res, {{"status", StatusJson(mirror->status())},
                   {"now_ns", absl::ToUnixNanos(absl::Now())}});
  });
  http.Get("/api/tree", [this](const httplib::Request& q, httplib::Response& r) { Tree(q, r); });
  http.Get("/api/poses", [this](const httplib::Request& q, httplib::Response& r) { Poses(q, r); });
  http.Get("/api/lookup",
           [this](const httplib::Request& q, httplib::Response& r) { Lookup(q, r); });
  http.Get("/api/watch", [this](const httplib::Request& q, httplib::Response& r) { Watch(q, r); });
  http.Get("/api/events", [this](const httplib::Request&, httplib::Response& res) {
    std::shared_ptr<StreamSlot> slot = TakeStreamSlot(&open_streams);
    if (slot == nullptr) return SendError(res, TooManyStreams());
    std::shared_ptr<EventQueue> queue = events.Subscribe();
    // The stream starts with the status, so that the page knows at once where things stand.
    queue->Push(json{{"type", "status"}, {"status", StatusJson(mirror->status())}}.dump());
    StartStream(res, queue, std::move(slot), nullptr, &stopping);
  });
  return true;
}

// GET /api/tree[?root=F][&revision=R]: every frame (of F's subtree), parents first.
void HttpServer::Impl::Tree(const httplib::Request& req, httplib::Response& res) {
  LookupTime time;
  int64_t revision = 0;
  if (absl::Status s = ReadTime(req, &time, &revision); !s.ok()) return SendError(res, s);
  const std::string root = req.has_param("root") ? req.get_param_value("root") : "";
  absl::StatusOr<FrameList> list = mirror->ListFrames(root, revision);
  if (!list.ok()) return SendError(res, list.status());
  json frames = json::array();
  for (const FrameInfo& f : list->frames) frames.push_back(PageFrame(f));
  SendJson(res, {{"revision", list->revision},
                 {"root", root},
                 {"now_ns", absl::ToUnixNanos(absl::Now())},
                 {"status", StatusJson(mirror->status())},
                 {"frames", std::move(frames)}});
}

// GET /api/poses?fixed=F[&time=NS][&revision=R]: X_F_frame of every frame, one snapshot; a
// frame the lookup fails for (another tree, no sample at `time`) carries its error.
void HttpServer::Impl::Poses(const httplib::Request& req, httplib::Response& res) {
  LookupTime time;
  int64_t revision = 0;
  if (absl::Status s = ReadTime(req, &time, &revision); !s.ok()) return SendError(res, s);
  if (absl::Status s = ClampToHistory(req, *mirror, revision, &time); !s.ok()) {
    return SendError(res, s);
  }
  const std::string fixed = req.get_param_value("fixed");
  if (fixed.empty()) return SendError(res, absl::InvalidArgumentError("fixed: a frame expected"));
  absl::StatusOr<FrameList> list = mirror->ListFrames("", revision);
  if (!list.ok()) return SendError(res, list.status());
  std::vector<LookupQuery> queries;
  queries.reserve(list->frames.size());
  for (const FrameInfo& f : list->frames) queries.push_back(LookupQuery::Of(fixed, f.name, time));
  absl::StatusOr<LookupBatchResult> batch = mirror->LookupBatch(queries, list->revision);
  if (!batch.ok()) return SendError(res, batch.status());
  json poses = json::array();
  for (std::size_t i = 0; i < queries.size(); ++i) {
    json p = {{"frame", queries[i].source}};
    const absl::StatusOr<LookupResult>& r = batch->results[i];
    if (r.ok()) {
      const RigidTransform X = r->X_TS.Canonicalized();
      const Quaternion q = X.rotation();
      const Vector3 t = X.translation();
      p["translation"] = {t.x, t.y, t.z};
      p["quaternion"] = {{"w", q.w()}, {"x", q.x()}, {"y", q.y()}, {"z", q.z()}};
    } else {
      p["error"] = ErrorJson(r.status());
    }
    poses.push_back(std::move(p));
  }
  SendJson(res, {{"revision", batch->revision},
                 {"fixed", fixed},
                 {"time", TimeJson(time)},
                 {"poses", std::move(poses)}});
}

// GET /api/lookup?target=A&source=B[&time=NS][&revision=R]: X_AB as `frametree lookup --json`.
void HttpServer::Impl::Lookup(const httplib::Request& req, httplib::Response& res) {
  LookupTime time;
  int64_t revision = 0;
  if (absl::Status s = ReadTime(req, &time, &revision); !s.ok()) return SendError(res, s);
  if (absl::Status s = ClampToHistory(req, *mirror, revision, &time); !s.ok()) {
    return SendError(res, s);
  }
  LookupQuery query =
      LookupQuery::Of(req.get_param_value("target"), req.get_param_value("source"), time);
  absl::StatusOr<LookupResult> r = mirror->Lookup(query, revision);
  if (!r.ok()) return SendError(res, r.status());
  json j = TransformReadout(r->X_TS);
  j["target"] = query.target;
  j["source"] = query.source;
  j["revision"] = r->revision;
  j["time_ns"] = r->time_ns ? json(*r->time_ns) : json();
  SendJson(res, j);
}

// GET /api/watch?target=A&source=B: an event stream of X_AB, one event per change
// (Client::WatchTransform against the server), each a readout or the lookup's error.
void HttpServer::Impl::Watch(const httplib::Request& req, httplib::Response& res) {
  const std::string target = req.get_param_value("target"), source = req.get_param_value("source");
  if (target.empty() || source.empty()) {
    return SendError(res, absl::InvalidArgumentError("target and source: frames expected"));
  }
  std::shared_ptr<StreamSlot> slot = TakeStreamSlot(&open_streams);
  if (slot == nullptr) return SendError(res, TooManyStreams());
  auto queue = std::make_shared<EventQueue>(64);
  WatchTransformOptions options;
  options.watch.on_disconnect = [queue](const absl::Status& s) {
    queue->Push(json{{"type", "disconnected"}, {"error", ErrorJson(s)}}.dump());
  };
  std::shared_ptr<frametree::Watch> watch = client->WatchTransform(
      target, source, options, [queue, target, source](const TransformEvent& e) {
        json j = {{"type", "transform"},
                  {"target", target},
                  {"source", source},
                  {"revision", e.revision}};
        if (e.value.ok()) {
          j["value"] = TransformReadout(e.value->X_TS);
          j["time_ns"] = e.value->time_ns ? json(*e.value->time_ns) : json();
        } else {
          j["error"] = ErrorJson(e.value.status());
        }
        queue->Push(j.dump());
        return true;
      });
  // The stream holds the watch: it is cancelled when the page closes the stream.
  StartStream(res, queue, std::move(slot), watch, &stopping);
}

HttpServer::HttpServer(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}

absl::StatusOr<std::unique_ptr<HttpServer>> HttpServer::Start(const std::string& host, int port,
                                                              const std::string& web_root,
                                                              Client& client, const Mirror& mirror,
                                                              bool allow_remote) {
  auto impl = std::make_unique<Impl>();
  if (!allow_remote) {
    impl->http.set_pre_routing_handler([](const httplib::Request& req, httplib::Response& res) {
      const std::string host = req.get_header_value("Host");
      if (host.empty() || IsLoopbackAuthority(host))
        return httplib::Server::HandlerResponse::Unhandled;
      SendError(res, absl::PermissionDeniedError(
                         absl::StrCat("Host '", host,
                                      "' is not this machine (frametree-web runs without "
                                      "--allow_remote)")));
      return httplib::Server::HandlerResponse::Handled;
    });
  }
  impl->client = &client;
  impl->mirror = &mirror;
  impl->http.new_task_queue = [] { return new httplib::ThreadPool(kHttpThreads); };
  // SO_REUSEADDR only: httplib's default, SO_REUSEPORT, lets a second gateway bind a port in
  // use and share its requests instead of failing.
  impl->http.set_socket_options([](socket_t sock) {
    int yes = 1;
    setsockopt(sock, SOL_SOCKET, SO_REUSEADDR, &yes, sizeof(yes));
  });
  if (!impl->Routes(web_root)) {
    return absl::InvalidArgumentError(
        absl::StrCat("--web_root: '", web_root, "' is not a directory (the page's files)"));
  }
  if (port == 0) {
    impl->port = impl->http.bind_to_any_port(host);
    if (impl->port < 0) {
      return absl::UnavailableError(absl::StrCat("--http_listen: cannot listen on ", host));
    }
  } else {
    if (!impl->http.bind_to_port(host, port)) {
      return absl::UnavailableError(
          absl::StrCat("--http_listen: cannot listen on ", host, ":", port));
    }
    impl->port = port;
  }
  Impl* self = impl.get();
  impl->thread = std::thread([self] { self->http.listen_after_bind(); });
  return std::unique_ptr<HttpServer>(new HttpServer(std::move(impl)));
}

HttpServer::~HttpServer() {
  impl_->stopping = true;
  impl_->http.stop();
  impl_->thread.join();
}

int HttpServer::port() const { return impl_->port; }

void HttpServer::Publish(std::shared_ptr<const Delta> delta) {
  json changed = json::array(), removed = json::array();
  for (const auto& [name, edge] : delta->changed) changed.push_back(name);
  for (const std::string& name : delta->removed) removed.push_back(name);
  impl_->events.Broadcast(json{
      {"type", "revision"},
      {"revision", delta->revision},
      {"commit_time_ns", delta->commit_time_ns},
      {"changed", std::move(changed)},
      {"removed",
       std::move(removed)}}.dump());
}

void HttpServer::PublishStatus() {
  impl_->events.Broadcast(
      json{{"type", "status"}, {"status", StatusJson(impl_->mirror->status())}}.dump());
}

}  // namespace frametree::web
