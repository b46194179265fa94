//! A small blocking client of the Foxglove WebSocket protocol on tungstenite: connect,
//! collect the advertised channels (with their schemas), subscribe by topic, read message data. The tests and
//! `kino bench foxglove` use it; a "stalled" client is simply one that subscribes and then never reads.

use std::collections::{BTreeMap, HashMap};
use std::net::{SocketAddr, TcpStream};
use std::time::{Duration, Instant};
use tungstenite::{Message, WebSocket};

/// The subprotocol the SDK's server (0.30.3) speaks: `foxglove.sdk.v1`, the protocol once named
/// `foxglove.websocket.v1` (same messages; advertisements carry inline schemas). The SDK refuses the old name with
/// a 400 (`websocket/handshake.rs`), and the Foxglove app offers the new one.
pub const SUBPROTOCOL: &str = "foxglove.sdk.v1";

#[derive(Debug, thiserror::Error)]
pub enum ClientError {
    #[error("connecting to {addr}: {source}")]
    Connect {
        addr: SocketAddr,
        source: std::io::Error,
    },
    #[error("WebSocket: {0}")]
    Ws(String),
    #[error("protocol: {0}")]
    Protocol(String),
    #[error("timed out after {0:?} waiting for {1}")]
    Timeout(Duration, String),
}

/// A channel as the server advertised it.
#[derive(Debug, Clone, PartialEq)]
pub struct Advertised {
    pub id: u64,
    pub topic: String,
    pub encoding: String,
    pub schema_name: String,
    pub schema_encoding: String,
    /// The schema's bytes (a protobuf FileDescriptorSet arrives base64-encoded and is decoded here).
    pub schema: Vec<u8>,
}

/// One message received on a subscription.
#[derive(Debug, Clone)]
pub struct Received {
    pub topic: String,
    /// The log time the server sent, ns.
    pub log_time: u64,
    pub payload: Vec<u8>,
}

/// A connected client.
pub struct FoxgloveClient {
    ws: WebSocket<TcpStream>,
    channels: BTreeMap<u64, Advertised>,
    subscriptions: HashMap<u32, u64>,
    next_subscription: u32,
    /// Frames and bytes received so far (every WebSocket message).
    pub frames: u64,
    pub bytes: u64,
    /// The server's `serverInfo`, once read.
    pub server_info: Option<serde_json::Value>,
}

fn b64_value(c: u8) -> Option<u32> {
    Some(match c {
        b'A'..=b'Z' => c - b'A',
        b'a'..=b'z' => c - b'a' + 26,
        b'0'..=b'9' => c - b'0' + 52,
        b'+' => 62,
        b'/' => 63,
        _ => return None,
    } as u32)
}

/// Standard base64 (padding optional); `None` on any other character.
pub fn base64_decode(s: &str) -> Option<Vec<u8>> {
    let s = s.trim_end_matches('=').as_bytes();
    let mut out = Vec::with_capacity(s.len() * 3 / 4);
    for chunk in s.chunks(4) {
        let mut n = 0u32;
        for (i, &c) in chunk.iter().enumerate() {
            n |= b64_value(c)? << (18 - 6 * i);
        }
        let bytes = [(n >> 16) as u8, (n >> 8) as u8, n as u8];
        match chunk.len() {
            4 => out.extend_from_slice(&bytes),
            3 => out.extend_from_slice(&bytes[..2]),
            2 => out.push(bytes[0]),
            _ => return None,
        }
    }
    Some(out)
}

impl FoxgloveClient {
    /// Connects and completes the WebSocket handshake with the Foxglove subprotocol.
    pub fn connect(addr: SocketAddr, timeout: Duration) -> Result<Self, ClientError> {
        let stream = TcpStream::connect_timeout(&addr, timeout)
            .map_err(|source| ClientError::Connect { addr, source })?;
        let _ = stream.set_nodelay(true);
        let _ = stream.set_read_timeout(Some(timeout));
        let uri: tungstenite::http::Uri = format!("ws://{addr}/")
            .parse()
            .map_err(|e| ClientError::Ws(format!("{e}")))?;
        let req = tungstenite::ClientRequestBuilder::new(uri).with_sub_protocol(SUBPROTOCOL);
        let (ws, resp) =
            tungstenite::client::client(req, stream).map_err(|e| ClientError::Ws(e.to_string()))?;
        let proto = resp
            .headers()
            .get("sec-websocket-protocol")
            .and_then(|v| v.to_str().ok())
            .unwrap_or("");
        if proto != SUBPROTOCOL {
            return Err(ClientError::Protocol(format!(
                "the server chose subprotocol {proto:?}, not {SUBPROTOCOL}"
            )));
        }
        Ok(Self {
            ws,
            channels: BTreeMap::new(),
            subscriptions: HashMap::new(),
            next_subscription: 1,
            frames: 0,
            bytes: 0,
            server_info: None,
        })
    }

    /// The socket (e.g. to look at its address).
    pub fn socket(&self) -> &TcpStream {
        self.ws.get_ref()
    }

    /// The channels advertised so far.
    pub fn channels(&self) -> impl Iterator<Item = &Advertised> {
        self.channels.values()
    }

    pub fn channel(&self, topic: &str) -> Option<&Advertised> {
        self.channels.values().find(|c| c.topic == topic)
    }

    fn on_text(&mut self, text: &str) -> Result<(), ClientError> {
        let v: serde_json::Value = serde_json::from_str(text)
            .map_err(|e| ClientError::Protocol(format!("{e}: {text}")))?;
        match v["op"].as_str() {
            Some("advertise") => {
                for c in v["channels"].as_array().into_iter().flatten() {
                    let s = |k: &str| c[k].as_str().unwrap_or("").to_string();
                    let schema_encoding = s("schemaEncoding");
                    let schema = if schema_encoding == "protobuf" {
                        base64_decode(c["schema"].as_str().unwrap_or("")).ok_or_else(|| {
                            ClientError::Protocol(format!("schema of {} is not base64", s("topic")))
                        })?
                    } else {
                        s("schema").into_bytes()
                    };
                    let id = c["id"]
                        .as_u64()
                        .ok_or_else(|| ClientError::Protocol(format!("channel without id: {c}")))?;
                    self.channels.insert(
                        id,
                        Advertised {
                            id,
                            topic: s("topic"),
                            encoding: s("encoding"),
                            schema_name: s("schemaName"),
                            schema_encoding,
                            schema,
                        },
                    );
                }
            }
            Some("unadvertise") => {
                for id in v["channelIds"].as_array().into_iter().flatten() {
                    if let Some(id) = id.as_u64() {
                        self.channels.remove(&id);
                    }
                }
            }
            Some("serverInfo") => self.server_info = Some(v),
            _ => {}
        }
        Ok(())
    }

    /// Reads one WebSocket message (waiting up to `timeout`); message data comes back, the rest is taken in.
    fn read_one(&mut self, timeout: Duration) -> Result<Option<Received>, ClientError> {
        let _ = self
            .ws
            .get_ref()
            .set_read_timeout(Some(timeout.max(Duration::from_millis(1))));
        let msg = match self.ws.read() {
            Ok(m) => m,
            Err(tungstenite::Error::Io(e))
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                return Ok(None)
            }
            Err(e) => return Err(ClientError::Ws(e.to_string())),
        };
        self.frames += 1;
        match msg {
            Message::Text(t) => {
                self.bytes += t.len() as u64;
                self.on_text(t.as_str())?;
                Ok(None)
            }
            Message::Binary(b) => {
                self.bytes += b.len() as u64;
                if b.first() != Some(&0x01) || b.len() < 13 {
                    return Ok(None); // not message data (time, service responses, …)
                }
                let sub = u32::from_le_bytes(b[1..5].try_into().unwrap_or_default());
                let log_time = u64::from_le_bytes(b[5..13].try_into().unwrap_or_default());
                let topic = self
                    .subscriptions
                    .get(&sub)
                    .and_then(|c| self.channels.get(c))
                    .map(|c| c.topic.clone())
                    .ok_or_else(|| {
                        ClientError::Protocol(format!("data for unknown subscription {sub}"))
                    })?;
                Ok(Some(Received {
                    topic,
                    log_time,
                    payload: b[13..].to_vec(),
                }))
            }
            Message::Close(_) => Err(ClientError::Ws("the server closed the connection".into())),
            _ => Ok(None),
        }
    }

    /// Reads until every topic is advertised.
    pub fn wait_for_channels(
        &mut self,
        topics: &[&str],
        timeout: Duration,
    ) -> Result<(), ClientError> {
        let t0 = Instant::now();
        while topics.iter().any(|t| self.channel(t).is_none()) {
            let left = timeout.saturating_sub(t0.elapsed());
            if left.is_zero() {
                let missing: Vec<&str> = topics
                    .iter()
                    .copied()
                    .filter(|t| self.channel(t).is_none())
                    .collect();
                return Err(ClientError::Timeout(
                    timeout,
                    format!("channels {missing:?}"),
                ));
            }
            self.read_one(left)?;
        }
        Ok(())
    }

    /// Subscribes to these advertised topics.
    pub fn subscribe(&mut self, topics: &[&str]) -> Result<(), ClientError> {
        let mut subs = Vec::new();
        for t in topics {
            let c = self
                .channel(t)
                .ok_or_else(|| ClientError::Protocol(format!("{t} is not advertised")))?
                .id;
            let id = self.next_subscription;
            self.next_subscription += 1;
            self.subscriptions.insert(id, c);
            subs.push(serde_json::json!({"id": id, "channelId": c}));
        }
        let msg = serde_json::json!({"op": "subscribe", "subscriptions": subs}).to_string();
        self.ws
            .send(Message::Text(msg.into()))
            .map_err(|e| ClientError::Ws(e.to_string()))
    }

    /// The next message on a subscription, waiting up to `timeout` in all.
    pub fn next_message(&mut self, timeout: Duration) -> Result<Option<Received>, ClientError> {
        let t0 = Instant::now();
        loop {
            let left = timeout.saturating_sub(t0.elapsed());
            if left.is_zero() {
                return Ok(None);
            }
            if let Some(r) = self.read_one(left)? {
                return Ok(Some(r));
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base64_decodes_the_rfc_4648_test_vectors_and_refuses_other_characters() {
        for (plain, enc) in [
            ("", ""),
            ("f", "Zg=="),
            ("fo", "Zm8="),
            ("foo", "Zm9v"),
            ("foob", "Zm9vYg=="),
            ("foobar", "Zm9vYmFy"),
        ] {
            assert_eq!(base64_decode(enc).unwrap(), plain.as_bytes());
        }
        assert!(base64_decode("Zm9v!").is_none());
    }
}
