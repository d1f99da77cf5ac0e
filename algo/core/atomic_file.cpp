#include "core/atomic_file.h"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

namespace diminish {

std::string writeFileAtomically(const std::filesystem::path& file, std::string_view text) {
  namespace fs = std::filesystem;
  const fs::path temporary = file.string() + ".partial";
  std::error_code ec;
  const int fd = ::open(temporary.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) return temporary.string() + ": cannot write (" + std::strerror(errno) + ")";
  size_t written = 0;
  while (written < text.size()) {
    const ssize_t n = ::write(fd, text.data() + written, text.size() - written);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) {
      const std::string why = n < 0 ? std::strerror(errno) : "nothing written";
      ::close(fd);
      fs::remove(temporary, ec);
      return temporary.string() + ": write failed (" + why + ")";
    }
    written += size_t(n);
  }
  if (::fsync(fd) != 0 || ::close(fd) != 0) {
    const std::string why = std::strerror(errno);
    fs::remove(temporary, ec);
    return temporary.string() + ": cannot flush to disk (" + why + ")";
  }
  fs::rename(temporary, file, ec);
  if (ec) {
    fs::remove(temporary, ec);
    return file.string() + ": cannot replace (" + ec.message() + ")";
  }
  // The rename itself is durable only once the directory is.
  const fs::path directory = file.has_parent_path() ? file.parent_path() : fs::path(".");
  if (const int dir = ::open(directory.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC); dir >= 0) {
    ::fsync(dir);
    ::close(dir);
  }
  return {};
}

}  // namespace diminish
