// cubecorr-fsw: the flight software as its own process for hardware-in-the-loop runs
// (docs/hil.md). It runs FswNode (fsw_node.hpp: the same FlightSoftware tick as the in-process
// simulation) behind a UDP socket: each received datagram is one CCSDS Space Packet and is
// answered (if at all) to its sender. No Python inside; the only code here is the socket, the
// command line and the signals.
#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <csignal>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>

#ifdef __linux__
#include <sys/prctl.h>
#endif

#include "cubecorr/fsw_node.hpp"
#include "cubecorr/space_packet.hpp"

namespace {

volatile std::sig_atomic_t g_stop = 0;

void on_signal(int) { g_stop = 1; }

// Static storage: the node holds the tick, the planner's buffers and the blob buffer.
cubecorr::FswNode g_node;

constexpr const char* kUsage =
    "usage: cubecorr-fsw [--bind HOST:PORT] [--allow-non-loopback] [--idle-timeout S]\n"
    "                    [--die-with-parent] [--quiet] [--help]\n"
    "\n"
    "The cubecorr flight software as a standalone process for hardware-in-the-loop runs\n"
    "(docs/hil.md). It listens for CCSDS Space Packets (CCSDS 133.0-B, CRC-16/CCITT packet\n"
    "error control; packet set in docs/packets.md) on one UDP socket and answers each to its\n"
    "sender, in lockstep with the simulator's time. It boots in SAFE and never thrusts before\n"
    "a valid configuration, target and plan are loaded and the mode is MANEUVER.\n"
    "\n"
    "options:\n"
    "  --bind HOST:PORT      UDP address to listen on (default 127.0.0.1:0; port 0 picks a\n"
    "                        free port). The bound address is printed on stdout as\n"
    "                        'cubecorr-fsw listening on HOST:PORT'.\n"
    "  --allow-non-loopback  needed to bind any address outside 127.0.0.0/8; the link has no\n"
    "                        authentication, so a warning is printed.\n"
    "  --idle-timeout S      exit (status 3) after S seconds without a packet (default 0: never).\n"
    "  --die-with-parent     exit when the parent process dies (Linux PR_SET_PDEATHSIG), so a\n"
    "                        crashed simulator leaves no orphan.\n"
    "  --quiet               no counter summary on stderr at exit.\n"
    "  --help                this text.\n"
    "\n"
    "Exit: 0 after a shutdown telecommand (APID 0x305) or SIGTERM/SIGINT; 2 for bad\n"
    "arguments; 1 for a socket error; 3 after the idle timeout.\n";

bool parse_bind(const std::string& s, sockaddr_in* out) {
  const auto colon = s.rfind(':');
  if (colon == std::string::npos) return false;
  const std::string host = s.substr(0, colon);
  const std::string port = s.substr(colon + 1);
  char* end = nullptr;
  const long p = std::strtol(port.c_str(), &end, 10);
  if (port.empty() || *end != '\0' || p < 0 || p > 65535) return false;
  std::memset(out, 0, sizeof *out);
  out->sin_family = AF_INET;
  out->sin_port = htons(static_cast<std::uint16_t>(p));
  return inet_pton(AF_INET, host.c_str(), &out->sin_addr) == 1;
}

bool is_loopback(const sockaddr_in& a) { return (ntohl(a.sin_addr.s_addr) >> 24) == 127U; }

int fail_usage(const char* msg) {
  std::fprintf(stderr, "cubecorr-fsw: error: %s (see --help)\n", msg);
  return 2;
}

}  // namespace

int main(int argc, char** argv) {
  std::string bind_arg = "127.0.0.1:0";
  bool allow_non_loopback = false;
  bool die_with_parent = false;
  bool quiet = false;
  double idle_timeout_s = 0.0;
  for (int k = 1; k < argc; ++k) {
    const std::string a = argv[k];
    if (a == "--help" || a == "-h") {
      std::fputs(kUsage, stdout);
      return 0;
    } else if (a == "--bind" && k + 1 < argc) {
      bind_arg = argv[++k];
    } else if (a == "--allow-non-loopback") {
      allow_non_loopback = true;
    } else if (a == "--die-with-parent") {
      die_with_parent = true;
    } else if (a == "--quiet") {
      quiet = true;
    } else if (a == "--idle-timeout" && k + 1 < argc) {
      char* end = nullptr;
      idle_timeout_s = std::strtod(argv[++k], &end);
      if (*end != '\0' || !(idle_timeout_s >= 0.0) || idle_timeout_s > 1e6) {
        return fail_usage("--idle-timeout must be a number of seconds in [0, 1e6]");
      }
    } else {
      return fail_usage(("unknown or incomplete argument '" + a + "'").c_str());
    }
  }
  sockaddr_in addr{};
  if (!parse_bind(bind_arg, &addr)) {
    return fail_usage("--bind must be IPV4:PORT with a port in 0..65535, e.g. 127.0.0.1:47100");
  }
  if (!is_loopback(addr)) {
    if (!allow_non_loopback) {
      return fail_usage("--bind outside 127.0.0.0/8 needs --allow-non-loopback");
    }
    std::fprintf(stderr,
                 "cubecorr-fsw: WARNING: listening on a non-loopback address; the HIL link has "
                 "no authentication and accepts telecommands from any sender\n");
  }
#ifdef __linux__
  if (die_with_parent) prctl(PR_SET_PDEATHSIG, SIGTERM);
#else
  (void)die_with_parent;
#endif
  struct sigaction sa{};
  sa.sa_handler = on_signal;
  sigemptyset(&sa.sa_mask);
  sigaction(SIGTERM, &sa, nullptr);
  sigaction(SIGINT, &sa, nullptr);

  const int fd = socket(AF_INET, SOCK_DGRAM, 0);
  if (fd < 0 || bind(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr) != 0) {
    std::fprintf(stderr, "cubecorr-fsw: error: cannot bind %s: %s\n", bind_arg.c_str(),
                 std::strerror(errno));
    if (fd >= 0) close(fd);
    return 1;
  }
  socklen_t alen = sizeof addr;
  getsockname(fd, reinterpret_cast<sockaddr*>(&addr), &alen);
  char host[INET_ADDRSTRLEN] = {0};
  inet_ntop(AF_INET, &addr.sin_addr, host, sizeof host);
  std::printf("cubecorr-fsw listening on %s:%u\n", host, ntohs(addr.sin_port));
  std::fflush(stdout);

  g_node.reset();
  static std::uint8_t rx[cubecorr::kSpMaxPacketSize + 1];
  static std::uint8_t tx[cubecorr::kSpMaxPacketSize];
  constexpr int kPollMs = 100;  // how often SIGTERM and the idle timeout are looked at
  double idle_s = 0.0;
  int rc = 0;
  while (g_stop == 0 && !g_node.shutdown_requested()) {
    pollfd pfd{fd, POLLIN, 0};
    const int pr = poll(&pfd, 1, kPollMs);
    if (pr < 0) {
      if (errno == EINTR) continue;
      std::fprintf(stderr, "cubecorr-fsw: error: poll: %s\n", std::strerror(errno));
      rc = 1;
      break;
    }
    if (pr == 0) {
      idle_s += kPollMs * 1e-3;
      if (idle_timeout_s > 0.0 && idle_s >= idle_timeout_s) {
        std::fprintf(stderr, "cubecorr-fsw: idle for %.1f s, exiting\n", idle_s);
        rc = 3;
        break;
      }
      continue;
    }
    idle_s = 0.0;
    sockaddr_in from{};
    socklen_t flen = sizeof from;
    // One octet more than the largest packet, so that an oversized datagram reads as too long.
    const ssize_t n = recvfrom(fd, rx, sizeof rx, 0, reinterpret_cast<sockaddr*>(&from), &flen);
    if (n < 0) {
      if (errno == EINTR || errno == EAGAIN) continue;
      std::fprintf(stderr, "cubecorr-fsw: error: recvfrom: %s\n", std::strerror(errno));
      rc = 1;
      break;
    }
    std::size_t out_len = 0;
    g_node.handle(rx, static_cast<std::size_t>(n), tx, sizeof tx, &out_len);
    if (out_len > 0) {
      sendto(fd, tx, out_len, 0, reinterpret_cast<sockaddr*>(&from), flen);
    }
  }
  close(fd);
  if (!quiet) {
    const cubecorr::HilCounters& c = g_node.counters();
    std::fprintf(stderr,
                 "cubecorr-fsw: exit (%s): rx %u, accepted %u, crc errors %u, malformed %u, "
                 "unknown apid %u, duplicates %u, out of order %u, tc rejected %u, ticks %u\n",
                 g_node.shutdown_requested() ? "shutdown telecommand"
                 : g_stop != 0             ? "signal"
                                           : "error",
                 c.rx_datagrams, c.rx_accepted, c.rx_crc_errors, c.rx_malformed,
                 c.rx_unknown_apid, c.seq_duplicates, c.seq_out_of_order, c.tc_rejected,
                 g_node.fsw().counters().ticks);
  }
  return rc;
}
