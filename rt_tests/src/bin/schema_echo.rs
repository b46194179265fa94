//! Test peer: echoes every bus message type from root A to root B (the test compares payloads byte for byte), and
//! answers the request–response services on root A with responses carrying the request id.

use std::time::{Duration, Instant};

use ipc_schemas::*;
use kino_bus::Bus;

fn main() -> anyhow::Result<()> {
    let mut args = std::env::args().skip(1);
    let a = args.next().expect("root A");
    let b = args.next().expect("root B");
    let seconds: f64 = args.next().map(|s| s.parse().unwrap()).unwrap_or(10.0);
    let bus_a = Bus::new(&a, "echo-in", source::TEST)?;
    let bus_b = Bus::new(&b, "echo-out", source::TEST)?;
    macro_rules! pair {
        ($t:ty) => {
            (bus_a.subscriber::<$t>()?, bus_b.publisher::<$t>()?)
        };
    }
    let mut p1 = pair!(RobotState);
    let mut p2 = pair!(ObjectState);
    let mut p3 = pair!(JointCommand);
    let mut p4 = pair!(Goal);
    let mut p5 = pair!(ControlStatus);
    let mut p6 = pair!(CameraFrame);
    let mut p7 = pair!(PlannerLog);
    let mut p8 = pair!(SafetyOverride);
    let mut p9 = pair!(VlmRequest);
    let mut p10 = pair!(VlmReply);
    let retarget = bus_a.server::<RetargetRequest, RetargetResponse>(Topic::Retarget)?;
    let path = bus_a.server::<PathRequest, PathResponse>(Topic::Path)?;
    println!("ready");
    let t0 = Instant::now();
    while t0.elapsed().as_secs_f64() < seconds {
        macro_rules! echo {
            ($p:expr) => {
                while let Some(m) = $p.0.next()? {
                    $p.1.publish(&m)?;
                }
            };
        }
        echo!(p1);
        echo!(p2);
        echo!(p3);
        echo!(p4);
        echo!(p5);
        echo!(p6);
        echo!(p7);
        echo!(p8);
        echo!(p9);
        echo!(p10);
        retarget.serve_pending(|r| RetargetResponse {
            request_id: r.request_id,
            keyframe: r.keyframe,
            iterations: 7,
            ..Default::default()
        })?;
        path.serve_pending(|r| {
            let mut resp = PathResponse {
                request_id: r.request_id,
                num_goals: 1,
                ..Default::default()
            };
            resp.goals[0] = r.goal;
            resp
        })?;
        std::thread::sleep(Duration::from_micros(200));
    }
    Ok(())
}
