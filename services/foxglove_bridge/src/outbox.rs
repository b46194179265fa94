//! Per-client outboxes in front of the SDK's WebSocket server: the bounded, drop-oldest, **counted** queue of each
//! client.
//!
//! Why: the SDK's server (0.30.3) already queues per client with drop-oldest (`message_backlog_size`), but it keeps
//! the count to itself (`send_lossy`'s result is unused), and a drop counter that cannot be read cannot show that
//! a stalled client is being shed. So the SDK serves on a private loopback port and each client connection goes
//! through an outbox here: a thread copies the client's bytes up unchanged (handshake, subscriptions), a reader
//! takes the server's bytes (the HTTP upgrade reply, then whole WebSocket frames) into a bounded queue, and a
//! writer sends the queue to the client. When the queue is over its frame or byte bound, the oldest *data* frame
//! (a binary frame of the protocol's `MessageData` opcode 0x01) is dropped and counted; control messages (JSON
//! advertisements, server info, status) are never dropped. A client that stops reading blocks only its own
//! writer; the SDK keeps seeing a fast consumer, and the bus side never waits on either.
//!
//! Each client's socket send buffer is fixed (`SO_SNDBUF`), so that the kernel holds a bounded amount and the
//! outbox's own bound is the one that decides what a stalled client costs.

use std::collections::VecDeque;
use std::io::{BufRead, BufReader, Read, Write};
use std::net::{Shutdown, SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::thread::JoinHandle;

/// Bounds of one client's outbox.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct OutboxLimits {
    /// Frames queued for a client before data frames are dropped (oldest first).
    pub frames: usize,
    /// Bytes queued for a client before data frames are dropped (oldest first).
    pub bytes: usize,
    /// The kernel send buffer of each client socket, bytes.
    pub socket_send_buffer: usize,
    /// Connections served at once; more are refused (closed at once).
    pub max_clients: u64,
}

impl Default for OutboxLimits {
    fn default() -> Self {
        Self {
            frames: 512,
            bytes: 16 << 20,
            socket_send_buffer: 256 << 10,
            max_clients: 16,
        }
    }
}

/// Counters of every client, together.
#[derive(Debug, Default)]
struct Stats {
    clients: AtomicU64,
    connections: AtomicU64,
    refused: AtomicU64,
    frames_out: AtomicU64,
    bytes_out: AtomicU64,
    frames_dropped: AtomicU64,
    bytes_dropped: AtomicU64,
}

/// A snapshot of the outboxes' counters.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct OutboxCounts {
    /// Clients connected now.
    pub clients: u64,
    /// Connections accepted since start.
    pub connections: u64,
    /// Connections refused because `max_clients` were connected.
    pub refused: u64,
    /// Frames and bytes written to clients.
    pub frames_out: u64,
    pub bytes_out: u64,
    /// Data frames dropped (oldest first) because a client's outbox was full, and their bytes.
    pub frames_dropped: u64,
    pub bytes_dropped: u64,
}

/// Reads the outboxes' counters.
#[derive(Clone)]
pub struct OutboxCounter(Arc<Stats>);

impl OutboxCounter {
    pub fn counts(&self) -> OutboxCounts {
        let s = &self.0;
        let l = |a: &AtomicU64| a.load(Ordering::Relaxed);
        OutboxCounts {
            clients: l(&s.clients),
            connections: l(&s.connections),
            refused: l(&s.refused),
            frames_out: l(&s.frames_out),
            bytes_out: l(&s.bytes_out),
            frames_dropped: l(&s.frames_dropped),
            bytes_dropped: l(&s.bytes_dropped),
        }
    }
}

struct Frame {
    data: Vec<u8>,
    droppable: bool,
}

#[derive(Default)]
struct QueueState {
    frames: VecDeque<Frame>,
    bytes: usize,
    closed: bool,
}

/// One client's queue.
#[derive(Default)]
struct Queue {
    state: Mutex<QueueState>,
    ready: Condvar,
}

impl Queue {
    fn lock(&self) -> std::sync::MutexGuard<'_, QueueState> {
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Appends a frame, then drops the oldest data frames while over a bound.
    fn push(&self, f: Frame, limits: &OutboxLimits, stats: &Stats) {
        let mut s = self.lock();
        if s.closed {
            return;
        }
        s.bytes += f.data.len();
        s.frames.push_back(f);
        while s.frames.len() > limits.frames || s.bytes > limits.bytes {
            let Some(i) = s.frames.iter().position(|f| f.droppable) else {
                break;
            };
            if let Some(d) = s.frames.remove(i) {
                s.bytes -= d.data.len();
                stats.frames_dropped.fetch_add(1, Ordering::Relaxed);
                stats
                    .bytes_dropped
                    .fetch_add(d.data.len() as u64, Ordering::Relaxed);
            }
        }
        drop(s);
        self.ready.notify_one();
    }

    /// The next frame, waiting; `None` once closed and empty.
    fn pop(&self) -> Option<Frame> {
        let mut s = self.lock();
        loop {
            if let Some(f) = s.frames.pop_front() {
                s.bytes -= f.data.len();
                return Some(f);
            }
            if s.closed {
                return None;
            }
            s = self.ready.wait(s).unwrap_or_else(|e| e.into_inner());
        }
    }

    fn close(&self) {
        self.lock().closed = true;
        self.ready.notify_all();
    }
}

/// The running outboxes: a listener on the public address and three threads per client.
pub struct Outbox {
    addr: SocketAddr,
    stats: Arc<Stats>,
    stop: Arc<AtomicBool>,
    sockets: Arc<Mutex<Vec<TcpStream>>>,
    accept: Option<JoinHandle<()>>,
}

impl Outbox {
    /// Listens on `public` and relays every connection to the server at `upstream`.
    pub fn start(
        public: SocketAddr,
        upstream: SocketAddr,
        limits: OutboxLimits,
    ) -> std::io::Result<Outbox> {
        let listener = TcpListener::bind(public)?;
        let addr = listener.local_addr()?;
        let stats = Arc::new(Stats::default());
        let stop = Arc::new(AtomicBool::new(false));
        let sockets = Arc::new(Mutex::new(Vec::new()));
        let accept = {
            let (stats, stop, sockets) = (stats.clone(), stop.clone(), sockets.clone());
            std::thread::Builder::new()
                .name("fox-accept".into())
                .spawn(move || accept_loop(listener, upstream, limits, stats, stop, sockets))?
        };
        Ok(Outbox {
            addr,
            stats,
            stop,
            sockets,
            accept: Some(accept),
        })
    }

    /// The address clients connect to (the port chosen when `public` had port 0).
    pub fn local_addr(&self) -> SocketAddr {
        self.addr
    }

    pub fn counts(&self) -> OutboxCounts {
        self.counter().counts()
    }

    /// A handle that reads the counters from another thread.
    pub fn counter(&self) -> OutboxCounter {
        OutboxCounter(self.stats.clone())
    }

    /// Stops accepting and closes every client connection (a stalled writer is woken by the shutdown).
    pub fn stop(mut self) -> OutboxCounts {
        self.shutdown();
        self.counts()
    }

    fn shutdown(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        // Wake the blocking accept with a connection of our own.
        let _ = TcpStream::connect(self.addr);
        if let Some(a) = self.accept.take() {
            let _ = a.join();
        }
        for s in self
            .sockets
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .iter()
        {
            let _ = s.shutdown(Shutdown::Both);
        }
    }
}

impl Drop for Outbox {
    fn drop(&mut self) {
        if self.accept.is_some() {
            self.shutdown();
        }
    }
}

fn accept_loop(
    listener: TcpListener,
    upstream: SocketAddr,
    limits: OutboxLimits,
    stats: Arc<Stats>,
    stop: Arc<AtomicBool>,
    sockets: Arc<Mutex<Vec<TcpStream>>>,
) {
    for conn in listener.incoming() {
        if stop.load(Ordering::SeqCst) {
            break;
        }
        let Ok(client) = conn else { continue };
        if stats.clients.load(Ordering::Relaxed) >= limits.max_clients {
            stats.refused.fetch_add(1, Ordering::Relaxed);
            continue; // dropped: closed
        }
        if let Ok(c) = client.try_clone() {
            let mut list = sockets.lock().unwrap_or_else(|e| e.into_inner());
            // Forget connections that have ended (their peer address is gone).
            list.retain(|s| s.peer_addr().is_ok());
            list.push(c);
        }
        stats.clients.fetch_add(1, Ordering::Relaxed);
        stats.connections.fetch_add(1, Ordering::Relaxed);
        let stats = stats.clone();
        let spawned = std::thread::Builder::new()
            .name("fox-client".into())
            .spawn(move || {
                serve(client, upstream, &limits, &stats);
                stats.clients.fetch_sub(1, Ordering::Relaxed);
            });
        if spawned.is_err() {
            // No thread for it: the connection closes with `client` dropped in the closure.
        }
    }
}

fn set_send_buffer(s: &TcpStream, bytes: usize) {
    use std::os::fd::AsRawFd;
    let v = bytes.min(i32::MAX as usize) as libc::c_int;
    // SAFETY: setsockopt on a socket this process owns, with a pointer to a live c_int and its exact size.
    unsafe {
        libc::setsockopt(
            s.as_raw_fd(),
            libc::SOL_SOCKET,
            libc::SO_SNDBUF,
            &v as *const libc::c_int as *const libc::c_void,
            std::mem::size_of::<libc::c_int>() as libc::socklen_t,
        );
    }
}

fn serve(client: TcpStream, upstream: SocketAddr, limits: &OutboxLimits, stats: &Arc<Stats>) {
    let Ok(server) = TcpStream::connect(upstream) else {
        return;
    };
    let _ = client.set_nodelay(true);
    let _ = server.set_nodelay(true);
    set_send_buffer(&client, limits.socket_send_buffer);
    let (Ok(mut client_in), Ok(mut server_out), Ok(mut client_out)) =
        (client.try_clone(), server.try_clone(), client.try_clone())
    else {
        return;
    };
    // Client → server, unchanged: the upgrade request, subscriptions, everything the client sends.
    let up = std::thread::Builder::new()
        .name("fox-up".into())
        .spawn(move || {
            let _ = std::io::copy(&mut client_in, &mut server_out);
            let _ = server_out.shutdown(Shutdown::Both);
        });
    let queue = Arc::new(Queue::default());
    let writer = {
        let (queue, stats) = (queue.clone(), stats.clone());
        std::thread::Builder::new()
            .name("fox-write".into())
            .spawn(move || {
                while let Some(f) = queue.pop() {
                    if client_out.write_all(&f.data).is_err() {
                        break;
                    }
                    stats.frames_out.fetch_add(1, Ordering::Relaxed);
                    stats
                        .bytes_out
                        .fetch_add(f.data.len() as u64, Ordering::Relaxed);
                }
                queue.close();
                let _ = client_out.shutdown(Shutdown::Both);
            })
    };
    let mut from_server = BufReader::with_capacity(1 << 16, &server);
    relay_server(&mut from_server, &queue, limits, stats);
    queue.close();
    let _ = server.shutdown(Shutdown::Both);
    if let Ok(w) = writer {
        let _ = w.join();
    }
    let _ = client.shutdown(Shutdown::Both);
    if let Ok(u) = up {
        let _ = u.join();
    }
}

/// Server → queue: the HTTP reply head as one frame, then every WebSocket frame, until the server closes.
fn relay_server(r: &mut impl BufRead, queue: &Queue, limits: &OutboxLimits, stats: &Stats) {
    let mut head = Vec::new();
    loop {
        match r.read_until(b'\n', &mut head) {
            Ok(0) | Err(_) => return,
            Ok(_) if head.ends_with(b"\r\n\r\n") => break,
            Ok(_) if head.len() > 64 << 10 => return,
            Ok(_) => {}
        }
    }
    let upgraded = head.starts_with(b"HTTP/1.1 101");
    queue.push(
        Frame {
            data: head,
            droppable: false,
        },
        limits,
        stats,
    );
    if !upgraded {
        return;
    }
    let mut fragmented = false;
    while let Ok(Some(f)) = read_frame(r, &mut fragmented) {
        queue.push(f, limits, stats);
    }
}

/// One WebSocket frame, bytes as on the wire. Data frames (unfragmented binary `MessageData`) are droppable.
fn read_frame(r: &mut impl Read, fragmented: &mut bool) -> std::io::Result<Option<Frame>> {
    let mut h = [0u8; 2];
    match r.read_exact(&mut h) {
        Ok(()) => {}
        Err(e) if e.kind() == std::io::ErrorKind::UnexpectedEof => return Ok(None),
        Err(e) => return Err(e),
    }
    let fin = h[0] & 0x80 != 0;
    let opcode = h[0] & 0x0f;
    let masked = h[1] & 0x80 != 0;
    let mut data = h.to_vec();
    let len = match h[1] & 0x7f {
        126 => {
            let mut b = [0u8; 2];
            r.read_exact(&mut b)?;
            data.extend_from_slice(&b);
            u16::from_be_bytes(b) as u64
        }
        127 => {
            let mut b = [0u8; 8];
            r.read_exact(&mut b)?;
            data.extend_from_slice(&b);
            u64::from_be_bytes(b)
        }
        n => n as u64,
    };
    if len > 1 << 30 {
        return Err(std::io::Error::other("WebSocket frame over 1 GiB"));
    }
    if masked {
        let mut m = [0u8; 4];
        r.read_exact(&mut m)?;
        data.extend_from_slice(&m);
    }
    let start = data.len();
    data.resize(start + len as usize, 0);
    r.read_exact(&mut data[start..])?;
    // A continuation or an unfinished message is never dropped: only whole unfragmented messages are.
    let in_fragment = *fragmented;
    if opcode & 0x8 == 0 {
        *fragmented = !fin;
    }
    let first = if masked {
        data.get(start).map(|b| b ^ data[start - 4])
    } else {
        data.get(start).copied()
    };
    let droppable = fin && !in_fragment && opcode == 0x2 && first == Some(0x01);
    Ok(Some(Frame { data, droppable }))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(opcode: u8, fin: bool, payload: &[u8]) -> Vec<u8> {
        let mut f = vec![(if fin { 0x80 } else { 0 }) | opcode];
        match payload.len() {
            n if n < 126 => f.push(n as u8),
            n if n < 65536 => {
                f.push(126);
                f.extend_from_slice(&(n as u16).to_be_bytes());
            }
            n => {
                f.push(127);
                f.extend_from_slice(&(n as u64).to_be_bytes());
            }
        }
        f.extend_from_slice(payload);
        f
    }

    #[test]
    fn frames_of_every_length_class_are_read_whole_and_only_message_data_is_droppable() {
        let big = vec![0x01u8; 70_000];
        let mut wire = Vec::new();
        wire.extend(frame(0x1, true, b"{\"op\":\"advertise\"}"));
        wire.extend(frame(0x2, true, &[0x01, 1, 2, 3]));
        wire.extend(frame(0x2, true, &big));
        wire.extend(frame(0x2, true, &[0x02, 9])); // time: not message data
        wire.extend(frame(0x2, false, &[0x01, 1])); // a fragmented message ...
        wire.extend(frame(0x0, true, &[2])); // ... and its continuation
        let mut r = &wire[..];
        let mut frag = false;
        let mut got = Vec::new();
        while let Some(f) = read_frame(&mut r, &mut frag).unwrap() {
            got.push((f.data.len(), f.droppable));
        }
        assert_eq!(
            got,
            vec![
                (2 + 18, false),
                (2 + 4, true),
                (10 + 70_000, true),
                (4, false),
                (4, false),
                (3, false)
            ]
        );
    }

    #[test]
    fn a_full_queue_drops_its_oldest_data_frames_counts_them_and_keeps_control_frames() {
        let limits = OutboxLimits {
            frames: 3,
            bytes: 1 << 20,
            ..Default::default()
        };
        let stats = Stats::default();
        let q = Queue::default();
        let f = |tag: u8, droppable| Frame {
            data: vec![tag; 10],
            droppable,
        };
        q.push(f(0, false), &limits, &stats);
        for tag in 1..=4 {
            q.push(f(tag, true), &limits, &stats);
        }
        q.push(f(5, false), &limits, &stats);
        // Kept: the control frames and the newest data frames that fit.
        q.close();
        let mut tags = Vec::new();
        while let Some(f) = q.pop() {
            tags.push(f.data[0]);
        }
        assert_eq!(tags, vec![0, 4, 5]);
        assert_eq!(stats.frames_dropped.load(Ordering::Relaxed), 3);
        assert_eq!(stats.bytes_dropped.load(Ordering::Relaxed), 30);
    }
}
