#!/usr/bin/env bash
# Build the service image on a machine whose Docker engine cannot pull images (CI):
#
#   scripts/docker-build.sh [-t TAG] [--lb-tag TAG|--no-lb] [--base IMAGE]
#                           [--wheelhouse auto|always|never] [-- EXTRA DOCKER BUILD ARGS...]
#
# 1. the base: IMAGE, or scripts/docker-base-image.sh's Debian image (cached by tag);
# 2. whether pip inside a container reaches the package index (auto: a quick probe); if not,
#    a wheelhouse of the pinned wheels for the base's Python, downloaded by the host's pip
#    into ./wheelhouse/ of the build context;
# 3. `docker build` of the repository's one Dockerfile, only build arguments differing from
#    the users' `docker compose up --build`;
# 4. the Swarm stack's balancer, `dualgrasp-lb:latest` (deploy/haproxy/: Debian's haproxy
#    on the same base; DUALGRASP_LB_IMAGE or --lb-tag names it, --no-lb skips it).
# EXTRA DOCKER BUILD ARGS go to both builds (e.g. --build-arg BUILD_ID=x, which labels the
# images and the leftover build stage `dualgrasp.build-id=x`).
# Prints timings on stderr and the image tag on the last line of stdout.
set -euo pipefail
cd "$(dirname "$0")/.."

tag="${DUALGRASP_IMAGE:-dualgrasp:local}"
lb_tag="${DUALGRASP_LB_IMAGE:-dualgrasp-lb:latest}"
base="${DUALGRASP_BASE_IMAGE:-}"
wheelhouse_mode="${DUALGRASP_WHEELHOUSE_MODE:-auto}"
python="${PYTHON:-python3}"
while [ $# -gt 0 ]; do
  case "$1" in
    -t|--tag) tag="$2"; shift 2 ;;
    --lb-tag) lb_tag="$2"; shift 2 ;;
    --no-lb) lb_tag=""; shift ;;
    --base) base="$2"; shift 2 ;;
    --wheelhouse) wheelhouse_mode="$2"; shift 2 ;;
    --) shift; break ;;
    *) echo "usage: $0 [-t TAG] [--lb-tag TAG|--no-lb] [--base IMAGE] [--wheelhouse auto|always|never] [-- ARGS]" >&2
       exit 2 ;;
  esac
done

log() { printf 'docker-build: %s\n' "$*" >&2; }
now() { date +%s; }
t0=$(now)

if [ -z "$base" ]; then
  base="$(bash scripts/docker-base-image.sh | tail -n 1)"
fi
docker image inspect "$base" >/dev/null 2>&1 || { log "base image $base not found"; exit 1; }
log "base image $base ($(( $(now) - t0 )) s)"

use_wheelhouse=0
case "$wheelhouse_mode" in
  always) use_wheelhouse=1 ;;
  never) ;;
  auto)
    t=$(now)
    # The same network a build step gets (the default bridge), asked through pip itself.
    if docker run --rm "$base" sh -c 'python3 -m venv /tmp/probe >/dev/null 2>&1 \
        && /tmp/probe/bin/pip download --quiet --no-deps --retries 0 --timeout 10 \
           --dest /tmp/probe/d pip >/dev/null 2>&1'; then
      log "pip inside a container reaches the package index ($(( $(now) - t )) s)"
    else
      log "pip inside a container cannot reach the package index ($(( $(now) - t )) s): wheelhouse"
      use_wheelhouse=1
    fi ;;
  *) log "--wheelhouse must be auto, always or never"; exit 2 ;;
esac

build_args=(--build-arg "BASE_IMAGE=$base")
if [ "$use_wheelhouse" = 1 ]; then
  t=$(now)
  # Wheels for the base's interpreter and C library, whatever the host runs.
  read -r pyver glibc machine < <(docker run --rm "$base" python3 -c \
    'import platform, sys; print("%d.%d" % sys.version_info[:2], platform.libc_ver()[1], platform.machine())')
  platforms=()
  for minor in $(seq 5 "${glibc#2.}"); do platforms+=(--platform "manylinux_2_${minor}_${machine}"); done
  platforms+=(--platform "manylinux2014_${machine}" --platform "manylinux2010_${machine}" \
              --platform "manylinux1_${machine}")
  reqs="$("$python" -c 'import tomllib
d = tomllib.load(open("pyproject.toml", "rb"))
p = d["project"]
print("\n".join(p["dependencies"] + p["optional-dependencies"]["service"] + d["build-system"]["requires"]))')"
  if [ ! -e wheelhouse ]; then
    # Ours for this build only: a plain `docker compose up --build` would send it along.
    trap 'rm -rf wheelhouse' EXIT
  fi
  mkdir -p wheelhouse
  # shellcheck disable=SC2086
  "$python" -m pip download --quiet --disable-pip-version-check --dest wheelhouse \
    --only-binary=:all: --implementation cp --python-version "$pyver" \
    --abi "cp${pyver/./}" "${platforms[@]}" -c constraints.txt $reqs
  log "wheelhouse for CPython $pyver, glibc $glibc, $machine: $(find wheelhouse -name '*.whl' | wc -l) wheels, $(du -sh wheelhouse | cut -f1) ($(( $(now) - t )) s)"
  build_args+=(--build-arg WHEELHOUSE=1)
fi

t=$(now)
docker build --quiet "${build_args[@]}" -t "$tag" "$@" . >/dev/null
size=$(docker image inspect --format '{{.Size}}' "$tag")
log "docker build $tag: $(( $(now) - t )) s, image $(( size / 1000000 )) MB"
if [ -n "$lb_tag" ]; then
  t=$(now)
  # apt inside the build fetches haproxy from the base's own mirror (as debootstrap did).
  docker build --quiet --build-arg "BASE_IMAGE=$base" -t "$lb_tag" "$@" deploy/haproxy >/dev/null
  log "docker build $lb_tag: $(( $(now) - t )) s"
fi
log "total $(( $(now) - t0 )) s"
printf '%s\n' "$tag"
