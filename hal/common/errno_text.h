// errno as text for the messages hal/ returns in a Failure.
#pragma once

#include <cerrno>
#include <cstring>
#include <string>

namespace diminish::hal {

// "No such file or directory"; reads errno when no value is given.
inline std::string errnoText(int err = errno) { return std::strerror(err); }
// "what: No such file or directory".
inline std::string errnoText(const std::string& what, int err) { return what + ": " + std::strerror(err); }

}  // namespace diminish::hal
