// Glue between a SimBus and a SocketcandServer, for the simulation loop.
//
//   SimBus bus;  SocketcandServer server;  server.start();
//   const int host = bus.attach("host");
//   bridge_bus_to_server(bus, server, host);      // once
//   loop: bus.advance_to(t); inject_client_frames(server, bus, host);
//
// A frame a client sends reaches the bus from `host`, tagged with the
// client id, so when it is delivered every other client gets it and the
// sender does not (socketcand does not echo a client's own frames).
#pragma once
#include <cstddef>
#include <cstdint>

#include "simbus/sim_bus.h"
#include "simbus/socketcand_server.h"

namespace cbla::simbus {

// Registers a bus listener publishing every delivered frame (virtual
// delivery time as timestamp). Frames from `host_port` skip the client whose
// id is their tag. The server must outlive the bus's use of it. Returns the
// listener index, -1 on failure.
int bridge_bus_to_server(SimBus& bus, SocketcandServer& server, int host_port);

// Moves up to `max_frames` frames from the server's inbox onto the bus from
// `host_port` at the bus's current time, no more than the host mailbox has
// room for: the others stay in the inbox, in order, for the next call (a
// client's frames are never dropped here). Returns how many were taken from
// the inbox. Call from the thread that owns the bus.
size_t inject_client_frames(SocketcandServer& server, SimBus& bus, int host_port, size_t max_frames = 256U);

}  // namespace cbla::simbus
