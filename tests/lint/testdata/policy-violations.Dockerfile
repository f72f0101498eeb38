# Lints clean, but breaks the project's rules: single stage, root user, no health check via the
# CLI, a downloaded probe, a shell-form entry point.
FROM debian:bookworm-slim
RUN apt-get update && apt-get install -y --no-install-recommends curl \
    && rm -rf /var/lib/apt/lists/*
COPY frametree-server /usr/local/bin/
USER root
EXPOSE 8080
HEALTHCHECK CMD curl -f http://localhost:8080/ || exit 1
ENTRYPOINT frametree-server --listen=127.0.0.1:50051
