#!/usr/bin/env bash
# Make a Docker base image with Python 3 from Debian's packages, for machines that have a
# Docker engine but no registry to pull `python:3.12-slim` from (CI, air-gapped hosts).
#
#   scripts/docker-base-image.sh [--force] [TAG]
#
# The distribution and mirror are the ones this machine's own apt configuration names
# (read through `apt-get indextargets` at run time), so the image holds exactly what apt on
# the host would install. debootstrap (minbase) + python3, python3-venv, ca-certificates,
# then `docker import`. Prints the tag on the last line of stdout.
#
# The image is cached by tag: an existing TAG is reused unless --force is given, so several
# builds (and test runs) on one machine pay for debootstrap once. Default TAG:
# dualgrasp-base:<codename>, e.g. dualgrasp-base:bookworm; remove it with `docker rmi`.
set -euo pipefail

force=0
if [ "${1:-}" = "--force" ]; then
  force=1
  shift
fi

log() { printf 'docker-base-image: %s\n' "$*" >&2; }
die() { log "error: $*"; exit 1; }

# shellcheck disable=SC1091
codename="$(. /etc/os-release && printf '%s' "${VERSION_CODENAME:-}")"

# Every binary-package index apt is configured with: "URI RELEASE". The distribution's own
# suite is the one named like the host's release (not -updates, -security, or a third party).
# shellcheck disable=SC2016  # $(...) are apt's own placeholders, not the shell's
targets="$(apt-get indextargets --format '$(REPO_URI) $(RELEASE)' \
  'Identifier: Packages' 'Component: main' 2>/dev/null | sort -u || true)"
[ -n "$targets" ] || die "apt names no 'main' package index (run apt-get update?)"
mirror=""
suite=""
while read -r uri release; do
  if [ -n "$codename" ] && [ "$release" = "$codename" ]; then
    mirror="$uri"
    suite="$release"
    break
  fi
done <<<"$targets"
if [ -z "$suite" ]; then
  # No codename match (e.g. sources name "stable"): the first suite without a pocket suffix.
  while read -r uri release; do
    case "$release" in
      *-*) ;;
      *) mirror="$uri"; suite="$release"; break ;;
    esac
  done <<<"$targets"
fi
[ -n "$suite" ] || die "no distribution suite found among apt's sources: $targets"

tag="${1:-${DUALGRASP_BASE_TAG:-dualgrasp-base:${codename:-$suite}}}"

if [ "$force" = 0 ] && docker image inspect "$tag" >/dev/null 2>&1; then
  log "reusing existing image $tag (--force to rebuild)"
  printf '%s\n' "$tag"
  exit 0
fi

[ "$(id -u)" = 0 ] || die "debootstrap needs root"
if ! command -v debootstrap >/dev/null 2>&1; then
  log "installing debootstrap with apt-get"
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq debootstrap >/dev/null \
    || { apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq debootstrap >/dev/null; }
fi

arch="$(dpkg --print-architecture)"
root="$(mktemp -d "${TMPDIR:-/var/tmp}/dualgrasp-rootfs.XXXXXX")"
cleanup() {
  # debootstrap mounts /proc and /sys inside the target; a failure can leave them mounted.
  if command -v findmnt >/dev/null 2>&1; then
    { findmnt -R -n -o TARGET "$root" 2>/dev/null || true; } | sort -r | while read -r m; do
      [ "$m" = "$root" ] || umount -l "$m" 2>/dev/null || true
    done
  fi
  rm -rf --one-file-system "$root" "$root.log"
}
trap cleanup EXIT

log "debootstrap $suite ($arch) from the host's apt mirror into $root"
start=$(date +%s)
debootstrap --variant=minbase --arch="$arch" --components=main \
  --include=python3,python3-venv,ca-certificates \
  "$suite" "$root" "$mirror" >"$root.log" 2>&1 \
  || { tail -n 30 "$root.log" >&2; rm -f "$root.log"; die "debootstrap failed"; }
rm -f "$root.log"
log "debootstrap took $(( $(date +%s) - start )) s"

pyver="$(chroot "$root" python3 -c 'import sys; print("%d.%d" % sys.version_info[:2])')"
chroot "$root" python3 -c 'import sys; sys.exit(sys.version_info < (3, 11))' \
  || die "$suite ships Python $pyver; dualgrasp needs >= 3.11"

# Package caches and documentation only take space in every image built on this one.
rm -rf "$root"/var/cache/apt/archives/*.deb "$root"/var/lib/apt/lists/* \
  "$root"/usr/share/doc/* "$root"/usr/share/man/* "$root"/usr/share/info/* \
  "$root"/var/log/*.log "$root"/var/cache/debconf/*-old

start=$(date +%s)
tar --numeric-owner --xattrs -C "$root" -c . | docker import \
  --change 'ENV LANG=C.UTF-8' \
  --change 'ENV PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin' \
  --change "LABEL org.opencontainers.image.description=\"Debian $suite minbase with Python $pyver (debootstrap)\"" \
  --change 'CMD ["python3"]' \
  - "$tag" >/dev/null
log "docker import took $(( $(date +%s) - start )) s: $tag (Python $pyver)"
printf '%s\n' "$tag"
