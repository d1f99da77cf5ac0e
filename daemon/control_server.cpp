#include "daemon/control_server.h"

#include <cerrno>
#include <cstring>
#include <filesystem>
#include <iostream>
#include <stdexcept>
#include <vector>

#include <fcntl.h>
#include <grp.h>
#include <pwd.h>
#include <sys/epoll.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/un.h>
#include <unistd.h>

namespace diminish::daemon {

using nlohmann::json;

namespace {

std::runtime_error systemError(const std::string& what) { return std::runtime_error(what + ": " + std::strerror(errno)); }

sockaddr_un addressOf(const std::string& path) {
  sockaddr_un address{};
  address.sun_family = AF_UNIX;
  if (path.size() >= sizeof address.sun_path) throw std::runtime_error("socket path too long: " + path);
  std::memcpy(address.sun_path, path.c_str(), path.size() + 1);
  return address;
}

// Is something answering on `path`? (A daemon already running there.)
bool socketInUse(const std::string& path) {
  const int fd = ::socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
  if (fd < 0) return false;
  const sockaddr_un address = addressOf(path);
  const bool live = ::connect(fd, reinterpret_cast<const sockaddr*>(&address), sizeof address) == 0;
  ::close(fd);
  return live;
}

}  // namespace

ControlServer::ControlServer(EventLoop& loop, ServerLimits limits, RequestHandler handler, json version)
    : loop_(loop), limits_(limits), handler_(std::move(handler)), version_(std::move(version)) {}

ControlServer::~ControlServer() { closeAll(); }

void ControlServer::listen(const std::string& path, gid_t group) {
  namespace fs = std::filesystem;
  const fs::path parent = fs::path(path).parent_path();
  if (!parent.empty()) fs::create_directories(parent);
  struct stat st {};
  if (::lstat(path.c_str(), &st) == 0) {
    if (!S_ISSOCK(st.st_mode)) throw std::runtime_error(path + " exists and is not a socket");
    if (socketInUse(path)) throw std::runtime_error(path + ": another daemon is listening there");
    ::unlink(path.c_str());
  }
  const int fd = ::socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC | SOCK_NONBLOCK, 0);
  if (fd < 0) throw systemError("socket");
  const sockaddr_un address = addressOf(path);
  // Bind with a tight umask, then open it to the group: never a moment world-writable.
  const mode_t old_mask = ::umask(0117);
  const int bound = ::bind(fd, reinterpret_cast<const sockaddr*>(&address), sizeof address);
  ::umask(old_mask);
  if (bound != 0) {
    ::close(fd);
    throw systemError("bind " + path);
  }
  if (::chmod(path.c_str(), 0660) != 0 || (group != gid_t(-1) && ::chown(path.c_str(), uid_t(-1), group) != 0)) {
    ::close(fd);
    throw systemError("setting the mode or group of " + path);
  }
  if (::listen(fd, 16) != 0) {
    ::close(fd);
    throw systemError("listen " + path);
  }
  path_ = path;
  adopt(fd);
}

void ControlServer::adopt(int fd) {
  // A socket handed over by systemd is blocking: accept() drains until EAGAIN, so without
  // O_NONBLOCK the second accept4 would stall the whole event loop (signals included).
  const int flags = ::fcntl(fd, F_GETFL);
  if (flags < 0 || ::fcntl(fd, F_SETFL, flags | O_NONBLOCK) != 0) throw systemError("fcntl O_NONBLOCK on the listening socket");
  ::fcntl(fd, F_SETFD, FD_CLOEXEC);
  listen_fd_ = fd;
  loop_.add(fd, EPOLLIN, [this](uint32_t) { accept(); });
}

bool ControlServer::privileged(const Peer& peer) const {
  if (peer.uid == 0 || peer.uid == ::geteuid()) return true;
  if (privileged_group_ == gid_t(-1)) return false;
  if (peer.gid == privileged_group_) return true;
  // Supplementary groups of the peer's user.
  std::vector<char> buffer(16384);
  passwd pw{}, *found = nullptr;
  if (getpwuid_r(peer.uid, &pw, buffer.data(), buffer.size(), &found) != 0 || !found) return false;
  int count = 64;
  std::vector<gid_t> groups(static_cast<size_t>(count));
  if (getgrouplist(pw.pw_name, pw.pw_gid, groups.data(), &count) < 0) {
    groups.resize(size_t(count));
    if (getgrouplist(pw.pw_name, pw.pw_gid, groups.data(), &count) < 0) return false;
  }
  for (int i = 0; i < count; ++i)
    if (groups[size_t(i)] == privileged_group_) return true;
  return false;
}

void ControlServer::accept() {
  while (true) {
    const int fd = ::accept4(listen_fd_, nullptr, nullptr, SOCK_CLOEXEC | SOCK_NONBLOCK);
    if (fd < 0) {
      if (errno != EAGAIN && errno != EWOULDBLOCK && errno != EINTR)
        std::cerr << "diminishd: accept: " << std::strerror(errno) << "\n";
      return;
    }
    Peer peer;
    ucred cred{};
    socklen_t length = sizeof cred;
    if (::getsockopt(fd, SOL_SOCKET, SO_PEERCRED, &cred, &length) == 0) {
      peer.pid = cred.pid;
      peer.uid = cred.uid;
      peer.gid = cred.gid;
    }
    peer.may_change_state = privileged(peer);
    if (clients_.size() >= limits_.max_clients) {
      const std::string refusal =
          json{{"type", "error"}, {"error", "too many connections (" + std::to_string(limits_.max_clients) + ")"}}.dump() + "\n";
      [[maybe_unused]] auto ignored = ::send(fd, refusal.data(), refusal.size(), MSG_NOSIGNAL);
      ::close(fd);
      std::cerr << "diminishd: refused a connection from pid " << peer.pid << " uid " << peer.uid << ": too many clients\n";
      continue;
    }
    const uint64_t id = next_id_++;
    Client& client = clients_[id];
    client.fd = fd;
    client.peer = peer;
    by_fd_[fd] = id;
    loop_.add(fd, EPOLLIN | EPOLLRDHUP, [this, id](uint32_t events) { onClient(id, events); });
    std::cerr << "diminishd: client " << id << " connected: pid " << peer.pid << " uid " << peer.uid << " gid " << peer.gid
              << (peer.may_change_state ? " (may change state)" : " (read only)") << "\n";
    send(id, version_);
  }
}

void ControlServer::onClient(uint64_t id, uint32_t events) {
  auto it = clients_.find(id);
  if (it == clients_.end()) return;
  Client& client = it->second;
  if (events & EPOLLOUT) flush(id, client);
  if (clients_.find(id) == clients_.end()) return;
  if ((events & (EPOLLIN | EPOLLHUP | EPOLLRDHUP | EPOLLERR)) && !client.closing) {
    char buffer[65536];
    while (true) {
      const ssize_t n = ::recv(client.fd, buffer, sizeof buffer, 0);
      if (n > 0) {
        client.in.append(buffer, size_t(n));
        size_t start = 0;
        bool too_long = false;
        while (true) {
          const size_t newline = client.in.find('\n', start);
          // A line over the limit, complete or not, ends the connection: the lines behind it in
          // the same write are never taken for requests (their framing can no longer be trusted).
          if ((newline == std::string::npos ? client.in.size() : newline) - start > limits_.max_line_bytes) {
            too_long = true;
            break;
          }
          if (newline == std::string::npos) break;
          const std::string line = client.in.substr(start, newline - start);
          start = newline + 1;
          handleLine(id, client, line);
          if (clients_.find(id) == clients_.end() || client.closing) return;
        }
        if (too_long) {
          send(id, {{"id", nullptr}, {"ok", false},
                    {"error", "request line longer than " + std::to_string(limits_.max_line_bytes) + " bytes; closing"}});
          if (clients_.find(id) == clients_.end()) return;
          client.in.clear();
          client.closing = true;
          flush(id, client);
          return;
        }
        client.in.erase(0, start);
        continue;
      }
      if (n == 0) {
        drop(id, "disconnected");
        return;
      }
      if (errno == EAGAIN || errno == EWOULDBLOCK) break;
      if (errno == EINTR) continue;
      drop(id, std::string("read error: ") + std::strerror(errno));
      return;
    }
  }
}

void ControlServer::handleLine(uint64_t id, Client& client, const std::string& line) {
  if (line.find_first_not_of(" \t\r") == std::string::npos) return;  // blank lines are ignored
  json request;
  try {
    request = json::parse(line);
  } catch (const json::exception& e) {  // parse_error, and out_of_range for a number like 1e999
    send(id, {{"id", nullptr}, {"ok", false}, {"error", std::string("malformed JSON: ") + e.what()}});
    return;
  }
  json request_id = nullptr;
  if (request.is_object() && request.contains("id")) request_id = request["id"];
  if (!request_id.is_null() && !request_id.is_number_integer() && !request_id.is_string()) {
    send(id, {{"id", nullptr}, {"ok", false}, {"error", "'id' must be an integer or a string"}});
    return;
  }
  if (!request.is_object() || !request.contains("cmd") || !request["cmd"].is_string()) {
    send(id, {{"id", request_id}, {"ok", false}, {"error", "a request is an object with a string 'cmd'"}});
    return;
  }
  if (client.pending >= limits_.max_pending) {
    send(id, {{"id", request_id}, {"ok", false},
              {"error", "too many pending requests (" + std::to_string(limits_.max_pending) + ")"}});
    return;
  }
  ++client.pending;
  // Whatever one request throws is that request's error; it never reaches the event loop.
  try {
    handler_(id, client.peer, request_id, request);
  } catch (const std::exception& e) {
    replyError(id, request_id, request["cmd"].get<std::string>() + ": " + e.what());
  } catch (...) {
    replyError(id, request_id, request["cmd"].get<std::string>() + ": internal error");
  }
}

void ControlServer::reply(uint64_t id, const json& message) {
  auto it = clients_.find(id);
  if (it == clients_.end()) return;  // the client went away before its answer: nothing to do
  if (it->second.pending > 0) --it->second.pending;
  send(id, message);
}

void ControlServer::replyOk(uint64_t client, const json& id, json data) {
  reply(client, {{"id", id}, {"ok", true}, {"data", std::move(data)}});
}

void ControlServer::replyError(uint64_t client, const json& id, const std::string& error) {
  reply(client, {{"id", id}, {"ok", false}, {"error", error}});
}

void ControlServer::setSubscribed(uint64_t client, bool subscribed) {
  auto it = clients_.find(client);
  if (it != clients_.end()) it->second.subscribed = subscribed;
}

void ControlServer::broadcast(const json& event) {
  std::vector<uint64_t> ids;
  for (const auto& [id, client] : clients_)
    if (client.subscribed && !client.closing) ids.push_back(id);
  for (uint64_t id : ids) send(id, event);
}

void ControlServer::send(uint64_t id, const json& message) {
  auto it = clients_.find(id);
  if (it == clients_.end()) return;
  Client& client = it->second;
  client.out += message.dump(-1, ' ', false, json::error_handler_t::replace);
  client.out += '\n';
  if (client.out.size() > limits_.max_output_bytes) {
    drop(id, "not reading its replies");
    return;
  }
  flush(id, client);
}

void ControlServer::flush(uint64_t id, Client& client) {
  while (!client.out.empty()) {
    const ssize_t n = ::send(client.fd, client.out.data(), client.out.size(), MSG_NOSIGNAL);
    if (n > 0) {
      client.out.erase(0, size_t(n));
      continue;
    }
    if (n < 0 && errno == EINTR) continue;
    if (n < 0 && (errno == EAGAIN || errno == EWOULDBLOCK)) {
      loop_.modify(client.fd, EPOLLIN | EPOLLRDHUP | EPOLLOUT);
      return;
    }
    drop(id, "write failed");
    return;
  }
  if (client.closing) {
    drop(id, "closed by the daemon");
    return;
  }
  loop_.modify(client.fd, EPOLLIN | EPOLLRDHUP);
}

void ControlServer::drop(uint64_t id, const std::string& why) {
  auto it = clients_.find(id);
  if (it == clients_.end()) return;
  const int fd = it->second.fd;
  loop_.remove(fd);
  ::close(fd);
  by_fd_.erase(fd);
  clients_.erase(it);
  std::cerr << "diminishd: client " << id << " " << why << "\n";
}

void ControlServer::closeAll() {
  std::vector<uint64_t> ids;
  for (const auto& [id, client] : clients_) ids.push_back(id);
  for (uint64_t id : ids) drop(id, "closed at exit");
  if (listen_fd_ >= 0) {
    loop_.remove(listen_fd_);
    ::close(listen_fd_);
    listen_fd_ = -1;
  }
  if (!path_.empty()) {
    ::unlink(path_.c_str());
    path_.clear();
  }
}

}  // namespace diminish::daemon
