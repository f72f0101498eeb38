#!/usr/bin/env bash
# Checks the project's own rules for its Dockerfile, the ones a generic linter does not know:
# Debian base through scripts/install-deps.sh, a lean non-root runtime stage, the port, the store
# volume, a health check through the project's CLI and the server's entry point.
#
#   check-dockerfile-policy.sh DOCKERFILE      exit 0 iff every rule holds; lists each violation
set -euo pipefail

file=${1:?usage: check-dockerfile-policy.sh DOCKERFILE}
[[ -f "$file" ]] || { echo "no such Dockerfile: $file" >&2; exit 1; }

# One instruction per line: join continuation lines, drop comments and blank lines.
mapfile -t all < <(sed -e '/^[[:space:]]*#/d' "$file" | sed -e ':a' -e '/\\$/N; s/\\\n/ /; ta' |
  sed -e 's/[[:space:]]\+/ /g' -e 's/^ //' -e 's/ $//' | grep -v '^$')

# The instructions of the final stage (the image that runs).
last_from=0
for i in "${!all[@]}"; do
  [[ "${all[$i]^^}" == FROM\ * ]] && last_from=$i
done
final=("${all[@]:$last_from}")

failures=0
fail() { echo "$file: $*" >&2; failures=$((failures + 1)); }
has() {  # has REGEX INSTRUCTION...: some instruction matches the extended regex
  local re=$1 line
  shift
  for line in "$@"; do [[ "$line" =~ $re ]] && return 0; done
  return 1
}

froms=0
for line in "${all[@]}"; do
  if [[ "$line" =~ ^FROM\ ([^ ]+) ]]; then
    froms=$((froms + 1))
    [[ "${BASH_REMATCH[1]}" == debian:bookworm-slim ]] ||
      fail "every stage must start FROM debian:bookworm-slim, not ${BASH_REMATCH[1]}"
  fi
done
[[ $froms -ge 2 ]] || fail "needs a multi-stage build (a build stage and a runtime stage)"

has '^RUN .*scripts/install-deps\.sh build( |$)' "${all[@]:0:$last_from}" ||
  fail "the build stage must install the 'build' set with scripts/install-deps.sh"
has '^RUN .*-DFRAMETREE_BUILD_TESTS=OFF' "${all[@]}" ||
  fail "the build stage must configure with -DFRAMETREE_BUILD_TESTS=OFF"
has '^RUN .*--build .* -j ?2 .*--target frametree-server frametree' "${all[@]}" ||
  fail "the build stage must build only frametree-server and frametree, with -j2"

has '^RUN .*install-deps\.sh runtime( |$)' "${final[@]}" ||
  fail "the runtime stage must install the 'runtime' set with scripts/install-deps.sh"
has 'install-deps\.sh (build|test|bench|all)' "${final[@]}" &&
  fail "the runtime stage must not install build, test or bench packages"
has '^COPY --from=[^ ]+ .*frametree-server' "${final[@]}" ||
  fail "the runtime stage must copy frametree-server from the build stage"

user=""
for line in "${final[@]}"; do
  [[ "$line" =~ ^USER\ ([^ ]+) ]] && user=${BASH_REMATCH[1]}
done
user=${user%%:*}
[[ -n "$user" && "$user" != root && "$user" != 0 ]] ||
  fail "the runtime stage must switch to a non-root USER (found '${user:-none}')"

has '^EXPOSE (.* )?50051(/tcp)?( |$)' "${final[@]}" || fail "the runtime stage must EXPOSE 50051"
has '^VOLUME .*/var/lib/frametree' "${final[@]}" ||
  fail "the store directory /var/lib/frametree must be a VOLUME"
has '^HEALTHCHECK .*CMD \[ ?"frametree", ?"health"' "${final[@]}" ||
  fail "HEALTHCHECK must run the project's CLI in exec form: CMD [\"frametree\", \"health\"]"
has '^ENTRYPOINT \[ ?"frametree-server" ?\]$' "${final[@]}" ||
  fail "ENTRYPOINT must be [\"frametree-server\"] (exec form: the server is PID 1 and gets SIGTERM)"
has '^CMD \[.*"--listen=0\.0\.0\.0:50051"' "${final[@]}" ||
  fail "CMD must make the server listen on 0.0.0.0:50051"
has '^CMD \[.*"--store=/var/lib/frametree/' "${final[@]}" ||
  fail "CMD must keep the store on the volume (--store=/var/lib/frametree/...)"
has '^STOPSIGNAL ' "${final[@]}" && ! has '^STOPSIGNAL (SIGTERM|15)$' "${final[@]}" &&
  fail "the server shuts down gracefully on SIGTERM: do not change STOPSIGNAL"

has '(curl|wget) |^ADD +https?:' "${all[@]}" &&
  fail "no downloads in the image build: packages come from Debian through install-deps.sh"

if [[ $failures -gt 0 ]]; then
  echo "$file: $failures policy violation(s)" >&2
  exit 1
fi
echo "$file: all Dockerfile policy rules hold"
