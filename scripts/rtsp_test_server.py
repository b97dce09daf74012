#!/usr/bin/python3
"""Loopback RTSP server for the video tests: streams a rendered clip as baseline-profile H.264.

Run with Debian's /usr/bin/python3 (it has python3-gi; scripts/video_env.sh installs the rest):

    /usr/bin/python3 scripts/rtsp_test_server.py --port 8554 --clip clip.json

serves rtsp://127.0.0.1:8554/clip and prints READY on stdout once it listens. Every client gets
its own pipeline starting at frame 0; the clip loops, timestamps keep increasing.

Clip spec (JSON):

    {
      "width": 320, "height": 240,          // pixels; even numbers (4:2:0)
      "fps": 15,                            // frames per second (integer)
      "frames": 60,                         // frames before the clip loops
      "background": [16, 16, 16],           // RGB
      "squares": [                          // drawn in order, later ones on top
        {"color": [255, 255, 255],          // RGB
         "size": 40,                        // side in pixels
         "start": [20, 30],                 // top-left corner (x, y) at frame 0, pixels
         "velocity": [3, 1]}                // pixels per frame (x, y), may be negative or 0
      ]
    }

In frame k (0 ≤ k < frames) a square's top-left corner is start + k · velocity; parts outside
the picture are clipped. Optional: "bitrate" (kbit/s, default 2000), "key_interval" (frames between
key frames, default fps).
"""

import argparse
import json
import sys

import gi

gi.require_version("Gst", "1.0")
gi.require_version("GstRtspServer", "1.0")
from gi.repository import GLib, Gst, GstRtspServer  # noqa: E402


def load_spec(path):
    with open(path) as f:
        spec = json.load(f)
    for key in ("width", "height", "fps", "frames", "background", "squares"):
        if key not in spec:
            sys.exit(f"clip spec {path}: missing `{key}`")
    def whole(value, what):
        # JSON writers may give 40 as 40.0; anything fractional is a mistake in the spec.
        if isinstance(value, bool) or not isinstance(value, (int, float)) or value != int(value):
            sys.exit(f"clip spec {path}: {what} must be a whole number, got {value!r}")
        return int(value)

    for key in ("width", "height", "fps", "frames"):
        spec[key] = whole(spec[key], key)
    spec["background"] = [whole(c, "background") for c in spec["background"]]
    for sq in spec["squares"]:
        sq["color"] = [whole(c, "color") for c in sq["color"]]
        sq["size"] = whole(sq["size"], "size")
        sq["start"] = [whole(c, "start") for c in sq["start"]]
        sq["velocity"] = [whole(c, "velocity") for c in sq["velocity"]]
    if spec["width"] % 2 or spec["height"] % 2:
        sys.exit(f"clip spec {path}: width and height must be even")
    return spec


def render(spec, k):
    """Frame k of the clip as packed RGB bytes."""
    w, h = spec["width"], spec["height"]
    frame = bytearray(bytes(spec["background"]) * (w * h))
    for sq in spec["squares"]:
        size = sq["size"]
        x0 = sq["start"][0] + k * sq["velocity"][0]
        y0 = sq["start"][1] + k * sq["velocity"][1]
        xa, xb = max(0, x0), min(w, x0 + size)
        ya, yb = max(0, y0), min(h, y0 + size)
        if xa >= xb or ya >= yb:
            continue
        run = bytes(sq["color"]) * (xb - xa)
        for y in range(ya, yb):
            i = 3 * (y * w + xa)
            frame[i : i + len(run)] = run
    return bytes(frame)


class ClipFactory(GstRtspServer.RTSPMediaFactory):
    def __init__(self, spec):
        super().__init__()
        self.spec = spec
        # Rendered once: the clip loops, and Python drawing must not limit the frame rate.
        self.frames = [render(spec, k) for k in range(spec["frames"])]
        self.set_shared(False)

    def do_create_element(self, url):
        s = self.spec
        caps = f"video/x-raw,format=RGB,width={s['width']},height={s['height']},framerate={s['fps']}/1"
        launch = (
            f"appsrc name=src is-live=true format=time do-timestamp=false caps={caps} "
            "! videoconvert ! video/x-raw,format=I420 "
            f"! x264enc tune=zerolatency speed-preset=ultrafast bitrate={s.get('bitrate', 2000)} "
            f"key-int-max={s.get('key_interval', s['fps'])} "
            "! video/x-h264,profile=baseline ! rtph264pay name=pay0 pt=96 config-interval=1"
        )
        return Gst.parse_launch(launch)

    def do_configure(self, media):
        appsrc = media.get_element().get_child_by_name("src")
        state = {"n": 0}
        appsrc.connect("need-data", self.on_need_data, state)

    def on_need_data(self, appsrc, _length, state):
        n = state["n"]
        fps = self.spec["fps"]
        buf = Gst.Buffer.new_wrapped(self.frames[n % len(self.frames)])
        buf.pts = n * Gst.SECOND // fps
        buf.duration = Gst.SECOND // fps
        state["n"] = n + 1
        appsrc.emit("push-buffer", buf)


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--port", type=int, required=True)
    parser.add_argument("--clip", required=True, help="clip spec JSON (see above)")
    args = parser.parse_args()
    spec = load_spec(args.clip)

    Gst.init(None)
    server = GstRtspServer.RTSPServer()
    server.set_address("127.0.0.1")
    server.set_service(str(args.port))
    server.get_mount_points().add_factory("/clip", ClipFactory(spec))
    if server.attach(None) == 0:
        sys.exit(f"could not listen on 127.0.0.1:{args.port}")
    print("READY", flush=True)
    GLib.MainLoop().run()


if __name__ == "__main__":
    main()
