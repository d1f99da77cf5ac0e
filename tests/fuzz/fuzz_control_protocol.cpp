// The control protocol (daemon/control_server.cpp, command_table.cpp, commands.cpp): the input is
// what one client writes to the control socket, lines and all. The daemon runs in this process
// as diminishd runs it (its real state machine and command handlers), with a camera spec and a
// DRM node that do not exist, so that its engine stays without camera and GPU and every request
// is answered by the handlers alone. Each input is one connection: written whole, then the
// client's side shut, then every reply read until the daemon closes the connection. A daemon that
// dies, or answers nothing within 20 s, is a finding.
#include <poll.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <thread>

#include "config/settings.h"
#include "daemon/daemon.h"
#include "daemon/option_checks.h"
#include "tests/fuzz/fuzz_support.h"

namespace fs = std::filesystem;
using namespace diminish;

namespace {

std::string g_socket;

int connectToDaemon() {
  sockaddr_un address{};
  address.sun_family = AF_UNIX;
  std::strncpy(address.sun_path, g_socket.c_str(), sizeof address.sun_path - 1);
  const int fd = socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
  if (fd < 0) return -1;
  if (connect(fd, reinterpret_cast<sockaddr*>(&address), sizeof address) != 0) {
    close(fd);
    return -1;
  }
  return fd;
}

[[noreturn]] void hang(const char* what) {
  std::fprintf(stderr, "fuzz_control_protocol: the daemon %s\n", what);
  std::abort();
}

}  // namespace

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  daemon::blockDaemonSignals();  // as diminishd's main does, before any thread
  const fs::path dir = fuzz::scratchDir();
  g_socket = (dir / "diminishd.sock").string();
  Settings settings = loadSettings("",
                                   {"store.state_dir=\"" + (dir / "state").string() + "\"",
                                    "daemon.socket=\"" + g_socket + "\"",
                                    "daemon.source=\"v4l2:/dev/diminish-fuzz-no-camera\"",
                                    "gpu.platform=\"gbm\"", "gpu.drm_node=\"/dev/dri/diminish-fuzz-no-gpu\"",
                                    "web.enabled=false"},  // the page has its own target (fuzz_web_request)
                                   daemon::daemonOptionChecks());
  // The daemon lives as long as the process (libFuzzer ends it with exit()).
  static daemon::Daemon* the_daemon = new daemon::Daemon(std::move(settings));
  std::thread([] {
    const int code = the_daemon->run();
    std::fprintf(stderr, "fuzz_control_protocol: diminishd returned %d\n", code);
    std::abort();
  }).detach();
  for (int i = 0; i < 2000; ++i) {
    if (const int fd = connectToDaemon(); fd >= 0) {
      close(fd);
      return 0;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  hang("did not open its control socket");
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const int fd = connectToDaemon();
  if (fd < 0) hang("refused a connection");
  size_t written = 0;
  bool shut = false;
  char buffer[65536];
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(20);
  for (;;) {
    if (written == size && !shut) {
      shutdown(fd, SHUT_WR);
      shut = true;
    }
    pollfd p{fd, short(POLLIN | (shut ? 0 : POLLOUT)), 0};
    if (poll(&p, 1, 100) < 0 && errno != EINTR) hang("poll failed");
    if (std::chrono::steady_clock::now() > deadline) hang("answered nothing for 20 s");
    if (p.revents & POLLIN) {
      const ssize_t n = read(fd, buffer, sizeof buffer);
      if (n == 0) break;  // the daemon closed the connection: every reply is in
      if (n < 0 && errno != EINTR && errno != EAGAIN) break;
    }
    if (!shut && (p.revents & POLLOUT)) {
      const ssize_t n = send(fd, data + written, size - written, MSG_NOSIGNAL | MSG_DONTWAIT);
      if (n > 0) written += size_t(n);
      else if (n < 0 && errno != EAGAIN && errno != EINTR) shut = true;  // the daemon closed first (a line too long)
    }
    if (p.revents & (POLLERR | POLLHUP) && !(p.revents & POLLIN)) break;
  }
  close(fd);
  return 0;
}
