//! Scenarios: backend × task × planner → a launch file. `kino demo` runs one under the supervisor.

use std::path::{Path, PathBuf};

use crate::recording::{recorder_process, RECORDING_NAME};
use crate::spec::{LaunchFile, ProcessKind, ProcessSpec};

/// The robot backend of a scenario.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Backend {
    /// The kinematic plant (the embedded default).
    Kinematic,
    /// MuJoCo physics, with a learned policy in `control`.
    Mujoco,
}

impl Backend {
    /// The backend's name as `--sim` spells it (and the reports' `backend` field).
    pub fn name(self) -> &'static str {
        match self {
            Self::Kinematic => "kinematic",
            Self::Mujoco => "mujoco",
        }
    }

    /// The backend a scenario with (or without) MuJoCo files runs on.
    pub fn of(mujoco: bool) -> Self {
        if mujoco {
            Self::Mujoco
        } else {
            Self::Kinematic
        }
    }
}

/// The object of the task.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Object {
    /// Two-handed box.
    Box,
    /// One-handed bucket.
    Bucket,
}

impl Object {
    pub fn name(self) -> &'static str {
        match self {
            Self::Box => "box",
            Self::Bucket => "bucket",
        }
    }

    /// The keyframe library's task of this object.
    pub fn task(self) -> kino_keyframes::library::Task {
        match self {
            Self::Box => kino_keyframes::library::Task::Box,
            Self::Bucket => kino_keyframes::library::Task::Bucket,
        }
    }

    /// Half-extents (m) of the library's source objects (the box of the motion clip, the bucket the bucket
    /// keyframes were authored for).
    pub fn half_extents(self) -> [f64; 3] {
        match self {
            Self::Box => [0.2355, 0.2295, 0.204],
            Self::Bucket => [0.15, 0.15, 0.17],
        }
    }
}

/// The robot of a MuJoCo scenario and what drives it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum MujocoRobot {
    /// The 29-DoF G1 (`robots/g1/g1_mjlab_nomesh.xml`): the holosoma walking policy for locomotion goals, the
    /// whole-body keyframe controller (`control --wbc`) for the manipulation stages. The task scenario.
    G1Wbc,
    /// The 12-DoF G1 (`robots/g1_12dof/g1_12dof.xml`) with the released Unitree walking LSTM: walks, cannot
    /// manipulate (no arms or waist in the model).
    G1Walk12,
}

/// MuJoCo backend files, all checked to exist.
#[derive(Debug, Clone, PartialEq)]
pub struct MujocoFiles {
    pub scene: PathBuf,
    pub robot: PathBuf,
    pub policy: PathBuf,
    pub policy_contract: PathBuf,
    /// Control runs the whole-body controller beside the policy, and the executive places goals for it.
    pub whole_body: bool,
}

/// The installed holosoma-inference package: `KINO_HOLOSOMA_DIR` (written by `tools/setup`), else the checkout's
/// venv.
pub fn holosoma_dir() -> PathBuf {
    if let Some(d) = std::env::var_os("KINO_HOLOSOMA_DIR") {
        return PathBuf::from(d);
    }
    let lib = checkout_dir().join(".venv/lib");
    std::fs::read_dir(&lib)
        .ok()
        .and_then(|rd| {
            rd.flatten()
                .map(|e| e.path().join("site-packages/holosoma_inference"))
                .find(|p| p.is_dir())
        })
        .unwrap_or_else(|| lib.join("python3/site-packages/holosoma_inference"))
}

/// A file a scenario needs that is not there.
#[derive(Debug, thiserror::Error)]
#[error("{} does not exist", .0.display())]
pub struct MissingFile(pub PathBuf);

/// The checkout this crate was built from.
pub fn checkout_dir() -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
}

impl MujocoFiles {
    /// Each file given, else the default of `which`: the box-and-bucket scene, and the robot, policy and contract
    /// of [`MujocoRobot`].
    pub fn resolve(
        which: MujocoRobot,
        scene: Option<PathBuf>,
        robot: Option<PathBuf>,
        policy: Option<PathBuf>,
        policy_contract: Option<PathBuf>,
    ) -> Result<Self, MissingFile> {
        let shared = kino_rt::shared_dir();
        let pick = |p: Option<PathBuf>, default: PathBuf| {
            let p = p.unwrap_or(default);
            if p.is_file() {
                Ok(p)
            } else {
                Err(MissingFile(p))
            }
        };
        let (robot_d, policy_d, contract_d) = match which {
            MujocoRobot::G1Wbc => (
                shared.join("robots/g1/g1_mjlab_nomesh.xml"),
                holosoma_dir().join("models/loco/g1_29dof/fastsac_g1_29dof.onnx"),
                "weights/holosoma_g1_29dof_loco.json",
            ),
            MujocoRobot::G1Walk12 => (
                shared.join("robots/g1_12dof/g1_12dof.xml"),
                shared.join("policies/g1_locomotion/g1_motion_lstm.onnx"),
                "weights/unitree_g1_walking.json",
            ),
        };
        Ok(Self {
            scene: pick(
                scene,
                kino_sim_mujoco::scenes_dir().join("g1_box_bucket.xml"),
            )?,
            robot: pick(robot, robot_d)?,
            policy: pick(policy, policy_d)?,
            policy_contract: pick(policy_contract, checkout_dir().join(contract_d))?,
            whole_body: which == MujocoRobot::G1Wbc,
        })
    }
}

/// Backend × task × planner, and where the run goes.
#[derive(Debug, Clone)]
pub struct Scenario {
    pub root: String,
    pub instruction: String,
    pub object: Object,
    /// `builtin`, or `ollama:URL#MODEL` / `openai:URL#MODEL` through the `vlm_gateway` process.
    pub planner: String,
    pub target: [f64; 2],
    /// Where the object starts (x, y; it rests on the floor, unturned).
    pub object_at: [f64; 2],
    pub object_half: [f64; 3],
    /// `None`: the kinematic plant.
    pub mujoco: Option<MujocoFiles>,
    /// MuJoCo: physics steps only when control has answered the last state (`--lockstep` on sim and control), so
    /// the run is the same on a loaded 2-core machine as on the robot's computer, only slower than real time.
    pub lockstep: bool,
    pub timeout_s: f64,
    pub run_dir: PathBuf,
    pub record: bool,
    /// Serve the live Foxglove view on this address (`kino demo --foxglove`).
    pub foxglove: Option<String>,
    /// CPUs of this machine (control is pinned to the last when there are several).
    pub ncpu: usize,
    /// Restarts the supervisor grants each process (`kino chaos` kills many).
    pub restart_budget: u32,
    /// MuJoCo: the object's pose comes from the `perception` process (the head camera's AprilTags and the hands'
    /// hold), not from the simulator, whose truth goes to the evaluation topic only.
    pub perception: bool,
}

fn s(v: &str) -> String {
    v.to_string()
}

impl Scenario {
    /// Where the executive writes its summary.
    pub fn summary_path(&self) -> PathBuf {
        self.run_dir.join("summary.json")
    }

    /// The backend's report (steps, invalid commands), written when it stops.
    pub fn sim_report_path(&self) -> PathBuf {
        self.run_dir.join("sim_report.json")
    }

    /// The executive's journal: a restarted executive resumes the task from it.
    pub fn journal_path(&self) -> PathBuf {
        self.run_dir.join("executive.journal")
    }

    /// The recording the scenario writes, if it records.
    pub fn recording_path(&self) -> Option<PathBuf> {
        self.record.then(|| self.run_dir.join(RECORDING_NAME))
    }

    /// The launch file: backend, control, retarget, path planner, the gateway for a VLM planner, the recorder,
    /// and the executive last (the run ends when it exits; killed, it is restarted and resumes from its journal).
    pub fn launch_file(&self) -> LaunchFile {
        let mut control = ProcessSpec::new(
            "control",
            ProcessKind::Control,
            vec![s("--priority"), s("80")],
        );
        if self.ncpu > 1 {
            control
                .args
                .extend([s("--cpu"), (self.ncpu - 1).to_string()]);
        }
        let path = |p: &Path| p.display().to_string();
        let (o, h) = (self.object_at, self.object_half);
        let object = format!("{},{},{},0", o[0], o[1], h[2]);
        let sim_args = match &self.mujoco {
            Some(m) => {
                if self.lockstep {
                    control.args.push(s("--lockstep"));
                }
                if m.whole_body {
                    control.args.push(s("--wbc"));
                }
                control.args.extend([
                    s("--policy"),
                    path(&m.policy),
                    s("--policy-contract"),
                    path(&m.policy_contract),
                    s("--config"),
                    path(&kino_sim_mujoco::scenes_dir().join("control_sim.toml")),
                ]);
                // The third-person image the VLM planner sees with each request, and the head camera (recorded,
                // on the live view, and perception's input): --camera-hz 1 each, 5 with perception.
                let mut a = vec![
                    s("--backend"),
                    s(Backend::Mujoco.name()),
                    s("--scene"),
                    path(&m.scene),
                    s("--robot"),
                    path(&m.robot),
                    // One argument with `=`: a negative coordinate would read as a flag.
                    format!("--object={object}"),
                    s("--start"),
                    s("0,0,0"),
                    s("--head-camera"),
                ];
                if self.perception {
                    // The detector's frames: 5 Hz at the D435's 640x480 (both cameras share rate and size).
                    a.extend([
                        s("--camera-hz"),
                        s("5"),
                        s("--camera-size"),
                        s("640x480"),
                        s("--perceived-object"),
                    ]);
                } else {
                    a.extend([s("--camera-hz"), s("1")]);
                }
                if self.lockstep {
                    a.push(s("--lockstep"));
                    if self.perception {
                        // The camera and the detector run on the wall clock: the robot must not move faster.
                        a.push(s("--paced"));
                    }
                }
                a
            }
            None => {
                vec![
                    // One argument with `=`: a negative coordinate would read as a flag.
                    format!("--object={object}"),
                    s("--object-half"),
                    format!("{},{},{}", h[0], h[1], h[2]),
                ]
            }
        };
        let mut sim_args = sim_args;
        sim_args.extend([s("--report-json"), path(&self.sim_report_path())]);
        let mut processes = vec![
            ProcessSpec::new("sim", ProcessKind::Sim, sim_args),
            control,
            ProcessSpec::new("retarget", ProcessKind::Retarget, vec![]),
            ProcessSpec::new("path_planner", ProcessKind::PathPlanner, vec![]),
        ];
        if self.perception && self.mujoco.is_some() {
            // Low priority and off the control CPU, like the live view.
            let cpus = (0..self.ncpu.saturating_sub(1)).collect();
            processes.push(ProcessSpec {
                cpus,
                nice: 10,
                ..ProcessSpec::new("perception", ProcessKind::Perception, vec![])
            });
        }
        let builtin = self.planner == "builtin";
        if !builtin {
            processes.push(ProcessSpec::new(
                "vlm_gateway",
                ProcessKind::VlmGateway,
                vec![s("serve"), s("--planner"), self.planner.clone()],
            ));
        }
        if self.record {
            processes.push(recorder_process("recorder", &self.run_dir, vec![], true));
        }
        if let Some(addr) = &self.foxglove {
            let cpus = (0..self.ncpu.saturating_sub(1)).collect();
            processes.push(crate::foxglove::bridge_process(
                addr,
                Some(self.target),
                cpus,
            ));
        }
        let mut exec = ProcessSpec::new(
            "executive",
            ProcessKind::Executive,
            vec![
                s("--instruction"),
                self.instruction.clone(),
                s("--task"),
                s(self.object.name()),
                s("--planner"),
                s(if builtin { "builtin" } else { "vlm" }),
                format!("--target={},{}", self.target[0], self.target[1]),
                s("--timeout-s"),
                self.timeout_s.to_string(),
                s("--summary-json"),
                path(&self.summary_path()),
                s("--journal"),
                path(&self.journal_path()),
            ],
        );
        if self.mujoco.as_ref().is_some_and(|m| m.whole_body) {
            exec.args.push(s("--whole-body"));
        }
        if self.mujoco.is_some() && self.lockstep {
            // Physics runs as fast as the loop answers: goal times and object speeds in simulated time.
            exec.args.extend([s("--clock"), s("robot")]);
        }
        processes.push(exec);
        // Every process the supervisor may restart runs off the control CPU, as the robot's units place them
        // (`CPUAffinity=`): a process's start and its teardown after a kill are kernel work on whatever CPU it
        // runs on, and `kino chaos` measured them in the loop's wake latency when they could land on its CPU.
        // The robot backend (here the simulator) stands for the robot and is left where the kernel puts it.
        if self.ncpu > 1 {
            for p in processes
                .iter_mut()
                .filter(|p| !matches!(p.kind, ProcessKind::Control | ProcessKind::Sim))
                .filter(|p| p.cpus.is_empty())
            {
                p.cpus = (0..self.ncpu - 1).collect();
            }
        }
        LaunchFile {
            restart_budget: self.restart_budget,
            process: processes,
            ..LaunchFile::new(self.root.clone())
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scenario() -> Scenario {
        Scenario {
            root: "demo-1".into(),
            instruction: "Pick up the box.".into(),
            object: Object::Bucket,
            planner: "builtin".into(),
            target: [2.5, 1.0],
            object_at: [1.5, 0.0],
            object_half: Object::Bucket.half_extents(),
            mujoco: None,
            lockstep: false,
            timeout_s: 60.0,
            run_dir: "/tmp/run".into(),
            record: false,
            foxglove: None,
            ncpu: 4,
            restart_budget: 5,
            perception: false,
        }
    }

    fn args<'a>(f: &'a LaunchFile, name: &str) -> &'a [String] {
        &f.process.iter().find(|p| p.name == name).unwrap().args
    }

    #[test]
    fn a_kinematic_scenario_places_the_object_and_pins_control_to_the_last_cpu() {
        let f = scenario().launch_file();
        let names: Vec<&str> = f.process.iter().map(|p| p.name.as_str()).collect();
        assert_eq!(
            names,
            ["sim", "control", "retarget", "path_planner", "executive"]
        );
        assert_eq!(
            args(&f, "sim"),
            [
                "--object=1.5,0,0.17,0",
                "--object-half",
                "0.15,0.15,0.17",
                "--report-json",
                "/tmp/run/sim_report.json"
            ]
        );
        assert_eq!(args(&f, "control"), ["--priority", "80", "--cpu", "3"]);
        // What the supervisor restarts stays off the control CPU; the robot backend is not pinned.
        for p in &f.process {
            match p.name.as_str() {
                "control" | "sim" => assert!(p.cpus.is_empty(), "{}", p.name),
                _ => assert_eq!(p.cpus, vec![0, 1, 2], "{}", p.name),
            }
        }
        let ex = args(&f, "executive");
        assert!(ex.windows(2).any(|w| w == ["--task", "bucket"]));
        assert!(ex
            .windows(2)
            .any(|w| w == ["--summary-json", "/tmp/run/summary.json"]));
        assert!(ex
            .windows(2)
            .any(|w| w == ["--journal", "/tmp/run/executive.journal"]));
        assert!(
            f.process.last().unwrap().restart,
            "a killed executive is restarted (the run ends when it exits)"
        );
        assert_eq!(f.restart_budget, 5);
    }

    #[test]
    fn a_vlm_planner_adds_the_gateway_and_recording_adds_the_recorder() {
        let mut sc = scenario();
        sc.planner = "ollama:http://h:1#m".into();
        sc.record = true;
        sc.ncpu = 1;
        let f = sc.launch_file();
        assert_eq!(
            args(&f, "vlm_gateway"),
            ["serve", "--planner", "ollama:http://h:1#m"]
        );
        assert!(args(&f, "executive")
            .windows(2)
            .any(|w| w == ["--planner", "vlm"]));
        assert!(f.process.iter().any(|p| p.is_recorder()));
        assert_eq!(
            args(&f, "control"),
            ["--priority", "80"],
            "one CPU: not pinned"
        );
        assert_eq!(
            sc.recording_path(),
            Some(PathBuf::from("/tmp/run/recording.mcap"))
        );
    }

    #[test]
    fn a_mujoco_scenario_runs_the_policy_in_control_and_the_camera_in_sim() {
        let mut sc = scenario();
        sc.mujoco = Some(MujocoFiles {
            scene: "/s.xml".into(),
            robot: "/r.xml".into(),
            policy: "/p.onnx".into(),
            policy_contract: "/c.json".into(),
            whole_body: false,
        });
        let f = sc.launch_file();
        let sim = args(&f, "sim");
        assert_eq!(&sim[..4], ["--backend", "mujoco", "--scene", "/s.xml"]);
        assert!(sim.windows(2).any(|w| w == ["--camera-hz", "1"]));
        assert!(sim.iter().any(|a| a == "--object=1.5,0,0.17,0"));
        assert!(sim.iter().any(|a| a == "--head-camera"));
        assert!(!sim.iter().any(|a| a == "--lockstep"));
        let control = args(&f, "control");
        assert!(control.windows(2).any(|w| w == ["--policy", "/p.onnx"]));
        assert!(!control.iter().any(|a| a == "--wbc"));
        assert!(!args(&f, "executive").iter().any(|a| a == "--whole-body"));
    }

    #[test]
    fn a_perception_scenario_runs_the_detector_off_the_control_cpu_and_paces_lockstep_to_the_wall_clock(
    ) {
        let mut sc = scenario();
        sc.lockstep = true;
        sc.perception = true;
        sc.mujoco = Some(MujocoFiles {
            scene: "/s.xml".into(),
            robot: "/r.xml".into(),
            policy: "/p.onnx".into(),
            policy_contract: "/c.json".into(),
            whole_body: true,
        });
        let f = sc.launch_file();
        let sim = args(&f, "sim");
        for flag in [
            "--perceived-object",
            "--lockstep",
            "--paced",
            "--head-camera",
        ] {
            assert!(sim.iter().any(|a| a == flag), "{flag}: {sim:?}");
        }
        assert!(sim.windows(2).any(|w| w == ["--camera-hz", "5"]), "{sim:?}");
        assert!(
            sim.windows(2).any(|w| w == ["--camera-size", "640x480"]),
            "{sim:?}"
        );
        let p = f
            .process
            .iter()
            .find(|p| p.kind == ProcessKind::Perception)
            .expect("a perception process");
        assert!(
            p.nice > 0 && !p.cpus.is_empty() && !p.cpus.contains(&(sc.ncpu - 1)),
            "{p:?}"
        );
        // Without perception: no such process, the truth on the object topic.
        sc.perception = false;
        let f = sc.launch_file();
        assert!(!f.process.iter().any(|p| p.kind == ProcessKind::Perception));
        assert!(!args(&f, "sim")
            .iter()
            .any(|a| a == "--perceived-object" || a == "--paced"));
    }

    #[test]
    fn the_whole_body_scenario_runs_the_controller_in_lockstep_and_tells_the_executive() {
        let mut sc = scenario();
        sc.lockstep = true;
        sc.mujoco = Some(MujocoFiles {
            scene: "/s.xml".into(),
            robot: "/g1.xml".into(),
            policy: "/p.onnx".into(),
            policy_contract: "/c.json".into(),
            whole_body: true,
        });
        let f = sc.launch_file();
        assert!(args(&f, "sim").iter().any(|a| a == "--lockstep"));
        let control = args(&f, "control");
        assert!(control.iter().any(|a| a == "--lockstep") && control.iter().any(|a| a == "--wbc"));
        let ex = args(&f, "executive");
        assert!(ex.iter().any(|a| a == "--whole-body"));
        assert!(ex.windows(2).any(|w| w == ["--clock", "robot"]));
    }

    #[test]
    fn a_foxglove_address_adds_the_bridge_off_the_control_cpu_drawing_the_target() {
        let mut sc = scenario();
        sc.foxglove = Some("127.0.0.1:8765".into());
        let f = sc.launch_file();
        let b = f
            .process
            .iter()
            .find(|p| p.kind == ProcessKind::Foxglove)
            .unwrap();
        assert_eq!(b.args, ["--bind", "127.0.0.1:8765", "--target=2.5,1"]);
        assert_eq!(b.cpus, vec![0, 1, 2]);
        assert_eq!(f.process.last().unwrap().name, "executive");
    }

    #[test]
    fn a_missing_mujoco_file_is_named() {
        let e = MujocoFiles::resolve(
            MujocoRobot::G1Wbc,
            Some("/no/scene.xml".into()),
            None,
            None,
            None,
        )
        .unwrap_err();
        assert_eq!(e.0, PathBuf::from("/no/scene.xml"));
    }
}
