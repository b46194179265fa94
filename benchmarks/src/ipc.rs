//! `kino bench ipc`: round trip of a 1 KiB message through the typed bus (the latest-value blackboard path the
//! loop uses), raw iceoryx2 publish–subscribe and a Unix socket, echo threads pinned to CPU 0 and 1.

use std::time::{Duration, Instant};

use anyhow::{bail, Result};
use iceoryx2::prelude::ZeroCopySend;
use ipc_schemas::{source, Header, Message, Topic};
use kino_bus::Bus;
use kino_launch::child::unique_root;
use serde::Serialize;

use crate::stats::Spread;

/// 1 KiB message for the IPC benchmark.
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("kino::bench::Blob1k")]
#[repr(C)]
pub struct Blob {
    header: Header,
    data: [u8; 1000],
}

impl Default for Blob {
    fn default() -> Self {
        Self {
            header: Header::default(),
            data: [0; 1000],
        }
    }
}

/// Ping and pong ride on two latest-value topics of a private root (the bench's own types, not the robot's).
#[derive(Debug, Clone, Copy, Default, ZeroCopySend)]
#[type_name("kino::bench::Ping")]
#[repr(C)]
pub struct Ping(Blob);
#[derive(Debug, Clone, Copy, Default, ZeroCopySend)]
#[type_name("kino::bench::Pong")]
#[repr(C)]
pub struct Pong(Blob);

impl Message for Ping {
    const TOPIC: Topic = Topic::Goal;
    fn header(&self) -> &Header {
        &self.0.header
    }
    fn header_mut(&mut self) -> &mut Header {
        &mut self.0.header
    }
}
impl Message for Pong {
    const TOPIC: Topic = Topic::ControlStatus;
    fn header(&self) -> &Header {
        &self.0.header
    }
    fn header_mut(&mut self) -> &mut Header {
        &mut self.0.header
    }
}

fn pin(cpu: usize) {
    let _ = kino_rt::set_affinity(cpu.min(kino_rt::num_cpus() - 1));
}

fn bench_typed(n: usize) -> Result<Vec<f64>> {
    let root = unique_root("bench-ipc-typed");
    let r2 = root.clone();
    let echo = std::thread::spawn(move || -> Result<()> {
        pin(1);
        let bus = Bus::new(&r2, "echo", source::TEST)?;
        let mut sub = bus.subscriber::<Ping>()?;
        let mut publ = bus.publisher::<Pong>()?;
        let mut done = 0;
        let t0 = Instant::now();
        while done < n && t0.elapsed() < Duration::from_secs(60) {
            if let Some(p) = sub.next()? {
                publ.publish(&Pong(p.0))?;
                done += 1;
            }
        }
        Ok(())
    });
    pin(0);
    let bus = Bus::new(&root, "ping", source::TEST)?;
    let mut publ = bus.publisher::<Ping>()?;
    let mut sub = bus.subscriber::<Pong>()?;
    std::thread::sleep(Duration::from_millis(100));
    let mut out = Vec::with_capacity(n);
    for _ in 0..n {
        let t = kino_rt::now_ns();
        publ.publish(&Ping::default())?;
        let seq = publ.last_seq();
        loop {
            if let Some(p) = sub.next()? {
                if p.0.header.seq > 0 && p.0.header.stamp_ns >= t {
                    let _ = seq;
                    break;
                }
            }
            if kino_rt::now_ns() - t > 1_000_000_000 {
                bail!("typed bus echo timed out");
            }
        }
        out.push((kino_rt::now_ns() - t) as f64 / 1000.0);
    }
    echo.join()
        .map_err(|_| anyhow::anyhow!("echo thread panicked"))??;
    Ok(out)
}

fn bench_raw(n: usize) -> Result<Vec<f64>> {
    let root = unique_root("bench-ipc-raw");
    let out = raw_round_trips(&root, n);
    // Raw nodes have no bus to remove their root when the last one goes.
    kino_bus::remove_root(&root);
    out
}

fn raw_round_trips(root: &str, n: usize) -> Result<Vec<f64>> {
    use iceoryx2::prelude::*;
    let mk = |name: &str| -> Result<ServiceName> {
        ServiceName::new(&format!("kino/{root}/raw/{name}")).map_err(|e| anyhow::anyhow!("{e:?}"))
    };
    let (ping_name, pong_name) = (mk("ping")?, mk("pong")?);
    // The root's own configuration (its file prefix): with iceoryx2's defaults the nodes' files are `iox2_<hash>_…`,
    // outside every KINO root, so no run removes them, and the node counter segment is world-writable.
    let config = kino_bus::root_config(root)?;
    let (p2, q2, c2) = (ping_name, pong_name, config.clone());
    let echo = std::thread::spawn(move || -> Result<()> {
        pin(1);
        let node = NodeBuilder::new()
            .config(&c2)
            .create::<ipc::Service>()
            .map_err(|e| anyhow::anyhow!("{e:?}"))?;
        let ping = node
            .service_builder(&p2)
            .publish_subscribe::<Blob>()
            .open_or_create()
            .map_err(|e| anyhow::anyhow!("{e:?}"))?;
        let pong = node
            .service_builder(&q2)
            .publish_subscribe::<Blob>()
            .open_or_create()
            .map_err(|e| anyhow::anyhow!("{e:?}"))?;
        let sub = ping
            .subscriber_builder()
            .create()
            .map_err(|e| anyhow::anyhow!("{e:?}"))?;
        let publ = pong
            .publisher_builder()
            .create()
            .map_err(|e| anyhow::anyhow!("{e:?}"))?;
        let mut done = 0;
        let t0 = Instant::now();
        while done < n && t0.elapsed() < Duration::from_secs(60) {
            if let Ok(Some(s)) = sub.receive() {
                let _ = publ.send_copy(*s.payload());
                done += 1;
            }
        }
        Ok(())
    });
    pin(0);
    let node = NodeBuilder::new()
        .config(&config)
        .create::<ipc::Service>()
        .map_err(|e| anyhow::anyhow!("{e:?}"))?;
    let ping = node
        .service_builder(&ping_name)
        .publish_subscribe::<Blob>()
        .open_or_create()
        .map_err(|e| anyhow::anyhow!("{e:?}"))?;
    let pong = node
        .service_builder(&pong_name)
        .publish_subscribe::<Blob>()
        .open_or_create()
        .map_err(|e| anyhow::anyhow!("{e:?}"))?;
    let publ = ping
        .publisher_builder()
        .create()
        .map_err(|e| anyhow::anyhow!("{e:?}"))?;
    let sub = pong
        .subscriber_builder()
        .create()
        .map_err(|e| anyhow::anyhow!("{e:?}"))?;
    std::thread::sleep(Duration::from_millis(100));
    let mut out = Vec::with_capacity(n);
    for _ in 0..n {
        let t = kino_rt::now_ns();
        publ.send_copy(Blob::default())
            .map_err(|e| anyhow::anyhow!("{e:?}"))?;
        loop {
            if let Ok(Some(_)) = sub.receive() {
                break;
            }
            if kino_rt::now_ns() - t > 1_000_000_000 {
                bail!("raw iceoryx2 echo timed out");
            }
        }
        out.push((kino_rt::now_ns() - t) as f64 / 1000.0);
    }
    echo.join()
        .map_err(|_| anyhow::anyhow!("echo thread panicked"))??;
    Ok(out)
}

fn bench_uds(n: usize) -> Result<Vec<f64>> {
    use std::io::{Read, Write};
    let (mut a, mut b) = std::os::unix::net::UnixStream::pair()?;
    let echo = std::thread::spawn(move || -> std::io::Result<()> {
        pin(1);
        let mut buf = [0u8; 1024];
        for _ in 0..n {
            b.read_exact(&mut buf)?;
            b.write_all(&buf)?;
        }
        Ok(())
    });
    pin(0);
    let mut buf = [0u8; 1024];
    let mut out = Vec::with_capacity(n);
    for _ in 0..n {
        let t = kino_rt::now_ns();
        a.write_all(&buf)?;
        a.read_exact(&mut buf)?;
        out.push((kino_rt::now_ns() - t) as f64 / 1000.0);
    }
    echo.join()
        .map_err(|_| anyhow::anyhow!("echo thread panicked"))??;
    Ok(out)
}

/// `kino bench ipc --json`.
#[derive(Debug, Clone, Serialize)]
pub struct IpcBench {
    pub message_bytes: usize,
    pub round_trips: usize,
    pub typed_bus_us: Spread,
    pub raw_iceoryx2_us: Spread,
    pub unix_socket_us: Spread,
    pub ratio_bus_over_raw: Ratio,
    pub note: &'static str,
}

/// p50 and p99 of one figure over another.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Ratio {
    pub p50: f64,
    pub p99: f64,
}

/// 1 KiB round trips (at least 100): typed bus vs raw iceoryx2 vs Unix socket.
pub fn bench_ipc(round_trips: usize) -> Result<IpcBench> {
    let n = round_trips.max(100);
    let t = Spread::of(&mut bench_typed(n)?);
    let r = Spread::of(&mut bench_raw(n)?);
    let u = Spread::of(&mut bench_uds(n)?);
    Ok(IpcBench {
        message_bytes: std::mem::size_of::<Blob>(),
        round_trips: n,
        typed_bus_us: t,
        raw_iceoryx2_us: r,
        unix_socket_us: u,
        ratio_bus_over_raw: Ratio {
            p50: t.p50 / r.p50.max(1e-9),
            p99: t.p99 / r.p99.max(1e-9),
        },
        note: "typed bus = the latest-value blackboard path the control loop uses; raw = iceoryx2 publish-subscribe send_copy/receive; both busy-poll, threads pinned to CPU 0 and 1",
    })
}
