#!/usr/bin/env bash
# The real-Blender GUI test (tests/gui/): Blender 4.3 with its GUI under Xvfb, in the cached
# Debian trixie chroot of scripts/setup_gui_blender.sh.
#
#   scripts/run_gui_test.sh [OUT_DIR]      # default OUT_DIR: results/gui
#
# 1. sets the chroot up (cached) and copies the working tree's tracked and untracked files in;
# 2. builds the extension zip with Blender 4.3's own builder (`blender --command extension build`);
# 3. saves the test scene with that Blender in background mode (.blend files of 5.0 do not open
#    in 4.3);
# 4. runs the headless command line once for the timing comparison (`blender -b --python
#    scripts/plan_cameras.py`) and checks that the operators run synchronously under `blender -b`;
# 5. starts the GUI under Xvfb with tests/gui/gui_test.py, which installs the zip, clicks the
#    panel's buttons with simulated events and writes verdict.json and screenshots;
# 6. the same for an organic object through the whole flow (tests/gui/gui_scan_test.py:
#    verdict_scan.json, scan_*.png);
# and exits non-zero unless every check passed.  Needs root; nothing stays mounted afterwards.
set -euo pipefail

REPO="$(cd "$(dirname "$(readlink -f "${BASH_SOURCE[0]}")")/.." && pwd)"
OUT="$(mkdir -p "${1:-$REPO/results/gui}" && cd "${1:-$REPO/results/gui}" && pwd)"
CACHE="${GUI_BLENDER_CACHE:-$REPO/.cache/gui-blender}"
ROOT="$CACHE/root"
WORK=/tmp/parisian-gui            # inside the chroot
HOSTWORK="$ROOT$WORK"
TIMEOUT="${GUI_TEST_TIMEOUT:-300}"
log() { echo "run_gui_test: $*" >&2; }

"$REPO/scripts/setup_gui_blender.sh"

unmount_all() {
    local real m
    real="$(readlink -f "$ROOT")"
    for m in $(awk -v r="$real/" 'index($2, r) == 1 {print $2}' /proc/mounts | sort -r); do
        umount -l "$m" 2>/dev/null || true
    done
}
trap unmount_all EXIT
for d in proc dev; do mountpoint -q "$ROOT/$d" || mount --bind "/$d" "$ROOT/$d"; done
mkdir -p "$ROOT/dev/shm" 2>/dev/null || true

in_root() {  # run a command inside the chroot with a clean environment
    chroot "$ROOT" /usr/bin/env -i HOME=/root PATH=/usr/bin:/bin LANG=C.UTF-8 \
        BLENDER_USER_RESOURCES="$WORK/user" "$@"
}

# ---- 1. the source tree (tracked + untracked, not ignored; never the cache itself)
rm -rf "$HOSTWORK"
mkdir -p "$HOSTWORK/src" "$HOSTWORK/dist" "$HOSTWORK/out" "$HOSTWORK/user"
(cd "$REPO" && git ls-files -co --exclude-standard -z | grep -zv '^\.cache/' \
    | xargs -0 -r sh -c 'for f; do [ -f "$f" ] && printf "%s\0" "$f"; done' sh \
    | tar --null -T - -cf -) | tar -xf - -C "$HOSTWORK/src"
# the bundled wheels are downloaded, not tracked (scripts/fetch_wheels.sh, run by make venv)
[ -d "$REPO/wheels" ] || { log "FAIL: no wheels/ folder: run make venv first"; exit 1; }
cp -r "$REPO/wheels" "$HOSTWORK/src/"

# ---- 2. the extension zip, built by Blender 4.3's own builder
t0=$(date +%s%N)
in_root blender --command extension build --source-dir "$WORK/src" --output-dir "$WORK/dist" \
    >"$OUT/build.log" 2>&1 || { cat "$OUT/build.log" >&2; log "FAIL: the 4.3 builder refused the extension"; exit 1; }
ZIP=$(cd "$HOSTWORK/dist" && ls *.zip | head -1)
[ -n "$ZIP" ] || { log "FAIL: no zip built"; exit 1; }
log "built $ZIP with Blender 4.3's builder"

# ---- 3. the scene, saved by 4.3
in_root blender -b --factory-startup --python "$WORK/src/tests/gui/make_scene.py" -- \
    "$WORK/src" "$WORK/scene.blend" >"$OUT/make_scene.log" 2>&1 \
    || { tail -20 "$OUT/make_scene.log" >&2; log "FAIL: could not make the test scene"; exit 1; }

# ---- 4. headless timing and the synchronous path under blender -b
in_root blender -b --factory-startup --python "$WORK/src/scripts/plan_cameras.py" -- \
    --out "$WORK/out/headless_plan.json" --quiet >"$OUT/headless.log" 2>&1 \
    || { tail -20 "$OUT/headless.log" >&2; log "FAIL: headless command line"; exit 1; }
in_root blender -b "$WORK/scene.blend" --python "$WORK/src/tests/gui/background_check.py" -- \
    "$WORK/dist/$ZIP" "$WORK/out/background.json" >"$OUT/background.log" 2>&1 \
    || { tail -30 "$OUT/background.log" >&2; log "FAIL: operators under blender -b"; exit 1; }
rm -rf "$HOSTWORK/user"; mkdir -p "$HOSTWORK/user"
# preferences saved once, so the GUI starts without the first-run "Quick Setup" splash
in_root blender -b --factory-startup --python-expr "import bpy; bpy.ops.wm.save_userpref()" \
    >"$OUT/userpref.log" 2>&1 || { tail -20 "$OUT/userpref.log" >&2; log "FAIL: saving preferences"; exit 1; }

# ---- 5. the GUI under Xvfb
set +e
in_root timeout -k 10 "$TIMEOUT" xvfb-run -a -s "-screen 0 1600x900x24" \
    blender --enable-event-simulate "$WORK/scene.blend" --python "$WORK/src/tests/gui/gui_test.py" \
    -- "$WORK/dist/$ZIP" "$WORK/out" "$WORK/scene.blend" >"$OUT/gui.log" 2>&1
rc=$?
set -e
# ---- 6. the organic object through the whole flow (tests/gui/gui_scan_test.py)
in_root blender -b --factory-startup --python "$WORK/src/tests/gui/make_scan_scene.py" -- \
    "$WORK/src" "$WORK/scan.blend" >"$OUT/make_scan_scene.log" 2>&1 \
    || { tail -20 "$OUT/make_scan_scene.log" >&2; log "FAIL: could not make the scan scene"; exit 1; }
rm -rf "$HOSTWORK/user"; mkdir -p "$HOSTWORK/user"
in_root blender -b --factory-startup --python-expr "import bpy; bpy.ops.wm.save_userpref()" \
    >>"$OUT/userpref.log" 2>&1 || true
set +e
in_root timeout -k 10 "$TIMEOUT" xvfb-run -a -s "-screen 0 1600x900x24" \
    blender --enable-event-simulate "$WORK/scan.blend" --python "$WORK/src/tests/gui/gui_scan_test.py" \
    -- "$WORK/dist/$ZIP" "$WORK/out" >"$OUT/gui_scan.log" 2>&1
rc_scan=$?
set -e
[ "$rc" -ne 0 ] || rc=$rc_scan
cp -f "$HOSTWORK/out/"* "$OUT/" 2>/dev/null || true
log "GUI sessions exit status $rc; logs: $OUT/gui.log, $OUT/gui_scan.log"
python3 - "$OUT" "$rc" <<'PY'
import json, os, sys
out, rc = sys.argv[1], int(sys.argv[2])
ok = True
for name in ("background.json", "verdict.json", "verdict_scan.json"):
    path = os.path.join(out, name)
    if not os.path.exists(path):
        print(f"run_gui_test: FAIL: {name} was not written", file=sys.stderr)
        ok = False
        continue
    v = json.load(open(path))
    for check in v.get("checks", []):
        mark = "ok  " if check["ok"] else "FAIL"
        print(f"  {mark} {name[:-5]}: {check['name']}: {check.get('detail', '')}")
    ok &= bool(v.get("passed"))
    for k, val in (v.get("timing") or {}).items():
        print(f"  timing {k}: {val}")
hp = os.path.join(out, "headless_plan.json")
if os.path.exists(hp):
    t = json.load(open(hp))["timing"]
    g = len(json.load(open(hp))["history"])
    print(f"  timing headless (blender -b, command line): {g} generations in {t['optimise_s']:.3f} s "
          f"= {g / t['optimise_s']:.1f} generations/s; visibility {t['visibility_s']:.2f} s")
if rc != 0:
    print(f"run_gui_test: FAIL: the GUI session ended with status {rc}", file=sys.stderr)
    ok = False
print("run_gui_test: PASS" if ok else "run_gui_test: FAIL", file=sys.stderr)
sys.exit(0 if ok else 1)
PY
