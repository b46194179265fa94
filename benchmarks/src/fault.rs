//! The fault helpers: misbehaving bus neighbours for the isolation benchmark, the bus walk and the tests, run as
//! `kino fault-helper <mode>` processes.

use std::path::Path;
use std::process::Child;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use anyhow::Result;
use ipc_schemas::{source, ControlStatus, Goal, JointCommand, PlannerLog, RobotState};
use kino_bus::Bus;
use kino_launch::child::{self, Launch};

/// What a fault helper does.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum FaultMode {
    /// Open readers of the loop's services and a planner-record publisher (killed and restarted by the caller).
    Churn,
    /// Publish planner records as fast as possible.
    Flood,
    /// Burn a CPU.
    Hog,
}

impl FaultMode {
    pub fn name(self) -> &'static str {
        match self {
            Self::Churn => "churn",
            Self::Flood => "flood",
            Self::Hog => "hog",
        }
    }
}

/// Runs one fault helper on `root` until SIGINT/SIGTERM, pinned to `cpu` if given.
pub fn run_helper(mode: FaultMode, root: &str, cpu: Option<usize>) -> Result<()> {
    if let Some(c) = cpu {
        let _ = kino_rt::set_affinity(c);
    }
    let stop = kino_rt::signals::install_stop_handlers();
    let running = || !stop.load(Ordering::Relaxed);
    match mode {
        FaultMode::Churn => {
            let bus = Bus::new(root, "fault-churn", source::TEST)?;
            let mut s1 = bus.subscriber::<RobotState>()?;
            let mut s2 = bus.subscriber::<JointCommand>()?;
            let mut s3 = bus.subscriber::<ControlStatus>()?;
            let mut s4 = bus.subscriber::<Goal>()?;
            // A latest-value topic has exactly one writer (the backend owns the object state): the churn publishes
            // on an event stream, whose connections come and go with it.
            let mut publ = bus.publisher::<PlannerLog>()?;
            let mut m = PlannerLog::default();
            m.json.set("{\"churn\":true}").ok();
            while running() {
                s1.poll();
                s2.poll();
                s3.poll();
                s4.poll();
                let _ = publ.publish(&m);
                std::thread::sleep(Duration::from_micros(500));
            }
        }
        FaultMode::Flood => {
            let bus = Bus::new(root, "fault-flood", source::TEST)?;
            let mut publ = bus.publisher::<PlannerLog>()?;
            let mut m = PlannerLog::default();
            m.json.set("{\"flood\":true}").ok();
            while running() {
                let _ = publ.publish(&m);
            }
        }
        FaultMode::Hog => {
            // Busy arithmetic the optimiser cannot drop.
            use rand::{Rng, SeedableRng};
            let mut rng = rand_pcg::Pcg64::seed_from_u64(0);
            while running() {
                std::hint::black_box(rng.next_u64());
            }
        }
    }
    Ok(())
}

/// The misbehaving neighbours on CPU 0 (the control loop is pinned to the last CPU) for `seconds`: a
/// planner-record flood, a CPU hog, and a bus client that is killed with SIGKILL and restarted every 200 ms.
/// `kino` is the CLI binary that runs `fault-helper`. Returns the number of kills.
pub fn run_fault_helpers(kino: &Path, root: &str, seconds: f64) -> Result<u64> {
    let helper = |mode: FaultMode| -> Result<Child> {
        Ok(Launch::new(kino)
            .args(["fault-helper", "--root", root, "--cpu", "0", mode.name()])
            .quiet()
            .spawn()?)
    };
    let mut kills = 0;
    let mut flood = helper(FaultMode::Flood)?;
    let mut hog = helper(FaultMode::Hog)?;
    let t0 = Instant::now();
    let mut churn = helper(FaultMode::Churn)?;
    while t0.elapsed().as_secs_f64() < seconds - 0.2 {
        std::thread::sleep(Duration::from_millis(200));
        let _ = churn.kill(); // SIGKILL
        let _ = churn.wait();
        kills += 1;
        churn = helper(FaultMode::Churn)?;
    }
    let _ = churn.kill();
    let _ = churn.wait();
    child::stop_all(&mut [&mut flood, &mut hog]);
    Ok(kills)
}
