// The daemon's side of the setup page (docs/web.md): the server started from [web], and the hooks
// it calls from its own threads. A command from the page runs on the event loop like a socket
// client's (runCommand: the same table, checks and handlers); the HTTP thread waits for its reply.
#include <sys/stat.h>

#include <cstring>
#include <fstream>
#include <future>
#include <sstream>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "algo/model/model_store.h"
#include "daemon/daemon.h"

namespace diminish::daemon {

using nlohmann::json;

namespace {

// The credential: the first line of `path`, a regular file readable by its owner only.
std::string readToken(const std::string& path) {
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0) throw std::runtime_error("web.token_file " + path + ": " + std::strerror(errno));
  if (!S_ISREG(st.st_mode)) throw std::runtime_error("web.token_file " + path + " is not a regular file");
  if (st.st_mode & (S_IRWXG | S_IRWXO))
    throw std::runtime_error("web.token_file " + path + " may be read by others (chmod 600 it)");
  std::ifstream in(path);
  std::string token;
  std::getline(in, token);
  while (!token.empty() && (token.back() == '\r' || token.back() == ' ')) token.pop_back();
  if (token.size() < 12) throw std::runtime_error("web.token_file " + path + ": the credential must be at least 12 characters");
  return token;
}

std::optional<std::string> readFile(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return std::nullopt;
  std::ostringstream bytes;
  bytes << in.rdbuf();
  return bytes.str();
}

}  // namespace

void Daemon::startWeb() {
  const WebConfig& c = settings_.web;
  web_status_ = {{"enabled", c.enabled}, {"listen", c.listen}};
  if (!c.enabled) return;
  try {
    const std::string token = c.token_file.empty() ? std::string() : readToken(c.token_file);
    WebLimits limits;
    limits.max_connections = unsigned(c.max_connections);
    limits.max_per_client = std::max(2u, unsigned(c.max_connections) / 2);
    WebServer::Hooks hooks;
    hooks.command = [this](const json& request) { return webCommand(request); };
    hooks.log_lines = [] { return recentLogLines(); };
    hooks.thumbnail = [this](const std::string& name) { return modelThumbnail(name); };
    hooks.snapshot = [this](const std::string& file) { return snapshotFile(file); };
    web_ = std::make_unique<WebServer>(limits, std::move(hooks), *preview_, token);
    web_->start(c.listen);
    web_status_["url"] = web_->url();
    web_status_["credential"] = !token.empty();
    logLine("setup page " + web_->url() + (token.empty() ? " (loopback, no credential)" : " (credential required)"));
  } catch (const std::exception& e) {
    web_.reset();
    web_status_["error"] = e.what();
    logLine(std::string("setup page not served: ") + e.what());
  }
}

json Daemon::webStatus() const {
  json s = web_status_;
  if (web_) {
    s["streams"] = web_->streams();
    s["refused"] = web_->requestsRefused();
  }
  return s;
}

json Daemon::webCommand(const json& request) {
  auto promise = std::make_shared<std::promise<json>>();
  auto answered = std::make_shared<std::atomic<bool>>(false);
  std::future<json> reply = promise->get_future();
  auto answer = [promise, answered](json value) {
    if (!answered->exchange(true)) promise->set_value(std::move(value));
  };
  loop_.post([this, request, answer] {
    Peer page;
    page.may_change_state = true;  // the server checked the credential (or serves loopback only)
    try {
      runCommand(page, request,
                 {[answer](json data) { answer({{"ok", true}, {"data", std::move(data)}}); },
                  [answer](const std::string& error) { answer({{"ok", false}, {"error", error}}); }},
                 0);
    } catch (const std::exception& e) {
      answer({{"ok", false}, {"error", e.what()}});
    }
  });
  // In slices, so that a daemon stopping does not leave the HTTP thread waiting.
  for (int waited_ms = 0; waited_ms < 600000; waited_ms += 100) {
    if (reply.wait_for(std::chrono::milliseconds(100)) == std::future_status::ready) {
      try {
        return reply.get();
      } catch (const std::exception&) {
        break;  // the loop went away with the request (the daemon is stopping)
      }
    }
    if (web_stopping_) break;
  }
  return {{"ok", false}, {"error", web_stopping_ ? "the daemon is stopping" : "no reply within 10 minutes"}};
}

// The model's first keyframe, 160 pixels wide, as JPEG: read from the file on the HTTP thread
// (never the loop's, never the frame path's).
std::optional<std::string> Daemon::modelThumbnail(const std::string& name) const {
  if (!nameError(name).empty()) return std::nullopt;
  const std::filesystem::path path = state_dir_.modelPath(name);
  if (!std::filesystem::exists(path)) return std::nullopt;
  try {
    OpenOptions options;
    options.read_only = true;
    options.max_image_width = settings_.store.max_image_width;
    options.max_image_height = settings_.store.max_image_height;
    const ModelStore store = ModelStore::open(path.string(), options);
    const std::vector<KeyframeRecord> records = store.keyframeRecords();
    if (records.empty()) return std::nullopt;
    const cv::Mat image = store.readKeyframe(records.front().id).image;
    if (image.empty()) return std::nullopt;
    cv::Mat small;
    cv::resize(image, small, cv::Size(160, std::max(1, image.rows * 160 / std::max(1, image.cols))), 0, 0, cv::INTER_AREA);
    std::vector<unsigned char> jpeg;
    if (!cv::imencode(".jpg", small, jpeg, {cv::IMWRITE_JPEG_QUALITY, 80})) return std::nullopt;
    return std::string(jpeg.begin(), jpeg.end());
  } catch (const std::exception& e) {
    logLine("thumbnail of '" + name + "': " + e.what());
    return std::nullopt;
  }
}

std::optional<std::string> Daemon::snapshotFile(const std::string& file) const {
  if (!nameError(file).empty()) return std::nullopt;
  return readFile(state_dir_.root() / "snapshots" / file);
}

}  // namespace diminish::daemon
