#!/usr/bin/env bash
# Installs what the video tests' RTSP test server (scripts/rtsp_test_server.py) needs: GStreamer's RTSP
# server with its GObject introspection data, Debian's python3-gi, and the plugins for appsrc,
# videoconvert, x264enc (ugly) and rtph264pay (good). Idempotent: exits at once when all are present.
# `.ci/run` calls it before the tests (tests/video_sources.rs and tests/video_rtsp.rs use the server).
set -euo pipefail

packages=(
    gir1.2-gst-rtsp-server-1.0
    python3-gi
    gstreamer1.0-tools
    gstreamer1.0-plugins-base
    gstreamer1.0-plugins-good
    gstreamer1.0-plugins-ugly
    gstreamer1.0-plugins-bad
)

missing=()
for p in "${packages[@]}"; do
    if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
        missing+=("$p")
    fi
done
if [ ${#missing[@]} -eq 0 ]; then
    exit 0
fi

echo "video_env: installing ${missing[*]}" >&2
sudo_cmd=()
if [ "$(id -u)" -ne 0 ]; then
    sudo_cmd=(sudo)
fi
apt_install() { DEBIAN_FRONTEND=noninteractive "${sudo_cmd[@]}" apt-get install -y -q --no-install-recommends "${missing[@]}" >&2; }
# A fresh machine's package lists may be missing or stale: refresh them once if the first try fails.
apt_install || { "${sudo_cmd[@]}" apt-get update -q >&2 && apt_install; }
