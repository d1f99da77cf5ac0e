// The control socket: a Unix stream socket speaking newline-delimited JSON (docs/protocol.md).
// It owns the listening socket and the connections (all on the event loop), frames lines,
// enforces the limits (connections, line length, pending requests per client), records each
// client's peer credentials, and hands every well-formed request to the daemon. Anything wrong
// with one client's input is answered or ends that connection, and touches no other client.
#pragma once

#include <cstdint>
#include <functional>
#include <map>
#include <string>

#include <sys/types.h>

#include <nlohmann/json.hpp>

#include "daemon/event_loop.h"

namespace diminish::daemon {

struct Peer {
  pid_t pid = 0;
  uid_t uid = 0;
  gid_t gid = 0;
  bool may_change_state = false;  // root, the daemon's own user, or a member of the configured group
};

struct ServerLimits {
  size_t max_clients = 16;
  size_t max_line_bytes = 65536;
  size_t max_pending = 8;
  size_t max_output_bytes = 8 << 20;  // a client that reads nothing back is dropped beyond this
};

class ControlServer {
 public:
  // `request` is an object with a string "cmd"; `id` is its "id" (null when absent).
  using RequestHandler = std::function<void(uint64_t client, const Peer& peer, const nlohmann::json& id,
                                            const nlohmann::json& request)>;
  ControlServer(EventLoop& loop, ServerLimits limits, RequestHandler handler, nlohmann::json version);
  ~ControlServer();

  // Binds `path` (a stale socket file is replaced, a live one is an error), mode 0660, group
  // `group` (-1: leave it). Throws std::runtime_error.
  void listen(const std::string& path, gid_t group);
  // Takes over a listening socket passed by systemd (socket activation).
  void adopt(int fd);
  // The group whose members may change state (besides root and the daemon's user); -1: none.
  void setPrivilegedGroup(gid_t group) { privileged_group_ = group; }

  // The reply to a request handed to the handler: {"id": id, "ok": true, "data": data}.
  void replyOk(uint64_t client, const nlohmann::json& id, nlohmann::json data = nlohmann::json::object());
  void replyError(uint64_t client, const nlohmann::json& id, const std::string& error);
  void setSubscribed(uint64_t client, bool subscribed);
  // Sends an event object ({"type": ...}) to every subscriber.
  void broadcast(const nlohmann::json& event);
  size_t clientCount() const { return clients_.size(); }
  void closeAll();

 private:
  struct Client {
    int fd = -1;
    Peer peer;
    std::string in, out;
    size_t pending = 0;
    bool subscribed = false;
    bool closing = false;  // flush `out`, then close
  };
  void accept();
  void onClient(uint64_t id, uint32_t events);
  void handleLine(uint64_t id, Client& client, const std::string& line);
  void send(uint64_t id, const nlohmann::json& message);
  void flush(uint64_t id, Client& client);
  void drop(uint64_t id, const std::string& why);
  void reply(uint64_t client, const nlohmann::json& message);
  bool privileged(const Peer& peer) const;

  EventLoop& loop_;
  ServerLimits limits_;
  RequestHandler handler_;
  nlohmann::json version_;
  int listen_fd_ = -1;
  std::string path_;  // unlinked at exit when we made it
  gid_t privileged_group_ = gid_t(-1);
  uint64_t next_id_ = 1;
  std::map<uint64_t, Client> clients_;
  std::map<int, uint64_t> by_fd_;
};

}  // namespace diminish::daemon
