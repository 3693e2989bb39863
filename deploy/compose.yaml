# Single-node mugshot: the server with its SQLite database on a named volume,
# reachable from this host only. Build the image first (docs/DEPLOY.md):
#   podman build --format docker -f deploy/Containerfile -t localhost/mugshot:latest .
#   podman-compose -f deploy/compose.yaml up -d    # or: docker compose -f ...
#   build/client/cli/mugshot --server 127.0.0.1:50051 health
name: mugshot
services:
  mugshotd:
    image: ${MUGSHOT_IMAGE:-localhost/mugshot:latest}
    build:
      context: ..
      dockerfile: deploy/Containerfile
    command: ["--db", "/data/mugshot.db", "--listen", "0.0.0.0:50051"]
    ports:
      # Loopback only: the service has no auth by default; put TLS/auth or a
      # proxy in front before publishing it on other interfaces.
      - "127.0.0.1:50051:50051"
    volumes:
      - mugshot-data:/data
    read_only: true
    tmpfs:
      - /tmp
    restart: unless-stopped
    # mugshotd drains in-flight requests on SIGTERM (--shutdown-grace-s).
    stop_grace_period: 15s
    healthcheck:
      test: ["CMD", "mugshot", "--server", "127.0.0.1:50051", "--timeout", "3", "health"]
      interval: 30s
      timeout: 5s
      retries: 3
      start_period: 20s
    ulimits:
      nofile: {soft: 20000, hard: 20000}
volumes:
  mugshot-data: {}
