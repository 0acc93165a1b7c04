"""zenoh wire for forceplan: key space, msgpack schemas, session configs and the thin
zenoh-facing pieces (state publisher, command server, liveliness, robot-link codec).

Everything that knows a key expression or a payload layout lives here; `service/` only glues
these to the daemon. The documented key space is `docs/zenoh.md`.
"""
