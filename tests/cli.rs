//! The binary itself: `serve` comes up, answers, refuses unsafe flags and stops cleanly on SIGTERM;
//! `token` manages tokens that the running server accepts.

mod common;

use std::io::{Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use common::tempdir::TempDir;

fn sitetwin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_sitetwin"))
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
}

/// A minimal HTTP/1.1 GET, enough to probe the server without a client library.
fn http_get(addr: SocketAddr, path: &str, token: Option<&str>) -> Option<(u16, String)> {
    let mut s = TcpStream::connect_timeout(&addr, Duration::from_millis(500)).ok()?;
    s.set_read_timeout(Some(Duration::from_secs(10))).ok()?;
    let auth = token.map(|t| format!("Authorization: Bearer {t}\r\n")).unwrap_or_default();
    write!(s, "GET {path} HTTP/1.1\r\nHost: localhost\r\n{auth}Connection: close\r\n\r\n").ok()?;
    let mut out = String::new();
    s.read_to_string(&mut out).ok()?;
    let status = out.split_whitespace().nth(1)?.parse().ok()?;
    let body = out.split_once("\r\n\r\n").map(|(_, b)| b.to_string()).unwrap_or_default();
    Some((status, body))
}

struct Server {
    child: Child,
    addr: SocketAddr,
}

impl Server {
    fn start(data: &std::path::Path, extra: &[&str]) -> Server {
        let port = free_port();
        let addr: SocketAddr = format!("127.0.0.1:{port}").parse().unwrap();
        let child = sitetwin()
            .args(["serve", "--bind", &addr.to_string(), "--data-dir"])
            .arg(data)
            .args(extra)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let server = Server { child, addr };
        let deadline = Instant::now() + Duration::from_secs(30);
        while Instant::now() < deadline {
            if http_get(addr, "/healthz", None).is_some_and(|(s, _)| s == 200) {
                return server;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        panic!("server did not come up on {addr}");
    }

    fn terminate(mut self) -> (std::process::ExitStatus, String) {
        unsafe_sigterm(self.child.id());
        let deadline = Instant::now() + Duration::from_secs(20);
        loop {
            if let Some(status) = self.child.try_wait().unwrap() {
                let mut err = String::new();
                let _ = self.child.stderr.take().unwrap().read_to_string(&mut err);
                return (status, err);
            }
            assert!(Instant::now() < deadline, "server did not stop after SIGTERM");
            std::thread::sleep(Duration::from_millis(50));
        }
    }
}

fn unsafe_sigterm(pid: u32) {
    let _ = Command::new("kill").args(["-TERM", &pid.to_string()]).status();
}

#[test]
fn serve_tokens_and_clean_shutdown() {
    let dir = TempDir::new("cli");
    let data = dir.path().join("data");
    // A token created before the server starts…
    let out = sitetwin().args(["token", "create", "--role", "viewer", "--name", "screen", "--data-dir"]).arg(&data).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let viewer = String::from_utf8(out.stdout).unwrap().trim().to_string();
    assert!(viewer.starts_with("stk_"));

    let server = Server::start(&data, &[]);
    let (s, _) = http_get(server.addr, "/api/v1/sites", None).unwrap();
    assert_eq!(s, 401);
    let (s, body) = http_get(server.addr, "/api/v1/sites", Some(&viewer)).unwrap();
    assert_eq!((s, body.trim()), (200, "[]"));
    let (s, metrics) = http_get(server.addr, "/metrics", None).unwrap();
    assert_eq!(s, 200);
    assert!(metrics.contains("sitetwin_http_requests_total"));

    // …and one revoked while it runs stops working at once.
    let list = sitetwin().args(["token", "list", "--data-dir"]).arg(&data).output().unwrap();
    let list = String::from_utf8(list.stdout).unwrap();
    let id = list.lines().find(|l| l.contains("screen")).unwrap().split_whitespace().next().unwrap().to_string();
    let out = sitetwin().args(["token", "revoke", &id, "--data-dir"]).arg(&data).output().unwrap();
    assert!(out.status.success());
    let (s, _) = http_get(server.addr, "/api/v1/sites", Some(&viewer)).unwrap();
    assert_eq!(s, 401);

    let (status, log) = server.terminate();
    assert!(status.success(), "exit {status:?}; log:\n{log}");
    assert!(log.contains("shutting down"), "{log}");
}

#[test]
fn bad_flags_fail_with_one_line() {
    let dir = TempDir::new("cli-bad");
    let out = sitetwin().args(["serve", "--no-auth", "--bind", "0.0.0.0:0", "--data-dir"]).arg(dir.path()).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("loopback"), "{err}");
    let out = sitetwin().args(["serve", "--max-upload-bytes", "lots", "--data-dir"]).arg(dir.path()).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    let out = sitetwin().args(["token", "create", "--role", "root", "--data-dir"]).arg(dir.path()).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("viewer, ingest or admin"));
    let out = sitetwin().args(["convert", "/nonexistent/cloud.las"]).arg(dir.path().join("out.laz")).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    let junk = dir.path().join("junk.bin");
    std::fs::write(&junk, [7u8; 5000]).unwrap();
    let out = sitetwin().arg("convert").arg(&junk).arg(dir.path().join("out.laz")).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.trim().lines().count(), 1, "one line: {err}");
    assert!(!dir.path().join("out.laz").exists());
    let out = sitetwin().args(["serve", "--database-url", "mysql://x", "--data-dir"]).arg(dir.path()).output().unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("unsupported database URL"));
}
