//! A served router on a loopback port and a real websocket client, for the websocket endpoints.

use std::time::Duration;

use futures_util::StreamExt;
use serde_json::Value;
use tokio::net::TcpStream;
use tokio_tungstenite::tungstenite::{self, Message};
use tokio_tungstenite::{MaybeTlsStream, WebSocketStream};

use super::TestApp;

/// A websocket client connection.
pub type Client = WebSocketStream<MaybeTlsStream<TcpStream>>;

/// Longest a test waits for one message (far above what the server takes; only a hang reaches it).
pub const PATIENCE: Duration = Duration::from_secs(10);

/// Serves the app on 127.0.0.1:0; returns the address.
pub async fn serve(app: &TestApp) -> std::net::SocketAddr {
    serve_state(app.state.clone()).await
}

/// Serves `state` (e.g. a test app's state with other settings) on a loopback port.
pub async fn serve_state(state: sitetwin::api::AppState) -> std::net::SocketAddr {
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    let router = sitetwin::api::app(state);
    tokio::spawn(async move { axum::serve(listener, router).await.unwrap() });
    addr
}

/// Connects to `path` (with its query) on `addr`.
pub async fn connect(addr: std::net::SocketAddr, path: &str) -> Client {
    let (ws, _) = tokio_tungstenite::connect_async(format!("ws://{addr}{path}")).await.unwrap_or_else(|e| panic!("connect {path}: {e}"));
    ws
}

/// The HTTP status a refused handshake got.
pub async fn refused(addr: std::net::SocketAddr, path: &str) -> u16 {
    match tokio_tungstenite::connect_async(format!("ws://{addr}{path}")).await {
        Err(tungstenite::Error::Http(response)) => response.status().as_u16(),
        Ok(_) => panic!("{path} was accepted"),
        Err(e) => panic!("{path}: {e}"),
    }
}

/// The next text message as JSON (pings are answered by the client library on read).
pub async fn next_json(ws: &mut Client) -> Value {
    loop {
        let msg = tokio::time::timeout(PATIENCE, ws.next()).await.expect("a message in time").expect("stream open").expect("no error");
        match msg {
            Message::Text(t) => return serde_json::from_str(&t).unwrap(),
            Message::Ping(_) | Message::Pong(_) => continue,
            other => panic!("unexpected {other:?}"),
        }
    }
}

/// The close frame's code, once the server closes.
pub async fn close_code(ws: &mut Client) -> u16 {
    loop {
        match tokio::time::timeout(PATIENCE, ws.next()).await.expect("a close in time") {
            Some(Ok(Message::Close(Some(frame)))) => return u16::from(frame.code),
            Some(Ok(Message::Close(None))) => panic!("a close without a code"),
            Some(Ok(_)) => continue,
            other => panic!("expected a close frame, got {other:?}"),
        }
    }
}

/// Reads `ws` in the background, keeping every text message as JSON, until it closes or stays
/// silent for 30 s (the server pings every 15 s: a slow run outlives that, and a ping is not the end).
pub fn collect(mut ws: Client) -> (std::sync::Arc<std::sync::Mutex<Vec<Value>>>, tokio::task::JoinHandle<()>) {
    let seen: std::sync::Arc<std::sync::Mutex<Vec<Value>>> = Default::default();
    let task = tokio::spawn({
        let seen = seen.clone();
        async move {
            loop {
                match tokio::time::timeout(Duration::from_secs(30), ws.next()).await {
                    Ok(Some(Ok(Message::Text(t)))) => seen.lock().unwrap().push(serde_json::from_str(&t).unwrap()),
                    Ok(Some(Ok(Message::Ping(_) | Message::Pong(_)))) => {}
                    _ => break,
                }
            }
        }
    });
    (seen, task)
}
