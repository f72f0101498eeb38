# etcd 3.4 (Debian's etcd-server and etcdctl) for deploy/compose.yaml and deploy/kubernetes/,
# built from the same Debian base as the frametree image. Build it from the repository root:
#
#   podman build --format=docker -f deploy/etcd.Dockerfile -t frametree-etcd .
#
# No configuration is baked in: etcd reads every flag from an ETCD_* environment variable
# (ETCD_NAME, ETCD_INITIAL_CLUSTER, ...), set by the deployment. Its data lives on the volume.

FROM debian:bookworm-slim
ENV DEBIAN_FRONTEND=noninteractive
COPY scripts/install-deps.sh /tmp/install-deps.sh
# A fixed uid, so that volumes and a Kubernetes securityContext can name it.
RUN useradd --system --uid 10002 --user-group --home-dir /var/lib/etcd --shell /usr/sbin/nologin etcd \
    && /tmp/install-deps.sh etcd \
    && apt-get clean \
    && rm -rf /var/lib/apt/lists/* /tmp/install-deps.sh \
    && install -d -o etcd -g etcd -m 0700 /var/lib/etcd
ENV ETCD_DATA_DIR=/var/lib/etcd
USER etcd:etcd
WORKDIR /var/lib/etcd
VOLUME ["/var/lib/etcd"]
EXPOSE 2379 2380
# etcd stops cleanly on SIGTERM.
STOPSIGNAL SIGTERM
HEALTHCHECK --interval=10s --timeout=5s --start-period=10s --retries=3 \
    CMD ["etcdctl", "--endpoints=http://127.0.0.1:2379", "--command-timeout=3s", "endpoint", "health"]
ENTRYPOINT ["etcd"]
