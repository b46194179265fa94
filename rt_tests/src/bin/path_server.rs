//! Test peer: a path-planning server on a root that either answers every request (`answer`: the response's
//! `length_m` is 42) or takes a request and never answers it (`hold`: it prints `holding` and sleeps, as a
//! planner stuck in a long computation would, until it is killed).

use std::time::Duration;

use ipc_schemas::{source, PathRequest, PathResponse, Topic};
use kino_bus::Bus;

fn main() -> anyhow::Result<()> {
    let mut args = std::env::args().skip(1);
    let root = args.next().expect("root");
    let hold = match args.next().as_deref() {
        Some("hold") => true,
        Some("answer") => false,
        other => anyhow::bail!("mode: hold or answer, not {other:?}"),
    };
    let bus = Bus::new(&root, "path-server", source::TEST)?;
    let server = bus.server::<PathRequest, PathResponse>(Topic::Path)?;
    println!("ready");
    loop {
        server.serve_pending(|r| {
            if hold {
                println!("holding {}", r.request_id);
                loop {
                    std::thread::sleep(Duration::from_secs(1));
                }
            }
            PathResponse {
                request_id: r.request_id,
                length_m: 42.0,
                ..Default::default()
            }
        })?;
        std::thread::sleep(Duration::from_micros(200));
    }
}
