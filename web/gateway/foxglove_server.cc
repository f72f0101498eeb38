#include "web/gateway/foxglove_server.h"

#include <cstdint>
#include <cstdio>
#include <map>
#include <nlohmann/json.hpp>
#include <set>
#include <string>
#include <thread>
#include <unordered_map>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "web/gateway/json_out.h"
#include "web/gateway/ws_endpoint.h"

namespace frametree::web {
namespace {

using nlohmann::json;
using ConnectionId = WsEndpoint::ConnectionId;

constexpr const char* kSubprotocol = "foxglove.websocket.v1";
constexpr uint32_t kTfChannel = 1;
// A connection that lets this much go unsent is too slow for the tree's rate: it is closed
// rather than let the gateway's memory grow.
constexpr std::size_t kMaxBuffered = 32u << 20;
// Subscriptions of one connection (the channel is one; a client needs a few).
constexpr std::size_t kMaxSubscriptions = 64;

// Message Data (opcode 0x01): subscription id (uint32) and a timestamp (uint64, ns), little
// endian, then the payload.
std::string MessageData(uint32_t subscription, uint64_t time_ns, const std::string& payload) {
  std::string out;
  out.reserve(13 + payload.size());
  out.push_back(static_cast<char>(0x01));
  for (int i = 0; i < 4; ++i) out.push_back(static_cast<char>((subscription >> (8 * i)) & 0xff));
  for (int i = 0; i < 8; ++i) out.push_back(static_cast<char>((time_ns >> (8 * i)) & 0xff));
  out += payload;
  return out;
}

std::string TransformsPayload(const std::vector<std::pair<std::string, Edge>>& edges) {
  json transforms = json::array();
  for (const auto& [child, e] : edges) {
    transforms.push_back(FoxgloveTransform(e.parent, child, e.stamp_ns, e.X_PC));
  }
  return json{{"transforms", std::move(transforms)}}.dump();
}

}  // namespace

struct FoxgloveServer::Impl {
  std::unique_ptr<WsEndpoint> ws;
  // Endpoint thread only: each connection's subscriptions of /tf, and every edge as the
  // deltas broadcast so far left it (what a new subscription starts from: in the order of the
  // deltas, so that no delta still queued can overwrite a newer edge it was sent).
  std::map<ConnectionId, std::set<uint32_t>> subscriptions;
  std::map<std::string, Edge> edges;
  bool have_tree = false;  // a delta (the mirror's first copy) was broadcast
  std::string session_id;

  void SendStatus(ConnectionId c, int level, const std::string& message) {
    ws->SendText(c, json{{"op", "status"}, {"level", level}, {"message", message}}.dump(),
                 kMaxBuffered);
  }

  void OnOpen(ConnectionId c) {
    subscriptions[c];
    ws->SendText(c,
                 json{{"op", "serverInfo"},
                      {"name", "frametree-web"},
                      {"capabilities", json::array()},
                      {"sessionId", session_id}}
                     .dump(),
                 kMaxBuffered);
    ws->SendText(c,
                 json{{"op", "advertise"},
                      {"channels", json::array({{{"id", kTfChannel},
                                                 {"topic", "/tf"},
                                                 {"encoding", "json"},
                                                 {"schemaName", "foxglove.FrameTransforms"},
                                                 {"schemaEncoding", "jsonschema"},
                                                 {"schema", FrameTransformsJsonSchema()}}})}}
                     .dump(),
                 kMaxBuffered);
  }

  // At most one status answers a client message (the first problem in it), so that a client
  // cannot make the gateway queue more than it sent.
  void OnText(ConnectionId c, const std::string& text) {
    json j = json::parse(text, nullptr, false);
    if (!j.is_object() || !j.contains("op") || !j["op"].is_string()) {
      SendStatus(c, 2, "a JSON object with a string field \"op\" was expected");
      return;
    }
    const std::string op = j["op"];
    std::set<uint32_t>& subs = subscriptions[c];
    int problem_level = 0;
    std::string problem;
    auto note = [&](int level, std::string message) {
      if (problem.empty()) problem_level = level, problem = std::move(message);
    };
    if (op == "subscribe") {
      if (!j.contains("subscriptions") || !j["subscriptions"].is_array()) {
        SendStatus(c, 2, "subscribe: the field \"subscriptions\" must be an array");
        return;
      }
      for (const json& s : j["subscriptions"]) {
        if (!s.is_object() || !s.contains("id") || !s["id"].is_number_unsigned() ||
            !s.contains("channelId") || !s["channelId"].is_number_unsigned() ||
            s["id"].get<uint64_t>() > UINT32_MAX) {
          note(2, "subscribe: each subscription needs an id (uint32) and a channelId");
          continue;
        }
        const uint32_t id = s["id"].get<uint32_t>();
        const uint64_t channel = s["channelId"].get<uint64_t>();
        if (channel != kTfChannel) {
          note(1, absl::StrCat("subscribe: no channel ", channel, " (only 1, /tf)"));
          continue;
        }
        if (subs.count(id) != 0) {
          note(1, absl::StrCat("subscribe: subscription id ", id, " is in use"));
          continue;
        }
        if (subs.size() >= kMaxSubscriptions) {
          note(2, absl::StrCat("subscribe: at most ", kMaxSubscriptions,
                               " subscriptions per connection"));
          continue;
        }
        subs.insert(id);
        // The current tree first, so that the subscriber holds every edge; before the mirror's
        // first copy reached this server there is none yet, and the first delta (every edge)
        // is this subscription's first message.
        if (!have_tree) continue;
        const uint64_t now = static_cast<uint64_t>(absl::ToUnixNanos(absl::Now()));
        const std::vector<std::pair<std::string, Edge>> all(edges.begin(), edges.end());
        ws->SendBinary(c, MessageData(id, now, TransformsPayload(all)), kMaxBuffered);
      }
    } else if (op == "unsubscribe") {
      if (!j.contains("subscriptionIds") || !j["subscriptionIds"].is_array()) {
        SendStatus(c, 2, "unsubscribe: the field \"subscriptionIds\" must be an array");
        return;
      }
      for (const json& id : j["subscriptionIds"]) {
        if (id.is_number_unsigned() && id.get<uint64_t>() <= UINT32_MAX) {
          subs.erase(id.get<uint32_t>());
        }
      }
    } else {
      note(1, absl::StrCat("unsupported op '", op, "' (subscribe and unsubscribe are)"));
    }
    if (!problem.empty()) SendStatus(c, problem_level, problem);
  }

  // Endpoint thread: one message per delta to every subscription.
  void Broadcast(const std::shared_ptr<const Delta>& delta) {
    have_tree = true;
    for (const auto& [child, edge] : delta->changed) edges[child] = edge;
    for (const std::string& child : delta->removed) edges.erase(child);
    if (delta->changed.empty()) return;  // FrameTransforms cannot say "removed"
    const std::string payload = TransformsPayload(delta->changed);
    for (auto& [c, subs] : subscriptions) {
      for (uint32_t id : subs) {
        ws->SendBinary(c, MessageData(id, static_cast<uint64_t>(delta->commit_time_ns), payload),
                       kMaxBuffered);
      }
    }
  }
};

FoxgloveServer::FoxgloveServer(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}

absl::StatusOr<std::unique_ptr<FoxgloveServer>> FoxgloveServer::Start(
    const std::string& host, int port, std::function<bool(const std::string&)> accept_origin) {
  auto impl = std::make_unique<Impl>();
  impl->session_id = absl::StrCat(absl::ToUnixNanos(absl::Now()));
  Impl* self = impl.get();
  WsEndpoint::Handlers handlers;
  handlers.on_open = [self](ConnectionId c) { self->OnOpen(c); };
  handlers.on_text = [self](ConnectionId c, const std::string& t) { self->OnText(c, t); };
  handlers.on_binary = [self](ConnectionId c) {
    self->SendStatus(c, 2, "binary client messages are not supported (no clientPublish)");
  };
  handlers.on_close = [self](ConnectionId c) { self->subscriptions.erase(c); };
  handlers.accept_origin = std::move(accept_origin);
  std::string error;
  impl->ws = WsEndpoint::Start(host, port, kSubprotocol, std::move(handlers), &error);
  if (impl->ws == nullptr)
    return absl::UnavailableError(absl::StrCat("--foxglove_listen: ", error));
  return std::unique_ptr<FoxgloveServer>(new FoxgloveServer(std::move(impl)));
}

FoxgloveServer::~FoxgloveServer() { impl_->ws.reset(); }

int FoxgloveServer::port() const { return impl_->ws->port(); }

void FoxgloveServer::Publish(std::shared_ptr<const Delta> delta) {
  Impl* self = impl_.get();
  self->ws->Post([self, delta = std::move(delta)] { self->Broadcast(delta); });
}

}  // namespace frametree::web
