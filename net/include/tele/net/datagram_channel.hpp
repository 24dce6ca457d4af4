// A datagram channel, whatever carries it: a UDP socket (UdpChannel), or the in-process network
// of a lockstep session (SimNetwork). The engines' control links open theirs through a Transport,
// so that a session can swap the network under them.
//
//   std::unique_ptr<DatagramChannel> ch = transport.open(io, "127.0.0.1", 47010, "slave control");
//   ch->startReceiving([&](std::span<const uint8_t> d, const PeerAddress& from, int64_t t_ns) {});
//   ch->sendTo(bytes, peer);   // any thread, real-time safe
#pragma once

#include <netinet/in.h>
#include <sys/socket.h>

#include <asio/io_context.hpp>
#include <asio/ip/udp.hpp>
#include <cstdint>
#include <functional>
#include <memory>
#include <span>
#include <string>

namespace tele::net {

class SecureSession;

// An IPv4/IPv6 socket address that can live in a Mailbox (trivially copyable).
struct PeerAddress {
  sockaddr_storage addr{};
  socklen_t len = 0;

  [[nodiscard]] bool valid() const noexcept { return len > 0; }
  [[nodiscard]] bool operator==(const PeerAddress& o) const noexcept;
  // Same IP address (any port). Real-time safe.
  [[nodiscard]] bool sameHost(const PeerAddress& o) const noexcept;
  [[nodiscard]] std::string toString() const;
  static PeerAddress fromEndpoint(const asio::ip::udp::endpoint& ep) noexcept;
  [[nodiscard]] asio::ip::udp::endpoint toEndpoint() const noexcept;
};

// Resolves host:port (numeric or name) to an address. Throws tele::NetworkError naming `what`.
PeerAddress resolvePeer(const std::string& host, uint16_t port, const std::string& what);

class DatagramChannel {
 public:
  using Handler =
      std::function<void(std::span<const uint8_t> datagram, const PeerAddress& from, int64_t t_ns)>;

  virtual ~DatagramChannel() = default;

  // Seals what is sent and opens what is received with `session` (before startReceiving); the
  // initiator names its peer. Throws tele::ConfigError where the channel cannot be secured.
  virtual void secure(SecureSession& session, const PeerAddress& initiate_to) = 0;
  // `handler` runs, for each datagram received, with the time it arrived (the engine's clock).
  virtual void startReceiving(Handler handler) = 0;
  virtual void close() = 0;
  // Sends one datagram without blocking; false when it could not go (counted in sendFailures()).
  // Real-time safe; safe from any thread.
  virtual bool sendTo(std::span<const uint8_t> datagram, const PeerAddress& to) noexcept = 0;
  [[nodiscard]] virtual uint16_t localPort() const = 0;
  [[nodiscard]] virtual uint64_t sendFailures() const noexcept = 0;
};

// Where channels come from.
class Transport {
 public:
  virtual ~Transport() = default;
  // A channel bound to host:port (port 0: any free one) whose receives run on `io`. Throws
  // tele::NetworkError naming `what` when it cannot be bound.
  virtual std::unique_ptr<DatagramChannel> open(asio::io_context& io, const std::string& host,
                                                uint16_t port, const std::string& what) = 0;
};

// UDP sockets (UdpChannel): the engines' default.
Transport& udpTransport();

}  // namespace tele::net
