//! A minimal HTTP/1.1 JSON client on hyper: one connection per attempt, phase-specific
//! deadlines and a hard cap on the reply size, so a misbehaving server can neither hang nor
//! flood the gateway.

use std::fmt;

use bytes::Bytes;
use http::{header, Method, Request, StatusCode};
use http_body_util::{BodyExt, Full};
use hyper_util::rt::TokioIo;
use tokio::net::TcpStream;
use tokio::time::{timeout_at, Instant};

use crate::config::ConfigError;

/// Where requests go: `http://host:port` plus the API path.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Endpoint {
    pub host: String,
    pub port: u16,
    /// `host:port` for the Host header.
    pub authority: String,
    /// Path of the chat endpoint, e.g. `/api/chat`.
    pub path: String,
}

impl Endpoint {
    /// Joins a base URL (`http://h:p`, optionally with a path prefix such as `/v1`) and `api_path`.
    /// Only `http` is supported: the VLM server is on loopback or a trusted LAN.
    pub fn parse(base: &str, api_path: &str) -> Result<Endpoint, ConfigError> {
        let bad = |reason: &str| ConfigError::BadUrl {
            url: base.to_string(),
            reason: reason.to_string(),
        };
        let uri: http::Uri = base
            .parse()
            .map_err(|e: http::uri::InvalidUri| bad(&e.to_string()))?;
        match uri.scheme_str() {
            Some("http") => {}
            Some(other) => {
                return Err(bad(&format!(
                    "scheme {other:?} is not supported (plain http only)"
                )))
            }
            None => return Err(bad("no scheme (expected http://host:port)")),
        }
        let host = uri
            .host()
            .filter(|h| !h.is_empty())
            .ok_or_else(|| bad("no host"))?;
        if uri.query().is_some() {
            return Err(bad("query strings are not allowed in the base URL"));
        }
        // `Uri` drops an out-of-range port silently; refuse it instead of falling back to 80.
        let after_host = uri
            .authority()
            .map(|a| a.as_str())
            .and_then(|a| a.rsplit_once(host))
            .map(|(_, rest)| rest);
        let port = match (uri.port_u16(), after_host) {
            (Some(p), _) => p,
            (None, None) | (None, Some("")) => 80,
            (None, Some(_)) => return Err(bad("invalid port")),
        };
        // IPv6 literals keep their brackets in the Host header but not for connecting.
        let connect_host = host
            .trim_start_matches('[')
            .trim_end_matches(']')
            .to_string();
        let prefix = uri.path().trim_end_matches('/');
        // Accept a base URL that already ends in the API's first segment (`…/v1` + `/v1/chat/completions`).
        let first_segment = api_path
            .get(1..)
            .and_then(|rest| rest.find('/'))
            .map(|i| &api_path[..i + 1]);
        let path = match first_segment {
            Some(first) if prefix.ends_with(first) => {
                format!("{prefix}{}", &api_path[first.len()..])
            }
            _ => format!("{prefix}{api_path}"),
        };
        Ok(Endpoint {
            host: connect_host,
            port,
            authority: format!("{host}:{port}"),
            path,
        })
    }
}

/// The step of an exchange at which something went wrong.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    Connect,
    /// Request sent (or being sent), waiting for the status line and headers.
    Headers,
    /// Headers received, reading the body.
    Body,
}

impl fmt::Display for Phase {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Phase::Connect => "connecting",
            Phase::Headers => "waiting for the reply headers",
            Phase::Body => "reading the reply body",
        })
    }
}

/// A failed exchange.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum HttpError {
    #[error("cannot connect to {addr}: {message}")]
    Connect { addr: String, message: String },
    #[error("timed out while {phase}")]
    Timeout { phase: Phase },
    #[error("HTTP transport error while {phase}: {message}")]
    Transport { phase: Phase, message: String },
    #[error("reply body exceeds {limit} bytes{}", declared.map(|d| format!(" (declares {d})")).unwrap_or_default())]
    TooLarge { limit: usize, declared: Option<u64> },
}

/// A complete reply.
#[derive(Debug, Clone)]
pub struct HttpReply {
    pub status: StatusCode,
    pub body: Bytes,
}

/// Aborts the connection task when the exchange ends or is cancelled by a timeout.
struct AbortOnDrop(tokio::task::JoinHandle<()>);

impl Drop for AbortOnDrop {
    fn drop(&mut self) {
        self.0.abort();
    }
}

fn chain(e: &(dyn std::error::Error + 'static)) -> String {
    let mut s = e.to_string();
    let mut src = e.source();
    while let Some(inner) = src {
        s.push_str(": ");
        s.push_str(&inner.to_string());
        src = inner.source();
    }
    s
}

/// Sends one request. `connect_by` bounds the TCP connect; `deadline` bounds everything.
/// Must run inside a tokio runtime (the connection is driven by a spawned task).
pub async fn exchange(
    ep: &Endpoint,
    method: Method,
    body: Option<Bytes>,
    connect_by: Instant,
    deadline: Instant,
    max_bytes: usize,
) -> Result<HttpReply, HttpError> {
    let connect = TcpStream::connect((ep.host.as_str(), ep.port));
    let stream = match timeout_at(connect_by.min(deadline), connect).await {
        Err(_) => {
            return Err(HttpError::Timeout {
                phase: Phase::Connect,
            })
        }
        Ok(Err(e)) => {
            return Err(HttpError::Connect {
                addr: ep.authority.clone(),
                message: e.to_string(),
            })
        }
        Ok(Ok(s)) => s,
    };
    // A small request/response exchange: do not wait for Nagle.
    let _ = stream.set_nodelay(true);
    let (mut sender, conn) = match timeout_at(
        deadline,
        hyper::client::conn::http1::handshake(TokioIo::new(stream)),
    )
    .await
    {
        Err(_) => {
            return Err(HttpError::Timeout {
                phase: Phase::Connect,
            })
        }
        Ok(Err(e)) => {
            return Err(HttpError::Transport {
                phase: Phase::Connect,
                message: chain(&e),
            })
        }
        Ok(Ok(pair)) => pair,
    };
    let _conn = AbortOnDrop(tokio::spawn(async move {
        // Errors surface through the request/body futures below.
        let _ = conn.await;
    }));
    let mut builder = Request::builder()
        .method(method)
        .uri(ep.path.as_str())
        .header(header::HOST, ep.authority.as_str())
        .header(header::ACCEPT, "application/json");
    if body.is_some() {
        builder = builder.header(header::CONTENT_TYPE, "application/json");
    }
    let request = builder
        .body(Full::new(body.unwrap_or_default()))
        .map_err(|e| HttpError::Transport {
            phase: Phase::Connect,
            message: e.to_string(),
        })?;
    let response = match timeout_at(deadline, sender.send_request(request)).await {
        Err(_) => {
            return Err(HttpError::Timeout {
                phase: Phase::Headers,
            })
        }
        Ok(Err(e)) => {
            return Err(HttpError::Transport {
                phase: Phase::Headers,
                message: chain(&e),
            })
        }
        Ok(Ok(r)) => r,
    };
    let (parts, mut incoming) = response.into_parts();
    let declared = parts
        .headers
        .get(header::CONTENT_LENGTH)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.trim().parse::<u64>().ok());
    if let Some(d) = declared {
        if d > max_bytes as u64 {
            return Err(HttpError::TooLarge {
                limit: max_bytes,
                declared: Some(d),
            });
        }
    }
    let mut buf: Vec<u8> = Vec::with_capacity(
        declared
            .map(|d| d as usize)
            .unwrap_or(8 * 1024)
            .min(max_bytes),
    );
    loop {
        let frame = match timeout_at(deadline, incoming.frame()).await {
            Err(_) => return Err(HttpError::Timeout { phase: Phase::Body }),
            Ok(None) => break,
            Ok(Some(Err(e))) => {
                return Err(HttpError::Transport {
                    phase: Phase::Body,
                    message: chain(&e),
                })
            }
            Ok(Some(Ok(f))) => f,
        };
        if let Ok(data) = frame.into_data() {
            if buf.len() + data.len() > max_bytes {
                return Err(HttpError::TooLarge {
                    limit: max_bytes,
                    declared,
                });
            }
            buf.extend_from_slice(&data);
        }
    }
    Ok(HttpReply {
        status: parts.status,
        body: Bytes::from(buf),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base_urls_are_joined_with_the_api_path() {
        let e = Endpoint::parse("http://127.0.0.1:11434", "/api/chat").unwrap();
        assert_eq!(
            (
                e.host.as_str(),
                e.port,
                e.authority.as_str(),
                e.path.as_str()
            ),
            ("127.0.0.1", 11434, "127.0.0.1:11434", "/api/chat")
        );
        let e = Endpoint::parse("http://gpu-box:8000/", "/v1/chat/completions").unwrap();
        assert_eq!(e.path, "/v1/chat/completions");
        let e = Endpoint::parse("http://gpu-box:8000/v1", "/v1/chat/completions").unwrap();
        assert_eq!(e.path, "/v1/chat/completions");
        let e = Endpoint::parse("http://proxy/llm/v1/", "/v1/chat/completions").unwrap();
        assert_eq!((e.port, e.path.as_str()), (80, "/llm/v1/chat/completions"));
        let e = Endpoint::parse("http://[::1]:8080", "/api/chat").unwrap();
        assert_eq!(
            (e.host.as_str(), e.authority.as_str()),
            ("::1", "[::1]:8080")
        );
    }

    #[test]
    fn unsupported_or_malformed_urls_are_config_errors() {
        for bad in [
            "https://x:1",
            "x:1",
            "localhost",
            "http://",
            "http://h:1/?q=1",
            "http://h:99999",
        ] {
            assert!(
                matches!(
                    Endpoint::parse(bad, "/api/chat"),
                    Err(ConfigError::BadUrl { .. })
                ),
                "{bad} accepted"
            );
        }
    }
}
