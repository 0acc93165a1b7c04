# A simulated cell in containers: router, simulated IRB-2400 and the daemon.
#   docker compose -f deploy/compose.yaml up
# (Build context is the repository root; the image runs `make setup` once.)
x-forceplan: &forceplan
  build:
    context: ..
    dockerfile: deploy/Dockerfile
  network_mode: host          # EGM is UDP on fixed ports; keep it simple on one host
  restart: unless-stopped

services:
  router:
    <<: *forceplan
    command: [".venv/bin/forceplan", "router", "--listen", "tcp/127.0.0.1:7447"]
  daemon:
    <<: *forceplan
    depends_on: [router]
    command: [".venv/bin/forceplan", "run", "configs/exp1_rigid_circle.toml",
              "--out", "/data/exp1", "--zenoh-connect", "tcp/127.0.0.1:7447"]
    volumes: ["forceplan-data:/data"]
    stop_signal: SIGTERM
    stop_grace_period: 20s
  sim:
    <<: *forceplan
    depends_on: [daemon]
    command: [".venv/bin/forceplan", "sim", "configs/exp1_rigid_circle.toml"]

volumes:
  forceplan-data:
