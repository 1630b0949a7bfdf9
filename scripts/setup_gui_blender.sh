#!/usr/bin/env bash
# Build (once) and cache a Debian trixie chroot holding Blender 4.3, Xvfb, ImageMagick and
# numpy, for the real-Blender GUI test (tests/gui/, scripts/run_gui_test.sh).
#
#   scripts/setup_gui_blender.sh            # build if missing, else verify the cache (seconds)
#   scripts/setup_gui_blender.sh --rebuild  # throw the cache away and build again
#
# Needs root (debootstrap, chroot, mount) and the Debian mirror this machine's apt sources name.
# The chroot lives in $GUI_BLENDER_CACHE (default: <repo>/.cache/gui-blender/root); a stamp file
# marks a finished build, so an interrupted build is detected and redone. Idempotent: a second
# run only checks that the cached Blender starts.  Nothing stays mounted when it exits.
set -euo pipefail

REPO="$(cd "$(dirname "$(readlink -f "${BASH_SOURCE[0]}")")/.." && pwd)"
CACHE="${GUI_BLENDER_CACHE:-$REPO/.cache/gui-blender}"
ROOT="$CACHE/root"
STAMP="$CACHE/ready"
SUITE="${GUI_BLENDER_SUITE:-trixie}"
PACKAGES="blender python3-numpy xvfb xauth imagemagick"
t0=$(date +%s%N)
elapsed() { local ms=$(( ($(date +%s%N) - t0) / 1000000 )); printf "%d.%01d" $((ms / 1000)) $(((ms % 1000) / 100)); }

log() { echo "setup_gui_blender: $*" >&2; }
die() { log "error: $*"; exit 1; }

[ "$(id -u)" = 0 ] || die "needs root (debootstrap, chroot, mount)"

unmount_all() {
    # Everything mounted below ROOT, deepest first.
    local m
    [ -d "$ROOT" ] || return 0
    local real; real="$(readlink -f "$ROOT")"
    for m in $(awk -v r="$real/" 'index($2, r) == 1 {print $2}' /proc/mounts | sort -r); do
        umount -l "$m" 2>/dev/null || true
    done
}
trap unmount_all EXIT

mount_all() {
    local d
    for d in proc dev; do
        mountpoint -q "$ROOT/$d" || mount --bind "/$d" "$ROOT/$d"
    done
}

if [ "${1:-}" = "--rebuild" ]; then
    unmount_all
    rm -rf "$ROOT" "$STAMP"
fi

if [ -f "$STAMP" ] && [ -x "$ROOT/usr/bin/blender" ]; then
    mount_all
    ver=$(chroot "$ROOT" /usr/bin/env -i HOME=/root PATH=/usr/bin:/bin blender -b --factory-startup \
          --python-expr "import bpy, numpy; print('VERSION', bpy.app.version_string, numpy.__version__)" \
          2>/dev/null | awk '/^VERSION/{print $2, $3}')
    [ -n "$ver" ] || die "cached chroot at $ROOT does not start blender; run with --rebuild"
    log "cached: blender $ver in $ROOT ($(elapsed) s)"
    exit 0
fi

# ---------------------------------------------------------------- cold build
log "building $SUITE chroot in $ROOT (about a minute, 1.8 GB)"
unmount_all
rm -rf "$ROOT" "$STAMP"
mkdir -p "$CACHE"
if ! command -v debootstrap >/dev/null; then
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq debootstrap >/dev/null
fi
MIRROR="${GUI_BLENDER_MIRROR:-$(awk '/^URIs:/{print $2; exit}' /etc/apt/sources.list.d/debian.sources 2>/dev/null || true)}"
[ -n "$MIRROR" ] || MIRROR="$(awk '/^deb /{print $2; exit}' /etc/apt/sources.list 2>/dev/null || true)"
[ -n "$MIRROR" ] || die "no Debian mirror found in this machine's apt sources"
debootstrap --variant=minbase "$SUITE" "$ROOT" "$MIRROR" >"$CACHE/debootstrap.log" 2>&1 \
    || { tail -20 "$CACHE/debootstrap.log" >&2; die "debootstrap failed (log: $CACHE/debootstrap.log)"; }
mount_all
chroot "$ROOT" /usr/bin/env -i HOME=/root PATH=/usr/sbin:/usr/bin:/sbin:/bin DEBIAN_FRONTEND=noninteractive \
    sh -c "apt-get update -qq && apt-get install -y -qq --no-install-recommends $PACKAGES && apt-get clean" \
    >"$CACHE/apt.log" 2>&1 \
    || { tail -20 "$CACHE/apt.log" >&2; die "installing $PACKAGES in the chroot failed (log: $CACHE/apt.log)"; }
ver=$(chroot "$ROOT" /usr/bin/env -i HOME=/root PATH=/usr/bin:/bin blender -b --factory-startup \
      --python-expr "import bpy, numpy; print('VERSION', bpy.app.version_string, numpy.__version__)" \
      2>/dev/null | awk '/^VERSION/{print $2, $3}')
[ -n "$ver" ] || die "blender does not start in the new chroot"
case "$ver" in
    4.[2-9]*|[5-9].*) ;;
    *) die "blender $ver in $SUITE is older than 4.2 (extensions need 4.2+)" ;;
esac
echo "$ver" >"$STAMP"
log "built: blender $ver in $ROOT ($(elapsed) s)"
