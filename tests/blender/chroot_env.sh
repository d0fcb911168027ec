# Sourced by blender_chroot.sh and blender_ui.sh (with CHROOT and INSIDE set): bind-mounts /proc and /dev
# into the chroot for the script's lifetime (what was mounted already stays) and defines run, which runs a
# command in the chroot with Blender's user folder in the work folder.
mounted=()
cleanup() { for m in "${mounted[@]}"; do umount "$m" || true; done; }
trap cleanup EXIT
for fs in proc dev; do
    if ! mountpoint -q "$CHROOT/$fs"; then
        mount --bind "/$fs" "$CHROOT/$fs" && mounted=("$CHROOT/$fs" "${mounted[@]}")
    fi
done

run() {
    chroot "$CHROOT" /usr/bin/env -i HOME="$INSIDE" PATH=/usr/bin:/bin LANG=C.UTF-8 \
        BLENDER_USER_RESOURCES="$INSIDE/user" "$@"
}
