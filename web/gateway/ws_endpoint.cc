#include "web/gateway/ws_endpoint.h"

#include <chrono>
#include <map>
#include <thread>
#include <utility>
#include <websocketpp/config/asio_no_tls.hpp>
#include <websocketpp/server.hpp>

namespace frametree::web {

using WsServer = websocketpp::server<websocketpp::config::asio>;
using Handle = websocketpp::connection_hdl;

struct WsEndpoint::Impl {
  WsServer ws;
  Handlers handlers;
  std::string subprotocol;
  std::thread thread;
  int port = 0;
  // Endpoint thread only.
  ConnectionId next_id = 1;
  std::map<Handle, ConnectionId, std::owner_less<Handle>> ids;
  std::map<ConnectionId, Handle> handles;

  ConnectionId IdOf(Handle h) {
    auto it = ids.find(h);
    return it == ids.end() ? 0 : it->second;
  }
  void Closed(Handle h) {
    const ConnectionId id = IdOf(h);
    if (id == 0) return;
    ids.erase(h);
    handles.erase(id);
    if (handlers.on_close) handlers.on_close(id);
  }
};

WsEndpoint::WsEndpoint(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}

std::unique_ptr<WsEndpoint> WsEndpoint::Start(const std::string& host, int port,
                                              const std::string& subprotocol, Handlers handlers,
                                              std::string* error) {
  auto impl = std::make_unique<Impl>();
  impl->handlers = std::move(handlers);
  impl->subprotocol = subprotocol;
  Impl* self = impl.get();
  WsServer& ws = impl->ws;
  ws.clear_access_channels(websocketpp::log::alevel::all);
  ws.clear_error_channels(websocketpp::log::elevel::all);
  websocketpp::lib::error_code ec;
  ws.init_asio(ec);
  if (ec) {
    *error = ec.message();
    return nullptr;
  }
  ws.set_reuse_addr(true);
  // A client message is a subscribe or unsubscribe: a MiB is plenty (websocketpp's default
  // is 32 MiB per message).
  ws.set_max_message_size(kMaxMessageSize);
  ws.set_validate_handler([self](Handle h) {
    WsServer::connection_ptr con = self->ws.get_con_from_hdl(h);
    if (self->handlers.accept_origin && !self->handlers.accept_origin(con->get_origin())) {
      con->set_status(websocketpp::http::status_code::forbidden);
      con->set_body("frametree-web: the Origin '" + con->get_origin() +
                    "' is not loopback (see --allowed_origins)\n");
      return false;
    }
    for (const std::string& p : con->get_requested_subprotocols()) {
      if (p == self->subprotocol) {
        con->select_subprotocol(p);
        return true;
      }
    }
    con->set_status(websocketpp::http::status_code::bad_request);
    con->set_body("frametree-web: this port speaks the subprotocol " + self->subprotocol + "\n");
    return false;
  });
  ws.set_open_handler([self](Handle h) {
    const ConnectionId id = self->next_id++;
    self->ids[h] = id;
    self->handles[id] = h;
    if (self->handlers.on_open) self->handlers.on_open(id);
  });
  ws.set_close_handler([self](Handle h) { self->Closed(h); });
  ws.set_fail_handler([self](Handle h) { self->Closed(h); });
  ws.set_message_handler([self](Handle h, WsServer::message_ptr m) {
    const ConnectionId id = self->IdOf(h);
    if (id == 0) return;
    if (m->get_opcode() == websocketpp::frame::opcode::text) {
      if (self->handlers.on_text) self->handlers.on_text(id, m->get_payload());
    } else if (self->handlers.on_binary) {
      self->handlers.on_binary(id);
    }
  });
  asio::error_code aec;
  const asio::ip::address address = asio::ip::make_address(host, aec);
  if (aec) {
    *error = "'" + host + "' is not an IP address";
    return nullptr;
  }
  ws.listen(asio::ip::tcp::endpoint(address, static_cast<uint16_t>(port)), ec);
  if (ec) {
    *error = "cannot listen on " + host + ":" + std::to_string(port) + ": " + ec.message();
    return nullptr;
  }
  ws.start_accept(ec);
  if (ec) {
    *error = ec.message();
    return nullptr;
  }
  asio::error_code lec;
  impl->port = ws.get_local_endpoint(lec).port();
  impl->thread = std::thread([self] { self->ws.run(); });
  error->clear();
  return std::unique_ptr<WsEndpoint>(new WsEndpoint(std::move(impl)));
}

WsEndpoint::~WsEndpoint() {
  Impl* self = impl_.get();
  Post([self] {
    websocketpp::lib::error_code ec;
    self->ws.stop_listening(ec);
    for (auto& [id, h] : self->handles) {
      self->ws.close(h, websocketpp::close::status::going_away, "frametree-web stops", ec);
    }
  });
  // The loop ends once the closing handshakes are done; a peer that does not answer is cut
  // off after half a second.
  std::thread stopper([self] {
    std::this_thread::sleep_for(std::chrono::milliseconds(500));
    self->ws.stop();
  });
  self->thread.join();
  stopper.join();
}

int WsEndpoint::port() const { return impl_->port; }

void WsEndpoint::Post(std::function<void()> task) {
  asio::post(impl_->ws.get_io_service(), std::move(task));
}

void WsEndpoint::SendText(ConnectionId id, const std::string& text, std::size_t max_buffered) {
  Send(id, text, /*binary=*/false, max_buffered);
}

void WsEndpoint::SendBinary(ConnectionId id, const std::string& data, std::size_t max_buffered) {
  Send(id, data, /*binary=*/true, max_buffered);
}

void WsEndpoint::Send(ConnectionId id, const std::string& data, bool binary,
                      std::size_t max_buffered) {
  auto it = impl_->handles.find(id);
  if (it == impl_->handles.end()) return;
  websocketpp::lib::error_code ec;
  WsServer::connection_ptr con = impl_->ws.get_con_from_hdl(it->second, ec);
  if (ec) return;
  if (con->get_buffered_amount() > max_buffered) {
    con->close(websocketpp::close::status::policy_violation, "reader too slow", ec);
    return;
  }
  impl_->ws.send(it->second, data.data(), data.size(),
                 binary ? websocketpp::frame::opcode::binary : websocketpp::frame::opcode::text,
                 ec);
}

}  // namespace frametree::web
