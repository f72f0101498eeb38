# frametree replicated on etcd: a 3-member etcd cluster, 2 frametree replicas serving one tree,
# and the CLI as a one-off job. Run from this directory (or with -f deploy/compose.yaml):
#
#   podman-compose up -d          (or: docker compose up -d)
#   podman-compose down -v        stop everything, volumes included
#
# Both images are built from this repository (../Dockerfile and etcd.Dockerfile, on Debian
# bookworm; nothing is pulled but the base image). Published ports are on 127.0.0.1 only.
# Configuration comes from environment files (frametree.env for the servers, cli.env for the
# CLI job), a few variables below (images, ports, directories: from the shell or a .env file)
# and files mounted read-only at /etc/frametree (config/: TLS certificates, the auth file; see
# config/README.md); none of it is baked into the images. README.md "Deploying" lists what to
# change for production.
name: frametree

x-etcd: &etcd
  image: ${FRAMETREE_ETCD_IMAGE:-localhost/frametree-etcd:latest}
  build:
    context: ..
    dockerfile: deploy/etcd.Dockerfile
  restart: unless-stopped
  stop_signal: SIGTERM
  stop_grace_period: 20s
  healthcheck:
    test: ["CMD", "etcdctl", "--endpoints=http://127.0.0.1:2379", "--command-timeout=3s", "endpoint", "health"]
    interval: 5s
    timeout: 5s
    retries: 5
    start_period: 10s

# etcd reads each flag from ETCD_<FLAG>; the peers find each other by service name.
x-etcd-env: &etcd-env
  ETCD_LISTEN_CLIENT_URLS: http://0.0.0.0:2379
  ETCD_LISTEN_PEER_URLS: http://0.0.0.0:2380
  ETCD_INITIAL_CLUSTER: etcd0=http://etcd0:2380,etcd1=http://etcd1:2380,etcd2=http://etcd2:2380
  ETCD_INITIAL_CLUSTER_TOKEN: ${FRAMETREE_ETCD_CLUSTER_TOKEN:-frametree}
  ETCD_INITIAL_CLUSTER_STATE: new
  # frametree reads only the newest value of each key: a retention that outlasts a replica's
  # restart is enough (a shorter one costs that replica a reload, never an event).
  ETCD_AUTO_COMPACTION_MODE: revision
  ETCD_AUTO_COMPACTION_RETENTION: "10000"

x-frametree: &frametree
  image: ${FRAMETREE_IMAGE:-localhost/frametree:latest}
  build:
    context: ..
    dockerfile: Dockerfile
  # Every server flag below comes from its FLAGS_<name> variable (Abseil's --tryfromenv: a
  # variable that is not set leaves the flag at its default).
  command:
    - --tryfromenv=listen,store,insecure,tls_cert,tls_key,tls_client_ca,auth_file,read_outside_prefix,reflection,replica_read_wait,shutdown_grace,max_frames,max_watchers,max_batch,max_message_mb,max_concurrent_streams,memory_quota_mb,max_metadata_kb,history_window,max_samples,retained_revisions,watch_fanout_threads,keepalive_time,keepalive_timeout
  # Settings (FLAGS_*, and FRAMETREE_CA for the health check with TLS): frametree.env.
  env_file:
    - ${FRAMETREE_ENV_FILE:-frametree.env}
  volumes:
    - ${FRAMETREE_CONFIG_DIR:-./config}:/etc/frametree:ro
  restart: unless-stopped
  stop_signal: SIGTERM
  stop_grace_period: 15s
  # Health is NOT_SERVING until the replica has caught up with etcd, and while its watch is down.
  healthcheck:
    test: ["CMD", "frametree", "--timeout=3s", "health"]
    interval: 5s
    timeout: 5s
    retries: 3
    start_period: 10s
  # A replica needs no volume of its own: etcd holds the tree.
  depends_on: [etcd0, etcd1, etcd2]

services:
  etcd0:
    <<: *etcd
    environment:
      <<: *etcd-env
      ETCD_NAME: etcd0
      ETCD_ADVERTISE_CLIENT_URLS: http://etcd0:2379
      ETCD_INITIAL_ADVERTISE_PEER_URLS: http://etcd0:2380
    volumes: [etcd0:/var/lib/etcd]
  etcd1:
    <<: *etcd
    environment:
      <<: *etcd-env
      ETCD_NAME: etcd1
      ETCD_ADVERTISE_CLIENT_URLS: http://etcd1:2379
      ETCD_INITIAL_ADVERTISE_PEER_URLS: http://etcd1:2380
    volumes: [etcd1:/var/lib/etcd]
  etcd2:
    <<: *etcd
    environment:
      <<: *etcd-env
      ETCD_NAME: etcd2
      ETCD_ADVERTISE_CLIENT_URLS: http://etcd2:2379
      ETCD_INITIAL_ADVERTISE_PEER_URLS: http://etcd2:2380
    volumes: [etcd2:/var/lib/etcd]

  frametree-a:
    <<: *frametree
    ports: ["127.0.0.1:${FRAMETREE_A_PORT:-50051}:50051"]
  frametree-b:
    <<: *frametree
    ports: ["127.0.0.1:${FRAMETREE_B_PORT:-50052}:50051"]

  # The CLI as a one-off job: `podman-compose run --rm cli ARGS` (e.g. `tree`, `put ...`; see
  # docs/cli.md). `up` runs it once too: it prints the tree once a replica answers.
  cli:
    image: ${FRAMETREE_IMAGE:-localhost/frametree:latest}
    entrypoint: ["frametree"]
    command: ["--timeout=5s", "tree"]
    env_file:
      - ${FRAMETREE_CLI_ENV_FILE:-cli.env}
    volumes:
      - ${FRAMETREE_CONFIG_DIR:-./config}:/etc/frametree:ro
    # Until the replica is up; a job, so no restart once it has succeeded.
    restart: on-failure
    depends_on: [frametree-a, frametree-b]

volumes:
  etcd0:
  etcd1:
  etcd2:
