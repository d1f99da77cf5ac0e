#include "algo/core/atomic_file.h"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <string>

namespace diminish {

namespace fs = std::filesystem;

namespace {

Result<void> removeAndFail(const fs::path& temporary, std::string why) {
  std::error_code ec;
  fs::remove(temporary, ec);
  return Failure{std::move(why)};
}

}  // namespace

Result<void> writeFileAtomically(const fs::path& file, std::string_view text) {
  const fs::path temporary = file.string() + ".partial";
  const int fd = ::open(temporary.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) return Failure{temporary.string() + ": cannot write (" + std::strerror(errno) + ")"};
  size_t written = 0;
  while (written < text.size()) {
    const ssize_t n = ::write(fd, text.data() + written, text.size() - written);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) {
      const std::string why = n < 0 ? std::strerror(errno) : "nothing written";
      ::close(fd);
      return removeAndFail(temporary, temporary.string() + ": write failed (" + why + ")");
    }
    written += size_t(n);
  }
  if (::close(fd) != 0) return removeAndFail(temporary, temporary.string() + ": write failed (" + std::strerror(errno) + ")");
  return replaceWithTemporary(temporary, file);
}

Result<void> replaceWithTemporary(const fs::path& temporary, const fs::path& file) {
  const int fd = ::open(temporary.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) return removeAndFail(temporary, temporary.string() + ": cannot open (" + std::strerror(errno) + ")");
  const bool flushed = ::fsync(fd) == 0;
  const std::string why = flushed ? "" : std::strerror(errno);
  ::close(fd);
  if (!flushed) return removeAndFail(temporary, temporary.string() + ": cannot flush to disk (" + why + ")");
  std::error_code ec;
  fs::rename(temporary, file, ec);
  if (ec) return removeAndFail(temporary, file.string() + ": cannot replace (" + ec.message() + ")");
  // The rename itself is durable only once the directory is.
  const fs::path directory = file.has_parent_path() ? file.parent_path() : fs::path(".");
  if (const int dir = ::open(directory.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC); dir >= 0) {
    ::fsync(dir);
    ::close(dir);
  }
  return {};
}

}  // namespace diminish
