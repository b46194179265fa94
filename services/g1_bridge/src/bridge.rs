//! The bridge loop: DDS in and out, the bus in and out, and the safety layer deciding every command.
//!
//! The robot clocks the bridge: each accepted LowState is published on the bus at once and answered at once with
//! a LowCmd built from the latest bus joint command (control's command computed from the previous state), so the
//! bridge adds no queueing of its own. When no LowState arrives, a fallback timer (one period after the last send)
//! keeps LowCmd flowing, which is how damping reaches the robot when its state stream stops.

use crate::codec::{DecodeError, ImuState, LowCmd, LowState};
use crate::config::BridgeConfig;
use crate::dds::{DdsError, DdsTransport};
use crate::safety::{DampingCause, Decision, Field, Safety, SafetyCounters};
use crate::translate;
use ipc_schemas::{JointCommand, RobotState};
use kino_rt::now_ns;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

#[derive(Debug, thiserror::Error)]
pub enum BridgeError {
    #[error(transparent)]
    Dds(#[from] DdsError),
    #[error("bus: {0}")]
    Bus(#[from] kino_bus::BusError),
    #[error(
        "refusing to command this robot: LowState reports mode_machine {got}, the configuration is for {expected} \
         (5 = G1 29-DoF rev 1.0); nothing was sent"
    )]
    WrongRobot { got: u8, expected: u8 },
    #[error("no valid rt/lowstate within {0:?}: is the robot on this interface and domain, and its CRC right?")]
    NoLowState(Duration),
}

/// The bus side of the bridge, so the loop can be driven by the real iceoryx2 bus or by a test double.
pub trait BusPort {
    /// Publishes the robot state translated from an accepted LowState.
    fn publish_state(&mut self, state: &RobotState) -> Result<(), BridgeError>;
    /// The newest joint command seen (polled every iteration).
    fn latest_command(&mut self) -> Option<JointCommand>;
}

/// The iceoryx2 bus: publishes RobotState, subscribes JointCommand.
pub struct KinoBus {
    state_pub: kino_bus::Publisher<RobotState>,
    cmd_sub: kino_bus::Subscriber<JointCommand>,
    /// Last: dropped after its ports, so that the last node out removes the root's files ([`kino_bus::Bus`]).
    _bus: kino_bus::Bus,
}

impl KinoBus {
    pub fn open(root: &str, node_name: &str) -> Result<Self, BridgeError> {
        let bus = kino_bus::Bus::new(root, node_name, ipc_schemas::source::G1_BRIDGE)?;
        let state_pub = bus.publisher::<RobotState>()?;
        let cmd_sub = bus.subscriber::<JointCommand>()?;
        Ok(Self {
            _bus: bus,
            state_pub,
            cmd_sub,
        })
    }
}

impl BusPort for KinoBus {
    fn publish_state(&mut self, state: &RobotState) -> Result<(), BridgeError> {
        self.state_pub.publish(state)?;
        Ok(())
    }
    fn latest_command(&mut self) -> Option<JointCommand> {
        self.cmd_sub.poll();
        self.cmd_sub.latest().copied()
    }
}

/// Counters of the DDS side.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct BridgeStats {
    pub lowstate_ok: u64,
    /// Frames whose CRC did not match their content: counted and dropped.
    pub lowstate_bad_crc: u64,
    /// Frames too short or with an unknown encapsulation: counted and dropped.
    pub lowstate_malformed: u64,
    pub imu_ok: u64,
    pub imu_malformed: u64,
    pub lowcmd_sent: u64,
    pub lowcmd_write_errors: u64,
    pub safety: SafetyCounters,
}

/// A sink for the bridge's human-readable messages (stderr in the binary, captured in tests).
pub type Log = Box<dyn FnMut(&str) + Send>;

pub struct Bridge<B: BusPort> {
    cfg: BridgeConfig,
    dds: DdsTransport,
    bus: B,
    safety: Safety,
    out: LowCmd,
    state_msg: RobotState,
    torso: Option<(ImuState, u64)>,
    /// The base-state estimator (None only if the shipped description could not build it, which is logged).
    est: Option<kino_estimator::Estimator>,
    last_forwarded_seq: u64,
    stats: BridgeStats,
    last_class: Option<u8>,
    log: Log,
}

fn ms_ns(ms: f64) -> u64 {
    (ms * 1e6) as u64
}

/// Human-readable reason for a decision (logged on every change of kind).
pub fn describe(d: &Decision) -> String {
    match d {
        Decision::WaitingForState => "waiting for rt/lowstate".into(),
        Decision::Refused {
            mode_machine,
            expected,
        } => {
            format!("refused: mode_machine {mode_machine}, expected {expected}")
        }
        Decision::Forward { seq } => format!("forwarding control's commands (seq {seq})"),
        Decision::Damping(c) => format!(
            "damping: {}",
            match c {
                DampingCause::NoCommand => "no joint command from control yet".to_string(),
                DampingCause::CommandStale { age_ms } =>
                    format!("control dead or silent: last joint command is {age_ms:.1} ms old"),
                DampingCause::CommandRejected {
                    joint,
                    field,
                    value,
                } => format!(
                    "joint command rejected by the safety limits: joint {joint} ({}) {} = {value}",
                    kino_robot::JOINTS[*joint].name,
                    match field {
                        Field::Q => "q",
                        Field::Dq => "dq",
                        Field::Kp => "kp",
                        Field::Kd => "kd",
                        Field::Tau => "tau",
                    }
                ),
                DampingCause::Requested => "control requests damping".to_string(),
                DampingCause::LowStateStale { age_ms } =>
                    format!("no valid LowState for {age_ms:.1} ms"),
                DampingCause::EStop =>
                    "emergency stop from the wireless remote (latched)".to_string(),
            }
        ),
    }
}

impl<B: BusPort> Bridge<B> {
    pub fn new(cfg: BridgeConfig, dds: DdsTransport, bus: B, mut log: Log) -> Self {
        let est = match kino_estimator::Estimator::g1(kino_estimator::EstimatorConfig::default()) {
            Ok(e) => Some(e),
            Err(e) => {
                log(&format!(
                    "no state estimator ({e}): the robot state carries no root pose or base velocity"
                ));
                None
            }
        };
        Self {
            est,
            safety: Safety::new(cfg.safety.clone()),
            cfg,
            dds,
            bus,
            out: LowCmd::default(),
            state_msg: RobotState::default(),
            torso: None,
            last_forwarded_seq: 0,
            stats: BridgeStats::default(),
            last_class: None,
            log,
        }
    }

    pub fn stats(&self) -> BridgeStats {
        BridgeStats {
            safety: self.safety.counters(),
            ..self.stats
        }
    }

    pub fn dds(&self) -> &DdsTransport {
        &self.dds
    }

    /// Takes every pending DDS sample; returns whether a valid LowState arrived (it is then already on the bus).
    fn poll_dds(&mut self, now: u64) -> Result<bool, BridgeError> {
        let mut latest: Option<LowState> = None;
        let mut torso: Option<ImuState> = None;
        let (mut ok, mut bad_crc, mut malformed, mut imu_ok, mut imu_bad) =
            (0u64, 0u64, 0u64, 0u64, 0u64);
        self.dds.poll(
            |bytes| match LowState::decode_checked(bytes) {
                Ok(s) => {
                    ok += 1;
                    latest = Some(s);
                }
                Err(DecodeError::Crc { .. }) => bad_crc += 1,
                Err(_) => malformed += 1,
            },
            |bytes| match ImuState::decode_cdr(bytes) {
                Ok(i) => {
                    imu_ok += 1;
                    torso = Some(i);
                }
                Err(_) => imu_bad += 1,
            },
        )?;
        if bad_crc + malformed > 0
            && self.stats.lowstate_bad_crc + self.stats.lowstate_malformed == 0
        {
            (self.log)(&format!("dropping LowState frames: {bad_crc} with a bad CRC, {malformed} malformed (counted)"));
        }
        self.stats.lowstate_ok += ok;
        self.stats.lowstate_bad_crc += bad_crc;
        self.stats.lowstate_malformed += malformed;
        self.stats.imu_ok += imu_ok;
        self.stats.imu_malformed += imu_bad;
        if let Some(t) = torso {
            self.torso = Some((t, now));
        }
        let Some(state) = latest else {
            return Ok(false);
        };
        self.safety.on_lowstate(now, &state);
        if matches!(self.safety.decision(now), Decision::Refused { .. }) {
            // Not our robot: nothing it reports goes onto the bus either.
            return Ok(true);
        }
        let torso_fresh = self
            .torso
            .as_ref()
            .filter(|(_, t)| now.saturating_sub(*t) <= ms_ns(self.cfg.safety.lowstate_timeout_ms))
            .map(|(i, _)| i);
        let damping = !matches!(self.last_class, Some(2));
        translate::robot_state(
            &mut self.state_msg,
            &state,
            torso_fresh,
            self.last_forwarded_seq,
            damping,
        );
        if let Some(est) = &mut self.est {
            translate::estimate_root(est, &mut self.state_msg);
        }
        self.bus.publish_state(&self.state_msg)?;
        Ok(true)
    }

    fn send(&mut self, now: u64) -> Result<Decision, BridgeError> {
        if let Some(c) = self.bus.latest_command() {
            self.safety.on_command(&translate::joint_targets(&c));
        }
        let d = self.safety.tick(now, &mut self.out);
        match d {
            Decision::WaitingForState | Decision::Refused { .. } => {}
            _ => {
                if let Decision::Forward { seq } = d {
                    self.last_forwarded_seq = seq;
                }
                match self.dds.write(&self.out) {
                    Ok(()) => self.stats.lowcmd_sent += 1,
                    Err(e) => {
                        if self.stats.lowcmd_write_errors == 0 {
                            (self.log)(&format!(
                                "rt/lowcmd write failed (counted from now on): {e}"
                            ));
                        }
                        self.stats.lowcmd_write_errors += 1;
                    }
                }
            }
        }
        if self.last_class != Some(d.class()) {
            self.last_class = Some(d.class());
            (self.log)(&describe(&d));
        }
        Ok(d)
    }

    /// Start-up: waits for the first CRC-valid LowState (up to `timeout`, forever when `None`) and checks the robot.
    /// Nothing is sent before it returns Ok.
    pub fn wait_for_robot(
        &mut self,
        timeout: Option<Duration>,
        stop: &AtomicBool,
    ) -> Result<(), BridgeError> {
        let start = now_ns();
        let mut next_note = start;
        loop {
            if stop.load(Ordering::Relaxed) {
                return Ok(());
            }
            let now = now_ns();
            if now >= next_note {
                (self.log)(&format!(
                    "waiting for rt/lowstate (domain {}, interface {})",
                    self.cfg.dds.domain_id,
                    self.cfg.dds.interface.as_deref().unwrap_or("auto")
                ));
                next_note = now + 2_000_000_000;
            }
            if let Some(t) = timeout {
                if now - start > t.as_nanos() as u64 {
                    return Err(BridgeError::NoLowState(t));
                }
            }
            self.dds.wait(50_000_000)?;
            let now = now_ns();
            if self.poll_dds(now)? {
                // Decide without sending: only whether the robot was accepted matters here.
                match self.safety.decision(now) {
                    Decision::Refused {
                        mode_machine,
                        expected,
                    } => {
                        return Err(BridgeError::WrongRobot {
                            got: mode_machine,
                            expected,
                        })
                    }
                    Decision::WaitingForState => continue,
                    _ => {
                        (self.log)(&format!(
                            "robot found: mode_machine {} (G1 29-DoF rev 1.0 = 5), bad-CRC frames so far {}",
                            self.safety.mode_machine(),
                            self.stats.lowstate_bad_crc
                        ));
                        return Ok(());
                    }
                }
            }
        }
    }

    /// Runs until `stop` is set, then sends damping for `shutdown_damping` before returning the counters.
    pub fn run(
        &mut self,
        stop: &AtomicBool,
        shutdown_damping: Duration,
    ) -> Result<BridgeStats, BridgeError> {
        let period = ms_ns(self.cfg.rt.period_ms);
        let mut next = now_ns() + period;
        while !stop.load(Ordering::Relaxed) {
            let now = now_ns();
            if now < next {
                self.dds.wait((next - now) as i64)?;
            }
            let now = now_ns();
            let fresh = self.poll_dds(now)?;
            if fresh || now >= next {
                if let Decision::Refused {
                    mode_machine,
                    expected,
                } = self.send(now)?
                {
                    return Err(BridgeError::WrongRobot {
                        got: mode_machine,
                        expected,
                    });
                }
                next = now + period;
            }
        }
        // Leave the robot damped rather than with a last stiff command it would hold on its own.
        if self.safety.mode_machine() != 0 {
            let end = now_ns() + shutdown_damping.as_nanos() as u64;
            let kd = self.cfg.safety.damping_kd;
            while now_ns() < end {
                crate::safety::fill_damping_command(&mut self.out, kd, self.safety.mode_machine());
                if self.dds.write(&self.out).is_ok() {
                    self.stats.lowcmd_sent += 1;
                }
                std::thread::sleep(Duration::from_nanos(period));
            }
            (self.log)("stopped: sent damping before exit");
        }
        Ok(self.stats())
    }
}

/// A DDS echo without the bridge logic: answers every CRC-valid LowState with a sealed damping LowCmd carrying the
/// state's tick in `reserve[0]`. The benchmark's "DDS round trip alone".
pub fn run_echo(dds: &mut DdsTransport, stop: &AtomicBool, kd: f32) -> Result<u64, BridgeError> {
    let mut out = LowCmd::default();
    let mut sent = 0;
    while !stop.load(Ordering::Relaxed) {
        dds.wait(20_000_000)?;
        let mut latest: Option<LowState> = None;
        dds.poll(
            |b| {
                if let Ok(s) = LowState::decode_checked(b) {
                    latest = Some(s);
                }
            },
            |_| {},
        )?;
        if let Some(s) = latest {
            crate::safety::fill_damping_command(&mut out, kd, s.mode_machine);
            out.reserve[0] = s.tick;
            out.seal();
            dds.write(&out)?;
            sent += 1;
        }
    }
    Ok(sent)
}
