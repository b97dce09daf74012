//! GStreamer's RTSP server on loopback (`scripts/rtsp_test_server.py`, run by Debian's python3,
//! which has python3-gi), serving a clip rendered from a JSON spec (the format is in the script).

#![allow(dead_code)]

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, Command, Stdio};

/// The test server, killed on drop.
pub struct RtspServer {
    child: Child,
    /// The clip's url, `rtsp://127.0.0.1:PORT/clip`.
    pub url: String,
}

impl RtspServer {
    /// Serves the clip of the spec file `clip` on `port` once the script says `READY`.
    pub fn start(port: u16, clip: &Path) -> RtspServer {
        let script = concat!(env!("CARGO_MANIFEST_DIR"), "/scripts/rtsp_test_server.py");
        let mut child = Command::new("/usr/bin/python3")
            .args([script, "--port", &port.to_string(), "--clip"])
            .arg(clip)
            .stdout(Stdio::piped())
            .spawn()
            .expect("start the RTSP test server");
        let stdout = child.stdout.take().unwrap();
        let mut line = String::new();
        BufReader::new(stdout).read_line(&mut line).unwrap();
        assert_eq!(line.trim(), "READY", "the RTSP test server did not start");
        RtspServer { child, url: format!("rtsp://127.0.0.1:{port}/clip") }
    }
}

impl Drop for RtspServer {
    fn drop(&mut self) {
        self.child.kill().ok();
        self.child.wait().ok();
    }
}

/// Whether Debian's python3 has gst-rtsp-server and x264enc; prints a NOTICE when not.
pub fn rtsp_server_available() -> bool {
    let probe = "import gi; gi.require_version('Gst','1.0'); gi.require_version('GstRtspServer','1.0'); \
                 from gi.repository import Gst, GstRtspServer; Gst.init(None); \
                 assert Gst.ElementFactory.find('x264enc') and Gst.ElementFactory.find('rtph264pay')";
    let ok = Command::new("/usr/bin/python3").args(["-c", probe]).stderr(Stdio::null()).status().is_ok_and(|s| s.success());
    if !ok {
        println!("NOTICE: gst-rtsp-server / python3-gi / x264enc not installed (run bash scripts/video_env.sh); RTSP test skipped");
    }
    ok
}

/// A port nothing listens on now.
pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
}
