/// @file
/// @brief A value or the reason there is none: the outcome type of every libat operation that
/// can fail on legal-looking input (a conflicting exact constraint, a bad covariance).
///
/// Library code never aborts, throws on user data, or prints: it returns an Expected and the
/// caller (an app, an io module) decides how to report the message.
#pragma once

#include <stdexcept>
#include <string>
#include <utility>
#include <variant>

namespace atnet {

/// Why an operation produced no value; the message is complete and names what is at fault.
struct Error {
  std::string message;
};

/// Either a T or an Error. Accessing the wrong alternative throws std::logic_error (a
/// programming error, not a data error).
template <class T>
class Expected {
 public:
  // (by reference, not by value: a value would be copied once more, which for an AT of
  // fixed-size Eigen matrices is a copy of the whole covariance)
  Expected(const T& value) : v_(value) {}            // NOLINT(google-explicit-constructor)
  Expected(T&& value) : v_(std::move(value)) {}      // NOLINT(google-explicit-constructor)
  Expected(Error error) : v_(std::move(error)) {}  // NOLINT(google-explicit-constructor)

  bool ok() const { return v_.index() == 0; }
  explicit operator bool() const { return ok(); }

  const T& value() const& {
    if (!ok()) throw std::logic_error("Expected::value() on an error: " + error().message);
    return std::get<0>(v_);
  }
  T& value() & {
    if (!ok()) throw std::logic_error("Expected::value() on an error: " + error().message);
    return std::get<0>(v_);
  }
  T&& value() && {
    if (!ok()) throw std::logic_error("Expected::value() on an error: " + error().message);
    return std::get<0>(std::move(v_));
  }
  const Error& error() const {
    if (ok()) throw std::logic_error("Expected::error() on a value");
    return std::get<1>(v_);
  }
  const T& operator*() const& { return value(); }
  const T* operator->() const { return &value(); }
  T& operator*() & { return value(); }
  T* operator->() { return &value(); }

 private:
  std::variant<T, Error> v_;
};

/// Success with nothing to return, or an Error.
class Status {
 public:
  Status() = default;
  Status(Error error) : error_(std::move(error)), ok_(false) {}  // NOLINT
  bool ok() const { return ok_; }
  explicit operator bool() const { return ok_; }
  const std::string& message() const { return error_.message; }

 private:
  Error error_;
  bool ok_ = true;
};

}  // namespace atnet
