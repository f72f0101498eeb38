# frametree: the gRPC frame-tree server, and its CLI for the health check.
#
#   podman build --format=docker -t frametree .     (or: docker build -t frametree .)
#   podman run -d -p 127.0.0.1:50051:50051 -v frametree-store:/var/lib/frametree frametree
#
# Flags can also come from the environment: the server parses abseil flags, so e.g.
#   podman run -e FLAGS_listen=... frametree --tryfromenv=listen
# Both stages install their packages through scripts/install-deps.sh, the project's one list of
# Debian packages; scripts/test-container builds and exercises this image.

FROM debian:bookworm-slim AS build
ENV DEBIAN_FRONTEND=noninteractive \
    CCACHE_DISABLE=1
COPY scripts/install-deps.sh /src/scripts/install-deps.sh
RUN /src/scripts/install-deps.sh build \
    && rm -rf /var/lib/apt/lists/*
COPY . /src
RUN cmake -S /src -B /build -G Ninja -DCMAKE_BUILD_TYPE=Release -DFRAMETREE_BUILD_TESTS=OFF \
    && cmake --build /build -j2 --target frametree-server frametree \
    && strip /build/frametree-server /build/frametree

FROM debian:bookworm-slim AS runtime
ENV DEBIAN_FRONTEND=noninteractive
COPY scripts/install-deps.sh /tmp/install-deps.sh
RUN /tmp/install-deps.sh runtime \
    && apt-get clean \
    && rm -rf /var/lib/apt/lists/* /tmp/install-deps.sh \
    && useradd --system --uid 10001 --user-group --no-create-home \
       --home-dir /var/lib/frametree --shell /usr/sbin/nologin frametree \
    && install -d -o frametree -g frametree -m 0750 /var/lib/frametree
COPY --from=build /build/frametree-server /build/frametree /usr/local/bin/
# The CLI inside the container (health check, podman exec) talks to the local server.
ENV FRAMETREE_SERVER=127.0.0.1:50051
USER frametree:frametree
WORKDIR /var/lib/frametree
VOLUME ["/var/lib/frametree"]
EXPOSE 50051
# The server handles SIGTERM as a graceful shutdown and exits 0.
STOPSIGNAL SIGTERM
HEALTHCHECK --interval=10s --timeout=3s --start-period=5s --retries=3 \
    CMD ["frametree", "health"]
ENTRYPOINT ["frametree-server"]
CMD ["--listen=0.0.0.0:50051", "--insecure", "--store=/var/lib/frametree/frametree.db"]
