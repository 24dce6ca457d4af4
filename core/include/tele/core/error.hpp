// The one exception hierarchy of tele, for set-up only.
//
// Thrown before any real-time loop starts (bad profile, device that will not open, port in use),
// caught in main and printed as one line; real-time paths never throw, they return status and
// count. Each message names the file, key or device concerned.
#pragma once

#include <stdexcept>
#include <string>

namespace tele {

class Error : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// Bad profile, bad key, bad value, bad command-line argument.
class ConfigError : public Error {
 public:
  using Error::Error;
};

// A device (real or simulated) that cannot be opened or configured.
class DeviceError : public Error {
 public:
  using Error::Error;
};

// A socket that cannot be opened or bound, an address that does not resolve.
class NetworkError : public Error {
 public:
  using Error::Error;
};

// A real-time request (priority, affinity, memory locking) refused while enforcement is on.
class RealtimeError : public Error {
 public:
  using Error::Error;
};

}  // namespace tele
