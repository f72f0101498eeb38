#!/usr/bin/env bash
# The one list of Debian 12 packages frametree needs, by purpose. Idempotent: installs only what
# is missing, with apt-get (as root, or through sudo).
#
#   scripts/install-deps.sh [build] [test] [runtime] [etcd] [bench] [container] [deploy] [clang]
#                           [fuzz] [web] [all]
#   (no argument = build + test)
set -euo pipefail

BUILD_PKGS=(
  build-essential cmake ninja-build ccache pkg-config
  libabsl-dev libprotobuf-dev protobuf-compiler libgrpc++-dev protobuf-compiler-grpc grpc-proto
  libsqlite3-dev zlib1g-dev nlohmann-json3-dev libyaml-cpp-dev libssl-dev
)
TEST_PKGS=(
  libgtest-dev libgmock-dev clang-format python3 python3-grpcio python3-grpc-tools
  python3-protobuf python3-h2 openssl etcd-server etcd-client libeigen3-dev mount
  python3-numpy pybind11-dev python3-pybind11 python3-pytest python3-setuptools python3-venv
  python3-pip python3-wheel python3-dev
  libcpp-httplib-dev libbrotli-dev libwebsocketpp-dev libasio-dev chromium
)
RUNTIME_PKGS=(
  libgrpc++1.51 libgrpc29 libprotobuf32 libabsl20220623 libsqlite3-0 zlib1g libssl3 ca-certificates
)
# The etcd image of deploy/ (deploy/etcd.Dockerfile): Debian's etcd 3.4 server and etcdctl.
ETCD_PKGS=(
  etcd-server etcd-client
)
BENCH_PKGS=(
  libbenchmark-dev libeigen3-dev libtf2-dev valgrind etcd-server etcd-client
  ros-core libtf2-ros-dev python3 openssl
)
# clang 14 and its sanitizer runtimes (scripts/test --clang, --tsan; the fuzzers).
CLANG_PKGS=(
  clang libclang-rt-14-dev
)
# netavark (with iptables) and aardvark-dns: the network backend under which containers on one
# network resolve each other by name (the CNI default here has no DNS plugin).
CONTAINER_PKGS=(
  podman buildah fuse-overlayfs slirp4netns uidmap mmdebstrap runc openssl
  netavark aardvark-dns iptables
)
# The Compose deployment and `podman kube play` of the Kubernetes manifests (catatonit is its
# pause binary). The schema check of the manifests also needs npm (see K8S_SCHEMA_DIR below).
DEPLOY_PKGS=(
  "${CONTAINER_PKGS[@]}" podman-compose catatonit
)
# frametree-web (web/) alone: its HTTP and WebSocket libraries and chromium for its browser
# test (web.browser), as in the test set; its npm packages below (WEB_NODE_DIR).
WEB_PKGS=(
  libcpp-httplib-dev libbrotli-dev libwebsocketpp-dev libasio-dev chromium
)

want=()
sets=("$@")
[ ${#sets[@]} -gt 0 ] || sets=(build test)
for s in "${sets[@]}"; do
  case "$s" in
    build) want+=("${BUILD_PKGS[@]}") ;;
    test) want+=("${TEST_PKGS[@]}") ;;
    runtime) want+=("${RUNTIME_PKGS[@]}") ;;
    etcd) want+=("${ETCD_PKGS[@]}") ;;
    bench) want+=("${BENCH_PKGS[@]}") ;;
    container) want+=("${CONTAINER_PKGS[@]}") ;;
    deploy) want+=("${DEPLOY_PKGS[@]}") ;;
    clang | fuzz) want+=("${CLANG_PKGS[@]}") ;;
    web) want+=("${WEB_PKGS[@]}") ;;
    all) want+=("${BUILD_PKGS[@]}" "${TEST_PKGS[@]}" "${RUNTIME_PKGS[@]}" "${BENCH_PKGS[@]}" "${DEPLOY_PKGS[@]}" "${CLANG_PKGS[@]}") ;;
    *) echo "install-deps.sh: unknown set '$s' (build, test, runtime, etcd, bench, container, deploy, clang, fuzz, all)" >&2; exit 2 ;;
  esac
done

# npm (for the Dockerfile linter) may come from Debian or from a Node.js the machine already has;
# Debian's npm conflicts with a non-Debian nodejs, so ask for it only when no npm is on PATH.
for s in "${sets[@]}"; do
  if [[ "$s" == test || "$s" == all ]] && ! command -v npm >/dev/null 2>&1; then want+=(npm); fi
done

# The Dockerfile linter used by tests/lint, from npm's registry (not packaged by Debian), pinned.
DOCKERFILE_UTILS_VERSION=0.16.3
want_linter=0
for s in "${sets[@]}"; do
  [[ "$s" == test || "$s" == all ]] && want_linter=1
done
linter_ok() {
  command -v dockerfile-utils >/dev/null 2>&1 &&
    [[ "$(dockerfile-utils --version 2>/dev/null)" == *" version $DOCKERFILE_UTILS_VERSION "* ]]
}

# etcd's own .proto files, for the descriptor comparison test (etcd.protos): unpacked from
# Debian's Go source packages, not installed (see scripts/fetch-etcd-protos).
# Not fatal: without them that one test is skipped, saying why.
if [ $want_linter -eq 1 ]; then
  bash "$(dirname "$0")/fetch-etcd-protos" ||
    echo "install-deps.sh: could not fetch etcd's protos; ctest etcd.protos will be skipped" >&2
fi

# The Kubernetes API schemas for the manifest check of scripts/test-deploy (npm's
# kubernetes-models, pinned with its dependencies by scripts/k8s-schema/package-lock.json).
K8S_SCHEMA_DIR=/usr/local/share/frametree/k8s-schema
want_k8s_schema=0
for s in "${sets[@]}"; do
  [[ "$s" == deploy || "$s" == all ]] && want_k8s_schema=1
done
if [ $want_k8s_schema -eq 1 ] && [ $want_linter -eq 0 ] && ! command -v npm >/dev/null 2>&1; then
  want+=(npm)
fi
k8s_schema_ok() {
  cmp -s "$(dirname "$0")/k8s-schema/package-lock.json" "$K8S_SCHEMA_DIR/package-lock.json" &&
    [ -d "$K8S_SCHEMA_DIR/node_modules/kubernetes-models" ]
}

# The web page's and the web tests' npm packages (three, dagre, esbuild, @foxglove/ws-protocol,
# puppeteer-core, ws), pinned with their dependencies by web/package-lock.json, installed with
# `npm ci` outside the repository; web/CMakeLists.txt finds them there.
WEB_NODE_DIR=/usr/local/share/frametree/web-node-modules
want_web=0
for s in "${sets[@]}"; do
  [[ "$s" == web || "$s" == test || "$s" == all ]] && want_web=1
done
if [ $want_web -eq 1 ]; then
  command -v npm >/dev/null 2>&1 || want+=(npm)
fi
# installed-package-lock.json is written only after `npm ci` succeeded: the stamp of a
# complete install of exactly this lockfile.
web_npm_ok() {
  cmp -s "$(dirname "$0")/../web/package-lock.json" "$WEB_NODE_DIR/installed-package-lock.json"
}

missing=()
for p in "${want[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q '^install ok installed$'; then
    missing+=("$p")
  fi
done
if [ ${#missing[@]} -eq 0 ] && { [ $want_linter -eq 0 ] || linter_ok; } &&
  { [ $want_k8s_schema -eq 0 ] || k8s_schema_ok; } && { [ $want_web -eq 0 ] || web_npm_ok; }; then
  exit 0
fi

SUDO=()
if [ "$(id -u)" -ne 0 ]; then
  command -v sudo >/dev/null || { echo "install-deps.sh: need root or sudo to install: ${missing[*]}" >&2; exit 1; }
  SUDO=(sudo)
fi
if [ ${#missing[@]} -gt 0 ]; then
  echo "install-deps.sh: installing ${missing[*]}" >&2
  export DEBIAN_FRONTEND=noninteractive
  "${SUDO[@]}" apt-get update -qq
  # dpkg's progress (thousands of lines on a fresh machine) goes to a log, shown on failure.
  log=$(mktemp /tmp/frametree-install-deps.XXXXXX)
  if ! "${SUDO[@]}" apt-get install -y -qq --no-install-recommends -o Dpkg::Use-Pty=0 \
    "${missing[@]}" >"$log" 2>&1; then
    tail -n 40 "$log" >&2
    echo "install-deps.sh: apt-get install failed (the whole log: $log)" >&2
    exit 1
  fi
  echo "install-deps.sh: installed $(grep -c '^Setting up ' "$log") packages" >&2
  rm -f "$log"
fi
if [ $want_linter -eq 1 ] && ! linter_ok; then
  echo "install-deps.sh: installing dockerfile-utils@$DOCKERFILE_UTILS_VERSION with npm" >&2
  "${SUDO[@]}" npm install -g --no-fund --no-audit "dockerfile-utils@$DOCKERFILE_UTILS_VERSION"
fi
if [ $want_k8s_schema -eq 1 ] && ! k8s_schema_ok; then
  echo "install-deps.sh: installing the Kubernetes API schemas (npm ci) in $K8S_SCHEMA_DIR" >&2
  "${SUDO[@]}" install -D -m 644 -t "$K8S_SCHEMA_DIR" "$(dirname "$0")/k8s-schema/package.json" \
    "$(dirname "$0")/k8s-schema/package-lock.json"
  "${SUDO[@]}" npm ci --prefix "$K8S_SCHEMA_DIR" --no-fund --no-audit --omit=dev >/dev/null
fi
if [ $want_web -eq 1 ] && ! web_npm_ok; then
  echo "install-deps.sh: installing the web page's npm packages (npm ci) in $WEB_NODE_DIR" >&2
  "${SUDO[@]}" install -D -m 644 -t "$WEB_NODE_DIR" "$(dirname "$0")/../web/package.json" \
    "$(dirname "$0")/../web/package-lock.json"
  "${SUDO[@]}" rm -f "$WEB_NODE_DIR/installed-package-lock.json"
  "${SUDO[@]}" npm ci --prefix "$WEB_NODE_DIR" --no-fund --no-audit >/dev/null
  "${SUDO[@]}" cp "$WEB_NODE_DIR/package-lock.json" "$WEB_NODE_DIR/installed-package-lock.json"
fi
