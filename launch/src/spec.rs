//! The launch spec: a TOML launch file (bus root, restart policy, processes, QoS overrides) and its validation
//! into a [`Plan`] whose binaries all exist.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use ipc_schemas::Topic;
use kino_bus::{Qos, QosTable};

/// What a process is; each kind but `Custom` runs the project binary of its name.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ProcessKind {
    Control,
    Sim,
    Retarget,
    PathPlanner,
    VlmGateway,
    Executive,
    Recorder,
    G1Bridge,
    /// The live Foxglove view (`foxglove_bridge`).
    Foxglove,
    /// The object's pose from the head camera (`perception`).
    Perception,
    /// Any other program, named by `binary`.
    Custom,
}

impl ProcessKind {
    /// The kinds that run a project binary.
    pub const PROJECT: [ProcessKind; 10] = [
        Self::Control,
        Self::Sim,
        Self::Retarget,
        Self::PathPlanner,
        Self::VlmGateway,
        Self::Executive,
        Self::Recorder,
        Self::G1Bridge,
        Self::Foxglove,
        Self::Perception,
    ];

    /// The name in launch files, which is also the binary's name.
    pub fn name(self) -> &'static str {
        match self {
            Self::Control => "control",
            Self::Sim => "sim",
            Self::Retarget => "retarget",
            Self::PathPlanner => "path_planner",
            Self::VlmGateway => "vlm_gateway",
            Self::Executive => "executive",
            Self::Recorder => "recorder",
            Self::G1Bridge => "g1_bridge",
            Self::Foxglove => "foxglove_bridge",
            Self::Perception => "perception",
            Self::Custom => "custom",
        }
    }
}

#[derive(Debug, Clone, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LaunchFile {
    /// Bus root of this run.
    pub root: String,
    #[serde(default = "default_backoff")]
    pub restart_backoff_ms: u64,
    #[serde(default = "default_budget")]
    pub restart_budget: u32,
    #[serde(default = "default_sweep")]
    pub sweep_interval_ms: u64,
    #[serde(default)]
    pub process: Vec<ProcessSpec>,
    /// QoS overrides per topic name (validated: loop topics must keep safe overflow).
    #[serde(default)]
    pub bus: BTreeMap<String, Qos>,
}

fn default_backoff() -> u64 {
    200
}
fn default_budget() -> u32 {
    10
}
fn default_sweep() -> u64 {
    500
}

impl LaunchFile {
    /// A launch file with the default restart policy and no processes yet.
    pub fn new(root: impl Into<String>) -> Self {
        Self {
            root: root.into(),
            restart_backoff_ms: default_backoff(),
            restart_budget: default_budget(),
            sweep_interval_ms: default_sweep(),
            process: Vec::new(),
            bus: BTreeMap::new(),
        }
    }
}

#[derive(Debug, Clone, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProcessSpec {
    pub name: String,
    pub kind: ProcessKind,
    #[serde(default)]
    pub binary: Option<PathBuf>,
    #[serde(default)]
    pub args: Vec<String>,
    #[serde(default)]
    pub cpus: Vec<usize>,
    #[serde(default)]
    pub nice: i32,
    #[serde(default = "yes")]
    pub restart: bool,
    /// Pass `--root <root>` before the arguments (default true).
    #[serde(default = "yes")]
    pub pass_root: bool,
}

fn yes() -> bool {
    true
}

impl ProcessSpec {
    /// A project process with its kind's defaults: restarted, `--root` passed, no CPU set.
    pub fn new(name: &str, kind: ProcessKind, args: Vec<String>) -> Self {
        Self {
            name: name.into(),
            kind,
            binary: None,
            args,
            cpus: vec![],
            nice: 0,
            restart: true,
            pass_root: true,
        }
    }

    /// Whether this process is a recorder (by kind, or a custom process running the `recorder` binary).
    pub fn is_recorder(&self) -> bool {
        self.kind == ProcessKind::Recorder
            || self
                .binary
                .as_deref()
                .and_then(Path::file_name)
                .is_some_and(|n| n == "recorder")
    }
}

/// Why a launch file was refused.
#[derive(Debug, thiserror::Error)]
pub enum PlanError {
    #[error("reading launch file {path}: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("launch file {path} is not valid: {source}")]
    Parse {
        path: PathBuf,
        source: Box<toml::de::Error>,
    },
    #[error("launch file {path} refused: {source}")]
    Refused {
        path: PathBuf,
        source: Box<PlanError>,
    },
    #[error("{0}")]
    Root(String),
    #[error("[bus.{name}]: unknown topic (known: {known})")]
    UnknownTopic { name: String, known: String },
    #[error(transparent)]
    Qos(#[from] kino_bus::BusError),
    #[error("process {0:?} is declared twice")]
    Duplicate(String),
    #[error("process {0:?}: kind \"custom\" needs `binary`")]
    CustomWithoutBinary(String),
    #[error("process {name:?}: binary {binary} does not exist (build it with `cargo build`)")]
    MissingBinary { name: String, binary: PathBuf },
    #[error("process {name:?}: cpu {cpu} does not exist (this machine has {ncpu})")]
    NoSuchCpu {
        name: String,
        cpu: usize,
        ncpu: usize,
    },
    #[error("only one control process may run per root")]
    TwoControls,
}

/// A validated launch plan: every binary resolved, QoS checked.
#[derive(Debug, Clone)]
pub struct Plan {
    pub file: LaunchFile,
    pub binaries: Vec<PathBuf>,
    pub qos: QosTable,
}

/// Directory of the running executable: the project's process binaries are built next to it.
pub fn bin_dir() -> PathBuf {
    std::env::current_exe()
        .ok()
        .and_then(|p| p.parent().map(Path::to_path_buf))
        .unwrap_or_else(|| PathBuf::from("."))
}

impl Plan {
    pub fn load(path: &Path) -> Result<Self, PlanError> {
        let text = std::fs::read_to_string(path).map_err(|source| PlanError::Read {
            path: path.into(),
            source,
        })?;
        let file: LaunchFile = toml::from_str(&text).map_err(|e| PlanError::Parse {
            path: path.into(),
            source: Box::new(e),
        })?;
        Self::validate(file).map_err(|e| PlanError::Refused {
            path: path.into(),
            source: Box::new(e),
        })
    }

    /// Validates against the binaries next to the running executable and this machine's CPU count.
    pub fn validate(file: LaunchFile) -> Result<Self, PlanError> {
        Self::validate_with(file, &bin_dir(), kino_rt::num_cpus())
    }

    /// Validates with project binaries looked up in `dir` on a machine of `ncpu` CPUs.
    pub fn validate_with(file: LaunchFile, dir: &Path, ncpu: usize) -> Result<Self, PlanError> {
        ipc_schemas::validate_root(&file.root).map_err(PlanError::Root)?;
        let mut qos = QosTable::default();
        for (name, q) in &file.bus {
            let topic = Topic::from_name(name).ok_or_else(|| PlanError::UnknownTopic {
                name: name.clone(),
                known: Topic::ALL.map(|t| t.name()).join(", "),
            })?;
            qos.set(topic, *q);
        }
        qos.validate(&file.root)?;
        let mut names = std::collections::HashSet::new();
        let mut binaries = Vec::new();
        for p in &file.process {
            if !names.insert(p.name.clone()) {
                return Err(PlanError::Duplicate(p.name.clone()));
            }
            let bin = match (p.kind, &p.binary) {
                (_, Some(b)) => b.clone(),
                (ProcessKind::Custom, None) => {
                    return Err(PlanError::CustomWithoutBinary(p.name.clone()))
                }
                (k, None) => dir.join(k.name()),
            };
            let resolved = if bin.components().count() == 1 && !bin.exists() {
                which(&bin).unwrap_or(bin)
            } else {
                bin
            };
            if !resolved.is_file() {
                return Err(PlanError::MissingBinary {
                    name: p.name.clone(),
                    binary: resolved,
                });
            }
            if let Some(&cpu) = p.cpus.iter().find(|&&c| c >= ncpu) {
                return Err(PlanError::NoSuchCpu {
                    name: p.name.clone(),
                    cpu,
                    ncpu,
                });
            }
            binaries.push(resolved);
        }
        if file
            .process
            .iter()
            .filter(|p| p.kind == ProcessKind::Control)
            .count()
            > 1
        {
            return Err(PlanError::TwoControls);
        }
        Ok(Self {
            file,
            binaries,
            qos,
        })
    }
}

fn which(name: &Path) -> Option<PathBuf> {
    std::env::var_os("PATH")?
        .to_str()?
        .split(':')
        .map(|d| Path::new(d).join(name))
        .find(|p| p.is_file())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A directory holding empty files named like the project binaries.
    fn fake_bins(tag: &str) -> PathBuf {
        let dir =
            std::env::temp_dir().join(format!("kino-launch-spec-{tag}-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        for k in ProcessKind::PROJECT {
            std::fs::write(dir.join(k.name()), b"").unwrap();
        }
        dir
    }

    fn parse(text: &str) -> LaunchFile {
        toml::from_str(text).unwrap()
    }

    #[test]
    fn a_launch_file_of_project_kinds_resolves_each_binary_next_to_the_executable() {
        let dir = fake_bins("ok");
        let f = parse(
            "root = \"r1\"\n[[process]]\nname = \"sim\"\nkind = \"sim\"\n\
             [[process]]\nname = \"ctl\"\nkind = \"control\"\ncpus = [0]\n\
             [[process]]\nname = \"pp\"\nkind = \"path_planner\"\n",
        );
        let plan = Plan::validate_with(f, &dir, 2).unwrap();
        assert_eq!(
            plan.binaries,
            vec![
                dir.join("sim"),
                dir.join("control"),
                dir.join("path_planner")
            ]
        );
        assert_eq!(plan.file.restart_backoff_ms, 200);
        assert_eq!(plan.file.process[2].kind, ProcessKind::PathPlanner);
    }

    #[test]
    fn unknown_kinds_and_fields_do_not_parse() {
        let bad_kind = "root = \"r\"\n[[process]]\nname = \"x\"\nkind = \"planner\"\n";
        assert!(toml::from_str::<LaunchFile>(bad_kind).is_err());
        let bad_field = "root = \"r\"\n[[process]]\nname = \"x\"\nkind = \"sim\"\ncpu = 1\n";
        assert!(toml::from_str::<LaunchFile>(bad_field).is_err());
    }

    #[test]
    fn validation_refuses_duplicates_two_controls_missing_cpus_binaries_and_topics() {
        let dir = fake_bins("bad");
        let check = |text: &str| Plan::validate_with(parse(text), &dir, 2).unwrap_err();
        let p =
            |name: &str, kind: &str| format!("[[process]]\nname = \"{name}\"\nkind = \"{kind}\"\n");
        let root = "root = \"r\"\n";
        assert!(matches!(
            check(&format!("{root}{}{}", p("a", "sim"), p("a", "retarget"))),
            PlanError::Duplicate(n) if n == "a"
        ));
        assert!(matches!(
            check(&format!("{root}{}{}", p("a", "control"), p("b", "control"))),
            PlanError::TwoControls
        ));
        assert!(matches!(
            check(&format!("{root}{}cpus = [5]\n", p("a", "sim"))),
            PlanError::NoSuchCpu {
                cpu: 5,
                ncpu: 2,
                ..
            }
        ));
        assert!(matches!(
            check(&format!("{root}{}", p("a", "custom"))),
            PlanError::CustomWithoutBinary(_)
        ));
        assert!(matches!(
            check(&format!(
                "{root}{}binary = \"/nonexistent/kino-x\"\n",
                p("a", "custom")
            )),
            PlanError::MissingBinary { .. }
        ));
        let qos = "safe_overflow = true\nhistory = 1\nbuffer = 1\nmax_publishers = 1\nmax_subscribers = 1\nmax_nodes = 1\n";
        assert!(matches!(
            check(&format!("{root}[bus.no_such_topic]\n{qos}")),
            PlanError::UnknownTopic { name, .. } if name == "no_such_topic"
        ));
        let unsafe_loop = qos.replace("safe_overflow = true", "safe_overflow = false");
        assert!(matches!(
            check(&format!("{root}[bus.robot_state]\n{unsafe_loop}")),
            PlanError::Qos(_)
        ));
        assert!(matches!(check("root = \"\"\n"), PlanError::Root(_)));
    }

    #[test]
    fn a_custom_process_with_a_binary_on_path_resolves_through_path() {
        let f =
            parse("root = \"r\"\n[[process]]\nname = \"s\"\nkind = \"custom\"\nbinary = \"sh\"\n");
        let plan = Plan::validate_with(f, Path::new("/nonexistent"), 1).unwrap();
        assert!(plan.binaries[0].is_absolute() && plan.binaries[0].ends_with("sh"));
    }
}
