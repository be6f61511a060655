//! The Foxglove WebSocket protocol (v1), server side, for what
//! [`FlowPublisher`](super::FlowPublisher) publishes: `serverInfo` and
//! `advertise` on connect, `subscribe` / `unsubscribe` from the client,
//! binary message data (opcode 1: subscription id, log time, payload) out.
//! Both names of the protocol are accepted, `foxglove.websocket.v1` (older
//! Foxglove, Lichtblick, foxglove_bridge before 3.0) and `foxglove.sdk.v1`
//! (the current Foxglove app and SDK; the same protocol under a new name),
//! which Foxglove's SDK server alone does not do (it takes the new name only).
//!
//! One thread accepts, one thread per client reads its requests and writes
//! its messages; the publisher never waits for a client (each has a short
//! queue; a full one drops that client's message). A subscriber is sent the
//! channel's latched messages first (see [`Channel::keep_all`]). Dropping the
//! server closes every connection and joins the threads.

use std::collections::HashMap;
use std::io::ErrorKind;
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::mpsc::{sync_channel, Receiver, SyncSender};
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::Duration;

use tungstenite::handshake::server::{ErrorResponse, Request, Response};
use tungstenite::{Message, WebSocket};

/// The protocol's names, preferred first.
pub const SUBPROTOCOLS: [&str; 2] = ["foxglove.sdk.v1", "foxglove.websocket.v1"];

/// How long a client thread waits for a request before it looks at its queue again.
const POLL: Duration = Duration::from_millis(20);
/// Messages queued per client before its newest are dropped.
const QUEUE: usize = 16;

/// A channel as advertised.
#[derive(Clone, Debug)]
pub struct Channel {
    /// The channel's id in `advertise` and `subscribe`.
    pub id: u32,
    /// Its topic.
    pub topic: String,
    /// `protobuf`, with the schema a serialized `FileDescriptorSet`.
    pub encoding: String,
    /// The schema's name (`foxglove.PointCloud`, ...).
    pub schema_name: String,
    /// The schema's bytes (sent base64-encoded).
    pub schema: Vec<u8>,
    /// A subscriber gets every message so far (else only the latest).
    pub keep_all: bool,
}

/// A published message: log time and payload, shared by the clients' queues.
type Payload = Arc<(u64, Vec<u8>)>;

struct Client {
    id: usize,
    /// Channel id -> the client's subscription id.
    subscriptions: Arc<Mutex<HashMap<u32, u32>>>,
    queue: SyncSender<(u32, Payload)>,
}

struct Shared {
    channels: Vec<Channel>,
    latched: Mutex<HashMap<u32, Vec<Payload>>>,
    clients: Mutex<Vec<Client>>,
    next_client: AtomicUsize,
    stop: AtomicBool,
    name: String,
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

/// A server running on its threads; dropping it stops it.
pub struct Server {
    shared: Arc<Shared>,
    addr: SocketAddr,
    accept: Option<JoinHandle<()>>,
}

impl Server {
    /// Listens on `host:port` (port 0: the OS picks one) for clients of `channels`.
    pub fn start(host: &str, port: u16, name: &str, channels: Vec<Channel>) -> std::io::Result<Server> {
        let listener = TcpListener::bind((host, port))?;
        let addr = listener.local_addr()?;
        listener.set_nonblocking(true)?;
        let shared = Arc::new(Shared {
            channels,
            latched: Mutex::default(),
            clients: Mutex::default(),
            next_client: AtomicUsize::new(0),
            stop: AtomicBool::new(false),
            name: name.to_owned(),
        });
        let s = shared.clone();
        let accept = std::thread::Builder::new().name("foxglove-accept".into()).spawn(move || accept_loop(listener, s))?;
        Ok(Server { shared, addr, accept: Some(accept) })
    }

    /// The address it listens on.
    pub fn address(&self) -> SocketAddr {
        self.addr
    }

    /// Sends a message of `channel` to its subscribers and latches it.
    pub fn publish(&self, channel: u32, log_time: u64, data: Vec<u8>) {
        let Some(c) = self.shared.channels.iter().find(|c| c.id == channel) else { return };
        let payload: Payload = Arc::new((log_time, data));
        // Held while the clients are served: a subscription made meanwhile
        // gets this message either latched or queued, not both, not neither.
        let mut latched = lock(&self.shared.latched);
        let kept = latched.entry(channel).or_default();
        if !c.keep_all {
            kept.clear();
        }
        kept.push(payload.clone());
        for client in lock(&self.shared.clients).iter() {
            if let Some(&sub) = lock(&client.subscriptions).get(&channel) {
                // A full queue (a slow client) or a gone client: this message is not for it.
                let _ = client.queue.try_send((sub, payload.clone()));
            }
        }
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::SeqCst);
        if let Some(t) = self.accept.take() {
            let _ = t.join();
        }
        lock(&self.shared.latched).clear();
    }
}

fn accept_loop(listener: TcpListener, shared: Arc<Shared>) {
    let mut threads: Vec<JoinHandle<()>> = Vec::new();
    while !shared.stop.load(Ordering::SeqCst) {
        match listener.accept() {
            Ok((stream, _)) => {
                let s = shared.clone();
                if let Ok(t) = std::thread::Builder::new().name("foxglove-client".into()).spawn(move || serve(stream, s)) {
                    threads.push(t);
                }
            }
            Err(e) if e.kind() == ErrorKind::WouldBlock => std::thread::sleep(POLL),
            Err(_) => std::thread::sleep(POLL),
        }
        threads.retain(|t| !t.is_finished());
    }
    for t in threads {
        let _ = t.join();
    }
}

/// The subprotocol to answer with: the first of ours the client offers.
fn choose(request: &Request) -> Option<&'static str> {
    let offered: Vec<String> = request
        .headers()
        .get_all("sec-websocket-protocol")
        .iter()
        .flat_map(|h| h.to_str().unwrap_or_default().split(',').map(|s| s.trim().to_owned()).collect::<Vec<_>>())
        .collect();
    SUBPROTOCOLS.into_iter().find(|p| offered.iter().any(|o| o == p))
}

fn handshake(stream: TcpStream) -> Option<WebSocket<TcpStream>> {
    stream.set_nonblocking(false).ok()?;
    stream.set_read_timeout(Some(Duration::from_secs(10))).ok()?;
    stream.set_write_timeout(Some(Duration::from_secs(10))).ok()?;
    let answer = |request: &Request, mut response: Response| -> Result<Response, ErrorResponse> {
        let Some(protocol) = choose(request) else {
            let why = format!("expected a Sec-WebSocket-Protocol of {}", SUBPROTOCOLS.join(" or "));
            let mut refused = ErrorResponse::new(Some(why));
            *refused.status_mut() = tungstenite::http::StatusCode::BAD_REQUEST;
            return Err(refused);
        };
        response.headers_mut().insert("sec-websocket-protocol", protocol.parse().expect("a header value"));
        Ok(response)
    };
    let ws = tungstenite::accept_hdr(stream, answer).ok()?;
    ws.get_ref().set_read_timeout(Some(POLL)).ok()?;
    Some(ws)
}

fn text(ws: &mut WebSocket<TcpStream>, v: serde_json::Value) -> tungstenite::Result<()> {
    ws.send(Message::text(v.to_string()))
}

fn message_data(sub: u32, payload: &Payload) -> Message {
    let (time, data) = &**payload;
    let mut frame = Vec::with_capacity(13 + data.len());
    frame.push(1);
    frame.extend_from_slice(&sub.to_le_bytes());
    frame.extend_from_slice(&time.to_le_bytes());
    frame.extend_from_slice(data);
    Message::binary(frame)
}

fn hello(ws: &mut WebSocket<TcpStream>, shared: &Shared) -> tungstenite::Result<()> {
    let info = serde_json::json!({
        "op": "serverInfo",
        "name": shared.name,
        "capabilities": [],
        "supportedEncodings": [],
        "metadata": {},
    });
    text(ws, info)?;
    let channels: Vec<serde_json::Value> = shared
        .channels
        .iter()
        .map(|c| {
            serde_json::json!({
                "id": c.id,
                "topic": c.topic,
                "encoding": c.encoding,
                "schemaName": c.schema_name,
                // Binary schemas travel base64-encoded.
                "schema": data_encoding::BASE64.encode(&c.schema),
                "schemaEncoding": c.encoding,
            })
        })
        .collect();
    text(ws, serde_json::json!({ "op": "advertise", "channels": channels }))
}

/// One client's connection, until it closes, fails or the server stops.
fn serve(stream: TcpStream, shared: Arc<Shared>) {
    let Some(mut ws) = handshake(stream) else { return };
    let (queue, outgoing) = sync_channel::<(u32, Payload)>(QUEUE);
    let subscriptions = Arc::new(Mutex::new(HashMap::new()));
    let id = shared.next_client.fetch_add(1, Ordering::SeqCst);
    lock(&shared.clients).push(Client { id, subscriptions: subscriptions.clone(), queue });
    let _ = connection_loop(&mut ws, &shared, &subscriptions, &outgoing);
    lock(&shared.clients).retain(|c| c.id != id);
    let _ = ws.close(None);
    let _ = ws.flush();
}

fn connection_loop(
    ws: &mut WebSocket<TcpStream>,
    shared: &Shared,
    subscriptions: &Mutex<HashMap<u32, u32>>,
    outgoing: &Receiver<(u32, Payload)>,
) -> tungstenite::Result<()> {
    hello(ws, shared)?;
    while !shared.stop.load(Ordering::SeqCst) {
        while let Ok((sub, payload)) = outgoing.try_recv() {
            ws.send(message_data(sub, &payload))?;
        }
        match ws.read() {
            Ok(Message::Text(t)) => request(ws, shared, subscriptions, t.as_str())?,
            Ok(Message::Close(_)) => return Ok(()),
            Ok(_) => {}
            Err(tungstenite::Error::Io(e)) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => {}
            Err(e) => return Err(e),
        }
    }
    Ok(())
}

/// A client's `subscribe` or `unsubscribe` (other requests need capabilities it was not offered).
fn request(
    ws: &mut WebSocket<TcpStream>,
    shared: &Shared,
    subscriptions: &Mutex<HashMap<u32, u32>>,
    text: &str,
) -> tungstenite::Result<()> {
    let Ok(v) = serde_json::from_str::<serde_json::Value>(text) else { return Ok(()) };
    let number = |v: &serde_json::Value| v.as_u64().and_then(|n| u32::try_from(n).ok());
    match v["op"].as_str() {
        Some("subscribe") => {
            for s in v["subscriptions"].as_array().into_iter().flatten() {
                let (Some(sub), Some(channel)) = (number(&s["id"]), number(&s["channelId"])) else { continue };
                if !shared.channels.iter().any(|c| c.id == channel) {
                    continue;
                }
                // The latched messages first; later ones come through the queue.
                let kept = {
                    let latched = lock(&shared.latched);
                    lock(subscriptions).insert(channel, sub);
                    latched.get(&channel).cloned().unwrap_or_default()
                };
                for payload in &kept {
                    ws.send(message_data(sub, payload))?;
                }
            }
        }
        Some("unsubscribe") => {
            let ids: Vec<u32> = v["subscriptionIds"].as_array().into_iter().flatten().filter_map(number).collect();
            lock(subscriptions).retain(|_, sub| !ids.contains(sub));
        }
        _ => {}
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use tungstenite::client::IntoClientRequest;

    type Client = WebSocket<tungstenite::stream::MaybeTlsStream<TcpStream>>;

    fn connect(addr: SocketAddr, protocol: &str) -> tungstenite::Result<Client> {
        let mut request = format!("ws://{addr}").into_client_request().unwrap();
        request.headers_mut().insert("sec-websocket-protocol", protocol.parse().unwrap());
        let (ws, response) = tungstenite::connect(request)?;
        assert_eq!(response.headers()["sec-websocket-protocol"], protocol);
        Ok(ws)
    }

    fn next_text(ws: &mut Client) -> serde_json::Value {
        loop {
            if let Message::Text(t) = ws.read().unwrap() {
                return serde_json::from_str(t.as_str()).unwrap();
            }
        }
    }

    fn next_data(ws: &mut Client) -> (u32, u64, Vec<u8>) {
        loop {
            if let Message::Binary(b) = ws.read().unwrap() {
                assert_eq!(b[0], 1, "message data");
                return (
                    u32::from_le_bytes(b[1..5].try_into().unwrap()),
                    u64::from_le_bytes(b[5..13].try_into().unwrap()),
                    b[13..].to_vec(),
                );
            }
        }
    }

    fn channel(id: u32, keep_all: bool) -> Channel {
        let schema = vec![0, 255, 7];
        Channel { id, topic: format!("/t{id}"), encoding: "protobuf".into(), schema_name: "s".into(), schema, keep_all }
    }

    #[test]
    fn both_protocol_names_advertise_subscribe_and_receive() {
        for protocol in SUBPROTOCOLS {
            let server = Server::start("127.0.0.1", 0, "test", vec![channel(1, false), channel(2, true)]).unwrap();
            // Before anyone subscribes: the latest of channel 1 and all of channel 2 are kept.
            server.publish(1, 10, vec![1]);
            server.publish(1, 11, vec![2]);
            server.publish(2, 12, vec![3]);
            server.publish(2, 13, vec![4]);
            let mut ws = connect(server.address(), protocol).unwrap();
            assert_eq!(next_text(&mut ws)["op"], "serverInfo");
            let ad = next_text(&mut ws);
            assert_eq!(ad["op"], "advertise");
            assert_eq!(ad["channels"][0]["topic"], "/t1");
            assert_eq!(ad["channels"][1]["schema"], "AP8H", "base64");
            let sub = r#"{"op":"subscribe","subscriptions":[{"id":7,"channelId":1},{"id":8,"channelId":2}]}"#;
            ws.send(Message::text(sub)).unwrap();
            let got: Vec<(u32, u64, Vec<u8>)> = (0..3).map(|_| next_data(&mut ws)).collect();
            assert_eq!(got, [(7, 11, vec![2]), (8, 12, vec![3]), (8, 13, vec![4])]);
            // Live: a new message reaches the subscriber; after unsubscribing, none does.
            server.publish(1, 14, vec![5]);
            assert_eq!(next_data(&mut ws), (7, 14, vec![5]));
            ws.send(Message::text(r#"{"op":"unsubscribe","subscriptionIds":[7]}"#)).unwrap();
            std::thread::sleep(POLL * 5);
            server.publish(1, 15, vec![6]);
            server.publish(2, 16, vec![7]);
            assert_eq!(next_data(&mut ws), (8, 16, vec![7]));
        }
        let server = Server::start("127.0.0.1", 0, "test", vec![channel(1, false)]).unwrap();
        let refused = connect(server.address(), "json").unwrap_err().to_string();
        assert!(refused.contains("400"), "{refused}");
        let addr = server.address();
        let mut ws = connect(addr, SUBPROTOCOLS[1]).unwrap();
        drop(server);
        // Stopped: the client is closed, nothing listens.
        loop {
            match ws.read() {
                Ok(Message::Close(_)) | Err(_) => break,
                Ok(_) => {}
            }
        }
        assert!(TcpStream::connect(addr).is_err());
    }
}
