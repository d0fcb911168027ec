#!/usr/bin/env bash
# The render engine in Blender's real UI: Debian trixie's Blender 4.3.2 (full UI, not -b) under Xvfb in the
# chroot of blender_chroot.sh, driven by tests/blender/ui_check.py (viewport vs F12, a moved sphere, shading
# toggles). This script starts Xvfb and Blender inside the chroot and answers the script's capture requests
# with screenshots from outside Blender (`import -window root`: Blender's own screenshots are black under
# Xvfb). Needs root and the chroot (make test-blender makes it).
#
#   bash tests/blender/blender_ui.sh                      # ENGINE=WHITTED_GL
#   ENGINE=CYCLES bash tests/blender/blender_ui.sh        # the harness itself, on Cycles' viewport
#   UI_ARGS="--samples 64" ENGINE=CYCLES bash tests/blender/blender_ui.sh   # options of ui_check.py
#
# Also: BLENDER_ARGS (more blender options, before --python), TIMEOUT (300 s), SCREEN (1024x768: the window
# and the viewport region; Cycles renders all of it), DISPLAY_NUM (99).
#
# Results: dist/ui_check/ENGINE/ (results.json, captures, f12.png, logs). Exit 1 when a check failed.
# blender_chroot.sh calls it with BLENDER_UI_READY=1 (extension installed, whitted.blend copied); run alone,
# it installs the newest dist/whitted_gl-*-linux_x64.zip and copies whitted.blend itself.
set -euo pipefail
INSIDE=/tmp/whitted-gl            # the work folder as the chroot sees it
ENGINE="${ENGINE:-WHITTED_GL}" TIMEOUT="${TIMEOUT:-300}"
SCREEN="${SCREEN:-1024x768}" DISPLAY_NUM="${DISPLAY_NUM:-99}"

# ---- inside the chroot: Xvfb, Blender, the capture loop ----------------------------------------------
if [ "${1:-}" = "--inside" ]; then
    set +e
    out="$2"
    deadline=$((SECONDS + TIMEOUT))
    export DISPLAY=":$DISPLAY_NUM"
    rm -f "/tmp/.X$DISPLAY_NUM-lock" "/tmp/.X11-unix/X$DISPLAY_NUM"   # left by a killed run (the chroot's /tmp)
    Xvfb "$DISPLAY" -screen 0 "${SCREEN}x24" -nolisten tcp >"$out/xvfb.log" 2>&1 &
    xvfb=$!
    until xdotool getdisplaygeometry >/dev/null 2>&1; do
        kill -0 "$xvfb" 2>/dev/null && [ $SECONDS -lt $((deadline - TIMEOUT + 20)) ] \
            || { echo "FAIL: Xvfb did not start:"; cat "$out/xvfb.log"; exit 1; }
        sleep 0.2
    done
    # Blender 4.3 defaults to OpenGL; named so a changed default cannot pick Vulkan on llvmpipe.
    # shellcheck disable=SC2086
    blender --gpu-backend opengl ${BLENDER_ARGS:-} --python "$INSIDE/ui_check.py" -- "$ENGINE" "$out" \
        ${UI_ARGS:-} >"$out/blender.log" 2>&1 &
    blender=$!
    started=$SECONDS
    while kill -0 "$blender" 2>/dev/null; do
        if [ $SECONDS -ge $deadline ]; then
            echo "driver: timeout after $TIMEOUT s" | tee "$out/FAILED"
            kill "$blender"; sleep 5; kill -9 "$blender" 2>/dev/null
            break
        fi
        if [ ! -e "$out/window.geometry" ]; then
            # No window manager: the window should already be at 0,0; put it there and record where it is.
            id=$(xdotool search --onlyvisible --name 'Blender' 2>/dev/null | head -1)
            if [ -n "$id" ]; then
                xdotool windowmove "$id" 0 0
                xdotool getwindowgeometry --shell "$id" >"$out/window.tmp" \
                    && mv "$out/window.tmp" "$out/window.geometry"
                echo "driver: window \"$(xdotool getwindowname "$id")\" after $((SECONDS - started)) s:" \
                    "$(tr '\n' ' ' <"$out/window.geometry")"
            fi
        fi
        if [ -e "$out/click.request" ]; then   # a left click where the script asks ("x y")
            read -r cx cy <"$out/click.request"
            xdotool mousemove "$cx" "$cy" click 1
            rm "$out/click.request"
        fi
        for request in "$out"/capture_*.request; do
            base="${request%.request}"
            [ -e "$request" ] && [ ! -e "$base.ppm" ] || continue
            read -r x y w h m <"$request"
            import -window root "$out/screen.png"
            magick "$out/screen.png" -crop "$((w + 2 * m))x$((h + 2 * m))+$((x - m))+$((y - m))" +repage \
                "$base.tmp.ppm"
            magick "$out/screen.png" -crop "${w}x${h}+${x}+${y}" +repage "${base}_frame.png"
            mv "$out/screen.png" "$base.png"
            mv "$base.tmp.ppm" "$base.ppm"   # last: the script waits for it
        done
        sleep 0.1
    done
    wait "$blender"
    rc=$?
    kill "$xvfb"; wait "$xvfb" 2>/dev/null
    echo "driver: Blender exited with $rc after $((SECONDS - started)) s"
    python3 - "$out" "$rc" <<'EOF'
import json, os, sys
out, rc = sys.argv[1], int(sys.argv[2])
problems = [] if rc == 0 else [f"blender exit status {rc}"]
if os.path.exists(f"{out}/FAILED"):
    problems.append("FAILED: " + open(f"{out}/FAILED").read().strip())
if "Traceback (most recent call last)" in open(f"{out}/blender.log", errors="replace").read():
    problems.append("a Python traceback in blender.log")
try:
    results = json.load(open(f"{out}/results.json"))
except (OSError, ValueError) as error:
    results = {}
    problems.append(f"no results.json ({error})")
for name, check in results.get("checks", {}).items():
    values = {k: v for k, v in check.items() if k != "passed" and not k.endswith("_boxes")}
    print(f"{'PASS' if check['passed'] else 'FAIL'} {name}: {json.dumps(values)}")
    if not check["passed"]:
        problems.append(f"check {name} failed")
print("timings:", json.dumps(results.get("timings", {})))
for problem in problems:
    print("FAIL:", problem)
sys.exit(1 if problems or not results.get("passed") else 0)
EOF
    exit $?
fi

# ---- on the host: packages, mounts, files ---------------------------------------------------------------
ROOT="$(cd "$(dirname "$0")/../.." && pwd)"
CHROOT="${BLENDER_CHROOT:-$ROOT/dist/blender-trixie}"
WORK="$CHROOT$INSIDE"
[ -x "$CHROOT/usr/bin/blender" ] || { echo "no chroot at $CHROOT: run make test-blender first"; exit 1; }
missing=""
for tool in Xvfb xdotool import; do [ -x "$CHROOT/usr/bin/$tool" ] || missing=1; done
if [ -n "$missing" ]; then   # a chroot made before blender_chroot.sh included them
    chroot "$CHROOT" /usr/bin/env -i PATH=/usr/bin:/bin:/usr/sbin:/sbin DEBIAN_FRONTEND=noninteractive \
        sh -c "apt-get update -qq && apt-get install -y -qq --no-install-recommends xvfb xdotool imagemagick"
fi

source "$ROOT/tests/blender/chroot_env.sh"

if [ -z "${BLENDER_UI_READY:-}" ]; then   # alone: install the newest zip, build the scene
    ZIP="$(ls "$ROOT"/dist/whitted_gl-*-linux_x64.zip | tail -1)"
    rm -rf "$WORK/user"
    mkdir -p "$WORK/user"
    cp "$ZIP" "$WORK/whitted_gl.zip"
    cp "$ROOT/blend_scenes/whitted.blend" "$WORK/"
    run blender -b --command extension install-file -r user_default -e "$INSIDE/whitted_gl.zip" >/dev/null
fi
cp "$ROOT"/tests/blender/{ui_check.py,ui_compare.py,blender_ui.sh} "$WORK/"
OUT="$INSIDE/ui_$ENGINE"
rm -rf "$CHROOT$OUT"
mkdir -p "$CHROOT$OUT"

echo "blender_ui: $ENGINE in Blender's UI under Xvfb"
rc=0
run ENGINE="$ENGINE" TIMEOUT="$TIMEOUT" SCREEN="$SCREEN" DISPLAY_NUM="$DISPLAY_NUM" UI_ARGS="${UI_ARGS:-}" \
    BLENDER_ARGS="${BLENDER_ARGS:-}" bash "$INSIDE/blender_ui.sh" --inside "$OUT" || rc=$?
mkdir -p "$ROOT/dist/ui_check"
rm -rf "$ROOT/dist/ui_check/$ENGINE"
cp -r "$CHROOT$OUT" "$ROOT/dist/ui_check/$ENGINE"
echo "blender_ui: files in dist/ui_check/$ENGINE; $([ $rc = 0 ] && echo OK || echo FAILED)"
exit $rc
