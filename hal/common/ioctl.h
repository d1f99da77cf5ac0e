// ioctl() retried on EINTR: a signal during a device call is not a device error.
#pragma once

#include <sys/ioctl.h>

#include <cerrno>

namespace diminish::hal {

inline int xioctl(int fd, unsigned long request, void* arg) {
  int r;
  do r = ioctl(fd, request, arg);
  while (r == -1 && errno == EINTR);
  return r;
}

}  // namespace diminish::hal
