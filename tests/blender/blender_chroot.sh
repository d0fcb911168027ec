#!/usr/bin/env bash
# make test-blender: a real `blender` binary (Debian trixie's Blender 4.3.2, Python 3.13) in a chroot
# installs the extension zip from `make addon`, renders a .blend headless with the documented batch
# command, checks the engine's brightness against Cycles, and then its viewport in the real UI
# (blender_ui.sh). Needs root (chroot, mounts) and, the first time, network access to Debian's archive
# (the chroot is about 1.1 GB, ~3 minutes).
set -euo pipefail
ROOT="$(cd "$(dirname "$0")/../.." && pwd)"
CHROOT="${BLENDER_CHROOT:-$ROOT/dist/blender-trixie}"
ZIP="$(ls "$ROOT"/dist/whitted_gl-*-linux_x64.zip | tail -1)"

# Debian's blender uses the system Python 3.13, which has no numpy unless python3-numpy is installed
# (official Blender builds bundle numpy). xvfb, xdotool and imagemagick: the UI check (blender_ui.sh
# installs them into an older chroot).
if [ ! -x "$CHROOT/usr/bin/blender" ]; then
    command -v mmdebstrap >/dev/null || { apt-get update -qq && apt-get install -y -qq mmdebstrap; }
    rm -rf "$CHROOT"
    mmdebstrap --variant=apt --include=blender,python3-numpy,libegl1,libegl-mesa0,libgl1,xvfb,xdotool,imagemagick \
        trixie "$CHROOT"
elif ! chroot "$CHROOT" /usr/bin/python3 -c "import numpy" 2>/dev/null; then
    chroot "$CHROOT" /usr/bin/env -i PATH=/usr/bin:/bin:/usr/sbin:/sbin DEBIAN_FRONTEND=noninteractive \
        sh -c "apt-get update -qq && apt-get install -y -qq python3-numpy"
fi

INSIDE=/tmp/whitted-gl            # the work folder as the chroot sees it
WORK="$CHROOT$INSIDE"
rm -rf "$WORK"
mkdir -p "$WORK/user"
cp "$ZIP" "$WORK/whitted_gl.zip"
cp "$ROOT/blend_scenes/whitted.blend" "$WORK/"   # saved by 4.2 LTS: 4.3 reads it
# panel_listing.py stays in tests/addon: the bpy panel tests import it too.
cp "$ROOT/tests/blender/chroot_check.py" "$ROOT/tests/addon/panel_listing.py" "$WORK/"

source "$ROOT/tests/blender/chroot_env.sh"
run blender --version | head -1
run blender -b --command extension install-file -r user_default -e "$INSIDE/whitted_gl.zip"
# The batch command from docs/blender.md (the file's resolution, 640x480).
run blender -b "$INSIDE/whitted.blend" --engine WHITTED_GL --render-output //out_ --render-frame 1
test -s "$WORK/out_0001.png" || { echo "FAIL: no out_0001.png"; exit 1; }
run blender -b --python-exit-code 1 --python "$INSIDE/chroot_check.py" -- "$INSIDE/out_0001.png"
# The same extension and scene in Blender's UI under Xvfb (UI_ENGINE=CYCLES checks the harness itself).
BLENDER_UI_READY=1 ENGINE="${UI_ENGINE:-WHITTED_GL}" bash "$ROOT/tests/blender/blender_ui.sh"
echo "make test-blender: OK"
