# A Lux Aurumque render cluster: one coordinator, N workers.
#
#   deploy/build-images.sh                       # images lux-coordinator, lux-worker
#   install -m 0444 /dev/null deploy/secrets/lux-token   # then put a long random token in it, e.g.
#   head -c 32 /dev/urandom | base64 > deploy/secrets/lux-token
#   docker-compose -f deploy/docker-compose.yml up -d --scale worker=4
#
# Variables (all optional): LUX_TAG (image tag, default latest), LUX_BIND and
# LUX_PORT (where the API is published, default 127.0.0.1:7878),
# LUX_TOKEN_SECRET (the token file, default deploy/secrets/lux-token),
# LUX_LEASE_TTL_S (seconds a silent worker keeps its unit, default 30).
# The token file must be readable by uid 10001 (the containers' user).

services:
  coordinator:
    image: lux-coordinator:${LUX_TAG:-latest}
    restart: unless-stopped
    environment:
      LUX_LISTEN: 0.0.0.0:7878
      LUX_DATA: /data
      LUX_TOKEN_FILE: /run/secrets/lux_token
      LUX_LEASE_TTL_S: ${LUX_LEASE_TTL_S:-30}
      LUX_LOG: ${LUX_LOG:-info}
    secrets:
      - lux_token
    volumes:
      - lux-data:/data
    ports:
      - "${LUX_BIND:-127.0.0.1}:${LUX_PORT:-7878}:7878"
    healthcheck:
      test: ["CMD", "/lux", "health", "--coordinator", "http://127.0.0.1:7878"]
      interval: 5s
      timeout: 3s
      start_period: 5s
      retries: 3
    read_only: true
    user: "10001:10001"
    # SIGTERM lets in-flight uploads finish; a unit being merged is never half-written either way.
    stop_grace_period: 30s

  worker:
    image: lux-worker:${LUX_TAG:-latest}
    restart: unless-stopped
    environment:
      LUX_COORDINATOR: http://coordinator:7878
      LUX_TOKEN_FILE: /run/secrets/lux_token
      LUX_LOG: ${LUX_LOG:-info}
    secrets:
      - lux_token
    depends_on:
      coordinator:
        condition: service_healthy
    read_only: true
    user: "10001:10001"
    # On SIGTERM a worker finishes and uploads the unit in hand before it exits.
    stop_grace_period: 120s

secrets:
  lux_token:
    file: ${LUX_TOKEN_SECRET:-./secrets/lux-token}

volumes:
  lux-data:
