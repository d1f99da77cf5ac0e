// A value, or the reason there is none: the one way fallible calls report failure across the
// boundaries of algo/, hal/ and daemon/ (docs/architecture.md, "Errors"). A parser or a device
// call returns `Result<T>`; the caller tests it and reads `error()` for a message fit to show.
#pragma once

#include <optional>
#include <string>
#include <utility>

namespace diminish {

// The error half of a Result: `return Failure{"cameras.txt:4: unknown camera model FOV"};`
struct Failure {
  std::string message;
};

template <typename T>
class Result {
 public:
  Result(T value) : value_(std::move(value)) {}
  Result(Failure failure) : error_(std::move(failure.message)) {
    if (error_.empty()) error_ = "unknown error";
  }

  bool ok() const { return value_.has_value(); }
  explicit operator bool() const { return ok(); }
  // Empty when ok().
  const std::string& error() const { return error_; }

  T& value() & { return *value_; }
  const T& value() const& { return *value_; }
  T&& value() && { return std::move(*value_); }
  T* operator->() { return &*value_; }
  const T* operator->() const { return &*value_; }
  T& operator*() & { return *value_; }
  const T& operator*() const& { return *value_; }

 private:
  std::optional<T> value_;
  std::string error_;
};

// The outcome of a fallible call that gives nothing back: `return {};` is success,
// `return Failure{"why"};` a failure. Success holds an empty string, so a per-frame call
// (a frame sink's write) allocates nothing when it works.
template <>
class Result<void> {
 public:
  Result() = default;
  Result(Failure failure) : error_(std::move(failure.message)) {
    if (error_.empty()) error_ = "unknown error";
  }

  bool ok() const { return error_.empty(); }
  explicit operator bool() const { return ok(); }
  const std::string& error() const { return error_; }

 private:
  std::string error_;
};

}  // namespace diminish
