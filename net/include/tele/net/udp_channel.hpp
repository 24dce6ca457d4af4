// A UDP socket on standalone Asio for one channel (FT/command, or bulk video later).
//
// Receiving is asynchronous on the owner's io_context (the side's network-receive thread), every
// datagram queued taken at each wake; each is handed over with the time the kernel received it
// (SO_TIMESTAMPNS, on the monotonic clock), so that a thread busy elsewhere or a single-thread
// loop that reads at its ticks still stamps the true arrival for clock sync and FT delays. Sending
// never blocks and may happen from any thread, the haptic and control loops included: it is one
// non-blocking sendto(2) on the socket's descriptor, which the kernel makes atomic per datagram.
//
//   asio::io_context io;
//   tele::net::UdpChannel ch(io, "127.0.0.1", 47010, "slave control");
//   ch.startReceiving([&](std::span<const uint8_t> d, const PeerAddress& from, int64_t t_ns)
//   {...}); io.run();   // on the receive thread
#pragma once

#include <netinet/in.h>
#include <sys/socket.h>

#include <array>
#include <asio/io_context.hpp>
#include <asio/ip/udp.hpp>
#include <atomic>
#include <cstdint>
#include <functional>
#include <span>
#include <string>
#include "tele/net/datagram_channel.hpp"
#include "tele/net/timer.hpp"

namespace tele::net {

class UdpChannel final : public DatagramChannel {
 public:
  // Binds to host:port (port 0: any free port). Throws tele::NetworkError naming `what` and the
  // address when the socket cannot be opened or bound.
  UdpChannel(asio::io_context& io, const std::string& host, uint16_t port, std::string what);

  // Secures the channel (call before startReceiving): every datagram sent is sealed, every one
  // received is opened, and only authentic, fresh tele datagrams reach the handler; handshake
  // replies go back to their sender. With `initiate_to` (the initiator's peer) a Hello goes
  // there whenever one is due (checked every 10 ms). `session` must outlive the channel.
  void secure(SecureSession& session, const PeerAddress& initiate_to = {}) override;

  // Starts the receive loop; `handler` runs on the io_context's thread.
  void startReceiving(Handler handler) override;
  // Cancels the receive loop and closes the socket. Not real-time.
  void close() override;

  // Sends one datagram without blocking, sealed when the channel is secure. False when the
  // kernel refused it (buffer full, no route; counted in sendFailures()) or, secure, while no
  // session is established (counted by the session). Real-time safe; safe from any thread.
  bool sendTo(std::span<const uint8_t> datagram, const PeerAddress& to) noexcept override;

  [[nodiscard]] uint16_t localPort() const override;
  [[nodiscard]] uint64_t sendFailures() const noexcept override {
    return send_failures_.load(std::memory_order_relaxed);
  }
  [[nodiscard]] const std::string& what() const noexcept { return what_; }

 private:
  void receiveNext();
  void drain();
  void helloTick();
  bool sendRaw(std::span<const uint8_t> datagram, const PeerAddress& to) noexcept;

  std::string what_;
  asio::ip::udp::socket socket_;
  int fd_ = -1;
  std::array<uint8_t, 65536> buf_{};
  Handler handler_;
  SecureSession* session_ = nullptr;
  PeerAddress initiate_to_;
  Timer hello_timer_;
  std::array<uint8_t, 65536> opened_{};
  std::atomic<uint64_t> send_failures_{0};
};

}  // namespace tele::net
