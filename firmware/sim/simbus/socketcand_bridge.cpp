#include "simbus/socketcand_bridge.h"

namespace cbla::simbus {

int bridge_bus_to_server(SimBus& bus, SocketcandServer& server, int host_port) {
  SocketcandServer* s = &server;
  return bus.add_listener(
      [s, host_port](const Delivery& d) { s->publish(d.frame, d.timestamp_us, d.src_port == host_port ? d.tag : 0U); });
}

size_t inject_client_frames(SocketcandServer& server, SimBus& bus, int host_port, size_t max_frames) {
  size_t taken = 0U;
  bus::CanFrame frame;
  uint32_t client = 0U;
  // Only as many as the host mailbox takes now: the rest stay queued in the
  // server's inbox (bounded, refusals counted there) for the next call.
  while (taken < max_frames && bus.tx_room(host_port) > 0U && server.pop_client_frame(&frame, &client)) {
    ++taken;
    (void)bus.send(host_port, frame, client);  // an invalid frame is counted by the bus
  }
  return taken;
}

}  // namespace cbla::simbus
