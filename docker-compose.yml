# A deployment of missions/compose.toml (the demo search, 3 vehicles) over Zenoh:
#
#   zenohd (router) <── Zenoh client ── agent-1 ── MAVLink/UDP ── vehicle-sim-1
#                   <── Zenoh client ── agent-2 ── MAVLink/UDP ── vehicle-sim-2
#                   <── Zenoh client ── agent-3 ── MAVLink/UDP ── vehicle-sim-3
#                   <── Zenoh client ── operator (gcs run)  [profile "operator"]
#
# `scene` writes the mission's generated scene once, for the simulated cameras.
# Validated offline by tests/test_compose.py (no Docker engine needed).
# Start: docker compose up --build        Reports: the `out` volume.

name: gcs-search

x-gcs: &gcs
  image: gcs-active-search:0.1.0
  build: .
  init: true
  volumes:
    - out:/out
    - scene:/scene

services:
  zenohd:
    image: eclipse/zenoh:1.10.2   # the router, same release as the eclipse-zenoh binding
    init: true
    command: ["--listen", "tcp/0.0.0.0:7447", "--no-multicast-scouting"]
    ports:
      - "7447:7447"               # outside tools join here as Zenoh clients or peers

  scene:
    <<: *gcs
    command: ["gcs", "scene", "generate", "missions/compose.toml",
              "--output", "/scene/compose.npz"]
    restart: "no"

  agent-1:
    <<: *gcs
    command: ["gcs", "agent", "--mission", "missions/compose.toml", "--vehicle", "1",
              "--out", "/out/agent-1"]
    depends_on: [zenohd]
  agent-2:
    <<: *gcs
    command: ["gcs", "agent", "--mission", "missions/compose.toml", "--vehicle", "2",
              "--out", "/out/agent-2"]
    depends_on: [zenohd]
  agent-3:
    <<: *gcs
    command: ["gcs", "agent", "--mission", "missions/compose.toml", "--vehicle", "3",
              "--out", "/out/agent-3"]
    depends_on: [zenohd]

  vehicle-sim-1:
    <<: *gcs
    command: ["vehicle-sim", "--sysid", "1", "--connect", "udpout:agent-1:14541",
              "--profile", "px4", "--scene", "/scene/compose.npz",
              "--home", "47.397742,8.545594,488.0", "--start", "20.0,2.5", "--fov", "19.67"]
    depends_on:
      scene: {condition: service_completed_successfully}
      agent-1: {condition: service_started}
  vehicle-sim-2:
    <<: *gcs
    command: ["vehicle-sim", "--sysid", "2", "--connect", "udpout:agent-2:14542",
              "--profile", "px4", "--scene", "/scene/compose.npz",
              "--home", "47.397742,8.545594,488.0", "--start", "60.0,2.5", "--fov", "19.67"]
    depends_on:
      scene: {condition: service_completed_successfully}
      agent-2: {condition: service_started}
  vehicle-sim-3:
    <<: *gcs
    command: ["vehicle-sim", "--sysid", "3", "--connect", "udpout:agent-3:14543",
              "--profile", "px4", "--scene", "/scene/compose.npz",
              "--home", "47.397742,8.545594,488.0", "--start", "100.0,2.5", "--fov", "19.67"]
    depends_on:
      scene: {condition: service_completed_successfully}
      agent-3: {condition: service_started}

  # The operator's `gcs run`, a Zenoh client of the router (the mission's [zenoh] table).
  # Behind a profile: `docker compose --profile operator up`. See the README's
  # "Deployment (docker-compose)" for what `gcs run` does with this mission today.
  operator:
    <<: *gcs
    command: ["gcs", "run", "missions/compose.toml", "--out", "/out/operator"]
    depends_on: [zenohd]
    profiles: ["operator"]

volumes:
  out:
  scene:
