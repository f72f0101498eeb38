# Shared by scripts/test-container, scripts/test-fresh and scripts/test-deploy (sourced, not run):
# step/info/die output, a private rootful podman instance, interruptible long steps, and the bare
# Debian base image made with mmdebstrap from this machine's own apt sources (cached per week).
#
# The sourcing script sets NAME (for messages) and WORK (an empty private directory) first, then
# calls container_init; on exit it calls stop_background and container_teardown.

T0=$(date +%s)
STEP_T0=$T0
TIMINGS=()
step() {
  local now
  now=$(date +%s)
  echo "==> [+$((now - T0))s] $*"
  STEP_T0=$now
}
info() { echo "    $*"; }
die() {
  echo "$NAME: FAILED: $*" >&2
  exit 1
}
since_step() { echo $(($(date +%s) - STEP_T0)); }

readonly BASE_IMAGE="docker.io/library/debian:bookworm-slim" # the Dockerfile's FROM
CACHE_DIR="${XDG_CACHE_HOME:-$HOME/.cache}/frametree"

# container_init: private storage root, run root, temp dir and lock files under $WORK, so a run
# cannot touch (or be confused by) any other image, container or volume on the machine, and two
# runs at once do not collide. The fixes these machines need: runc, explicit ulimits, no systemd;
# netavark + aardvark-dns so that containers on one network resolve each other by name.
container_init() {
  [[ "$(id -u)" -eq 0 ]] || die "needs root (rootful podman; rootless is not set up on these machines)"
  mkdir -p "$WORK/root" "$WORK/runroot" "$WORK/tmp" "$CACHE_DIR"
  cat >"$WORK/containers.conf" <<EOF
[containers]
default_ulimits = ["nofile=20000:20000", "nproc=32768:32768"]
[engine]
runtime = "runc"
cgroup_manager = "cgroupfs"
events_logger = "file"
lock_type = "file"
tmp_dir = "$WORK/tmp"
[network]
network_backend = "netavark"
network_config_dir = "$WORK/networks"
EOF
  export CONTAINERS_CONF="$WORK/containers.conf"
}
# Every podman call is bounded: PM_TIMEOUT seconds (default 120), set per call for long ones.
pm() { timeout "${PM_TIMEOUT:-120}" podman --root "$WORK/root" --runroot "$WORK/runroot" "$@"; }

# The long steps (mmdebstrap, podman build, a test run) run in the background while the script
# waits, so that a signal acts at once (bash runs traps only between foreground commands).
BG_PID=""
interruptible() {
  local rc=0
  "$@" &
  BG_PID=$!
  wait "$BG_PID" || rc=$?
  BG_PID=""
  return "$rc"
}
descendants() {
  local child
  for child in $(ps -o pid= --ppid "$1" 2>/dev/null); do
    echo "$child"
    descendants "$child"
  done
}
stop_background() { # TERM to the background step's process tree; KILL what is left after 30 s
  [[ -n "$BG_PID" ]] && kill -0 "$BG_PID" 2>/dev/null || return 0
  echo "==> interrupted: stopping the running step"
  local pids p i alive
  pids="$BG_PID $(descendants "$BG_PID")"
  kill -TERM $pids 2>/dev/null
  for ((i = 0; i < 60; i++)); do
    alive=0
    for p in $pids; do kill -0 "$p" 2>/dev/null && {
      alive=1
      break
    }; done
    [[ $alive -eq 1 ]] || break
    sleep 0.5
  done
  kill -KILL $pids 2>/dev/null
  wait "$BG_PID" 2>/dev/null
}

# container_teardown: removes every image left in the private root, unmounts what is still
# mounted below $WORK (deepest first) and deletes it. Returns 1 if something stayed mounted.
container_teardown() {
  PM_TIMEOUT=120 pm rmi --all --force >/dev/null 2>&1
  awk -v w="$WORK/" 'index($5, w) == 1 { print $5 }' /proc/self/mountinfo | sort -r |
    while read -r m; do umount "$m" 2>/dev/null || umount -l "$m"; done
  if awk -v w="$WORK/" 'index($5, w) == 1 { found = 1 } END { exit !found }' /proc/self/mountinfo; then
    echo "$NAME: could not unmount everything under $WORK; left in place" >&2
    return 1
  fi
  rm -rf "$WORK"
  [[ -z "${TARBALL_TMP:-}" ]] || rm -f "$TARBALL_TMP"
}

# base_image USE_CACHE: makes the bare Debian bookworm minbase (what mmdebstrap --variant=minbase
# installs: the essential packages and apt, nothing else) and imports it as $BASE_IMAGE.
# Cached in $CACHE_DIR, keyed on the ISO week (security updates at most a week old) and on all
# that shapes the tarball (sources, options, mmdebstrap version); USE_CACHE=0 builds it afresh.
TARBALL_TMP=""
base_image() {
  local use_cache=$1 sources=()
  if [[ -f /etc/apt/sources.list.d/debian.sources ]]; then
    # deb822: one "deb URI SUITE main" per suite of each stanza.
    mapfile -t sources < <(awk '/^URIs:/ { u = $2 } /^Suites:/ { for (i = 2; i <= NF; i++) print "deb " u " " $i " main" }' \
      /etc/apt/sources.list.d/debian.sources)
  fi
  if [[ ${#sources[@]} -eq 0 && -f /etc/apt/sources.list ]]; then
    mapfile -t sources < <(awk '$1 == "deb" && $0 ~ /bookworm/ { print "deb " $2 " " $3 " main" }' /etc/apt/sources.list)
  fi
  [[ ${#sources[@]} -gt 0 ]] || die "found no Debian apt sources on this machine"
  local args=(
    --variant=minbase --hook-dir=/usr/share/mmdebstrap/hooks/merged-usr
    --dpkgopt='path-exclude=/usr/share/man/*' --dpkgopt='path-exclude=/usr/share/doc/*'
    --dpkgopt='path-include=/usr/share/doc/*/copyright' --dpkgopt='path-exclude=/usr/share/locale/*'
    --aptopt='Acquire::Languages "none"'
  )
  local key tarball t0
  key=$(printf '%s\n' "${sources[@]}" "${args[@]}" "$(mmdebstrap --version 2>/dev/null)" |
    sha256sum | cut -c1-12)
  tarball="$CACHE_DIR/debian-bookworm-minbase-$(date -u +%G-W%V)-$key.tar"
  t0=$(date +%s)
  if [[ $use_cache -eq 1 && -f "$tarball" ]] && tarball_ok "$tarball"; then
    info "cached: $tarball"
  else
    [[ $use_cache -eq 1 && -f "$tarball" ]] && info "cached tarball is damaged; rebuilding it"
    info "mmdebstrap from: ${sources[*]}"
    TARBALL_TMP=$(mktemp "$CACHE_DIR/.debian-bookworm.XXXXXX.tar")
    if ! interruptible timeout 900 mmdebstrap "${args[@]}" bookworm "$TARBALL_TMP" "${sources[@]}" \
      >"$WORK/mmdebstrap.log" 2>&1; then
      tail -n 30 "$WORK/mmdebstrap.log" >&2
      die "mmdebstrap failed (or took over 900s)"
    fi
    tarball_ok "$TARBALL_TMP" || die "mmdebstrap produced an incomplete tarball"
    if [[ $use_cache -eq 1 ]]; then
      mv -f "$TARBALL_TMP" "$tarball" # atomic: a concurrent run sees the old file or the new one
      TARBALL_TMP=""
      # Drop the tarballs of earlier weeks or other sources.
      find "$CACHE_DIR" -maxdepth 1 -name 'debian-bookworm-minbase-*.tar' ! -name "${tarball##*/}" \
        -mtime +7 -delete 2>/dev/null || true
    else
      tarball=$TARBALL_TMP
    fi
    info "built in $(($(date +%s) - t0))s: $(du -h "$tarball" | cut -f1)"
    TIMINGS+=("mmdebstrap $(($(date +%s) - t0))s")
  fi
  PM_TIMEOUT=300 pm import --quiet --change 'CMD ["bash"]' "$tarball" "$BASE_IMAGE" >/dev/null ||
    die "podman import of the base tarball failed"
}
tarball_ok() { # a complete, readable tarball of a Debian system with apt
  local list
  list=$(tar -tf "$1" 2>/dev/null) || return 1
  grep -qxE '\./(usr/)?bin/apt-get' <<<"$list" && grep -qx '\./etc/debian_version' <<<"$list"
}
