//! The keyframe library: named robot (and object) poses with natural-language descriptions, in human-editable
//! TOML, one or more files.
//!
//! ```toml
//! [[keyframe]]
//! name = "crouch_to_pick_box"          # unique, snake_case; the VLM answers with it
//! description = "Crouch in front of the box with both hands on its sides, ready to lift it."
//! task = "box"                         # "box" | "bucket" | "any"
//! tags = ["pick"]                      # stage tags, see STAGE_TAGS
//! object_held = false
//! hands = []                           # "left" / "right": the hands holding the object
//!
//! [keyframe.pose]
//! root_pos = [0.63, 0.80, 0.52]        # world, m
//! root_quat = [1.0, 0.0, 0.0, 0.0]     # w, x, y, z
//! q = [ ... 29 values, SDK order, rad ... ]
//!
//! [keyframe.object]                    # source object frame B_i, when there is one
//! pos = [0.68, 0.49, 0.18]
//! quat = [1.0, 0.0, 0.0, 0.0]          # w, x, y, z
//! half_extents = [0.2355, 0.2295, 0.204]
//!
//! [keyframe.provenance]                # where the pose comes from
//! source = "clip"                      # "clip": clip + frame (0-based); "ik": constraints; "joint_space": constraints
//! clip = "g1_omomo_sub3_largebox_003_w_obj.npz"
//! frame = 61
//! ```
//!
//! [`Library::check`] validates a library: unique snake_case names, non-empty descriptions, known tags, unit
//! quaternions, joint limits, soles on or above the ground (FK), and object fields consistent with the flags
//! (a held object exists, has hands, and those palms touch it). Every issue names the file and line.

use std::collections::HashMap;
use std::ops::Range;
use std::path::{Path, PathBuf};

use kino_robot::{Frame, G1Frames, JOINTS, NUM_JOINTS};
use serde::{Deserialize, Serialize};
use toml::Spanned;

use crate::bodies::G1Kinematics;

/// Stage tags a keyframe may carry.
pub const STAGE_TAGS: [&str; 9] = [
    "stand",
    "locomotion",
    "approach",
    "reach",
    "pick",
    "lift",
    "carry",
    "place",
    "release",
];

/// Soles may sit this far below z = 0 (m) and still count as "on the ground" (clip retargeting leaves a few
/// millimetres of penetration).
pub const SOLE_GROUND_TOLERANCE_M: f64 = 0.01;
/// A holding palm must lie within the object's box grown by this margin (m).
pub const PALM_CONTACT_MARGIN_M: f64 = 0.12;
/// Tolerance on |‖quat‖ − 1| for library poses.
pub const QUAT_TOLERANCE: f64 = 1e-4;
/// Joint values may exceed the URDF limit by this much (rad) — rounding in the file.
pub const JOINT_LIMIT_TOLERANCE: f64 = 1e-6;

/// The task a keyframe belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Task {
    Box,
    Bucket,
    Any,
}

impl Task {
    pub fn as_str(self) -> &'static str {
        match self {
            Task::Box => "box",
            Task::Bucket => "bucket",
            Task::Any => "any",
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Hand {
    Left,
    Right,
}

/// Full robot pose, world frame.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Pose {
    pub root_pos: [f64; 3],
    /// w, x, y, z.
    pub root_quat: [f64; 4],
    /// SDK order, rad.
    pub q: [f64; NUM_JOINTS],
}

/// The source object frame B_i = (c_i, R_i, h_i) of the paper's retargeting.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObjectFrame {
    pub pos: [f64; 3],
    /// w, x, y, z.
    pub quat: [f64; 4],
    pub half_extents: [f64; 3],
}

/// Where a keyframe's pose comes from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "source", rename_all = "snake_case", deny_unknown_fields)]
pub enum Provenance {
    /// A frame (0-based) of a motion clip (file name of the clip).
    Clip { clip: String, frame: usize },
    /// Solved by the retargeter's IK from the stated constraints.
    Ik { constraints: Vec<String> },
    /// Written in joint space from the stated constraints and checked by FK.
    JointSpace { constraints: Vec<String> },
}

/// File and line of an entry.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct SourceLocation {
    pub file: String,
    pub line: usize,
}

/// One library keyframe.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Keyframe {
    pub name: String,
    pub description: String,
    pub task: Task,
    pub tags: Vec<String>,
    pub object_held: bool,
    pub hands: Vec<Hand>,
    pub pose: Pose,
    pub object: Option<ObjectFrame>,
    pub provenance: Provenance,
    pub location: SourceLocation,
    /// Lines of individual fields, for check messages.
    #[serde(skip)]
    lines: FieldLines,
}

#[derive(Debug, Clone, PartialEq, Default)]
struct FieldLines {
    name: usize,
    description: usize,
    tags: usize,
    hands: usize,
    root_pos: usize,
    root_quat: usize,
    q: usize,
    object: usize,
}

impl Keyframe {
    pub fn has_tag(&self, tag: &str) -> bool {
        self.tags.iter().any(|t| t == tag)
    }
}

/// One problem found in a library.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Issue {
    pub file: String,
    pub line: usize,
    /// The entry's name ("" when the file itself is broken).
    pub name: String,
    pub message: String,
}

impl std::fmt::Display for Issue {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.name.is_empty() {
            write!(f, "{}:{}: {}", self.file, self.line, self.message)
        } else {
            write!(
                f,
                "{}:{}: keyframe {:?}: {}",
                self.file, self.line, self.name, self.message
            )
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum LibraryError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{file}:{line}: {message}")]
    Parse {
        file: String,
        line: usize,
        message: String,
    },
    #[error("{path}: no .toml files")]
    Empty { path: PathBuf },
    #[error("{} problem(s):\n{}", issues.len(), issues.iter().map(|i| format!("  {i}")).collect::<Vec<_>>().join("\n"))]
    Invalid { issues: Vec<Issue> },
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFile {
    #[serde(default)]
    keyframe: Vec<Spanned<RawEntry>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawEntry {
    name: Spanned<String>,
    description: Spanned<String>,
    task: Task,
    tags: Spanned<Vec<String>>,
    object_held: bool,
    hands: Option<Spanned<Vec<Hand>>>,
    pose: RawPose,
    object: Option<Spanned<ObjectFrame>>,
    provenance: Provenance,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawPose {
    root_pos: Spanned<[f64; 3]>,
    root_quat: Spanned<[f64; 4]>,
    q: Spanned<Vec<f64>>,
}

fn line_of(text: &str, offset: usize) -> usize {
    text.as_bytes()[..offset.min(text.len())]
        .iter()
        .filter(|&&b| b == b'\n')
        .count()
        + 1
}

/// The embedded G1 library files (file name, text).
/// In file-name order, the order `Library::load` gives a directory, so library indices agree.
pub const G1_FILES: [(&str, &str); 3] = [
    ("g1/box.toml", include_str!("../g1/box.toml")),
    ("g1/bucket.toml", include_str!("../g1/bucket.toml")),
    ("g1/locomotion.toml", include_str!("../g1/locomotion.toml")),
];

/// A loaded library.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Library {
    pub entries: Vec<Keyframe>,
}

impl Library {
    /// Load a library file or a directory of `*.toml` files (sorted by name) and [`check`](Library::check) it.
    pub fn load(path: impl AsRef<Path>) -> Result<Library, LibraryError> {
        let lib = Library::load_unchecked(path)?;
        let issues = lib.check();
        if issues.is_empty() {
            Ok(lib)
        } else {
            Err(LibraryError::Invalid { issues })
        }
    }

    /// Load without checking (parse errors only): for tools that report every issue.
    pub fn load_unchecked(path: impl AsRef<Path>) -> Result<Library, LibraryError> {
        let path = path.as_ref();
        let io = |source| LibraryError::Io {
            path: path.into(),
            source,
        };
        let files: Vec<PathBuf> = if path.is_dir() {
            let mut v: Vec<PathBuf> = std::fs::read_dir(path)
                .map_err(io)?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| p.extension().is_some_and(|e| e == "toml"))
                .collect();
            v.sort();
            if v.is_empty() {
                return Err(LibraryError::Empty { path: path.into() });
            }
            v
        } else {
            vec![path.to_path_buf()]
        };
        let mut texts = Vec::new();
        for f in files {
            let text = std::fs::read_to_string(&f).map_err(|source| LibraryError::Io {
                path: f.clone(),
                source,
            })?;
            texts.push((f.display().to_string(), text));
        }
        Library::parse_files(texts.iter().map(|(f, t)| (f.as_str(), t.as_str())))
    }

    /// Parse `(file label, TOML text)` pairs into one library, unchecked.
    pub fn parse_files<'a>(
        files: impl IntoIterator<Item = (&'a str, &'a str)>,
    ) -> Result<Library, LibraryError> {
        let mut entries = Vec::new();
        for (file, text) in files {
            entries.extend(parse_one(file, text)?);
        }
        Ok(Library { entries })
    }

    /// The shipped G1 library (compiled in), checked by the test suite.
    pub fn embedded_g1() -> Library {
        Library::parse_files(G1_FILES).expect("the embedded G1 library parses (tested)")
    }

    pub fn get(&self, name: &str) -> Option<&Keyframe> {
        self.entries.iter().find(|e| e.name == name)
    }

    /// Position of a keyframe in the library (the goal message's library index).
    pub fn index_of(&self, name: &str) -> Option<usize> {
        self.entries.iter().position(|e| e.name == name)
    }

    pub fn names(&self) -> impl Iterator<Item = &str> {
        self.entries.iter().map(|e| e.name.as_str())
    }

    /// Entries of one task plus the task-independent ones.
    pub fn for_task(&self, task: Task) -> impl Iterator<Item = &Keyframe> {
        self.entries
            .iter()
            .filter(move |e| e.task == task || e.task == Task::Any)
    }

    /// Every problem of the library (empty when it is valid).
    pub fn check(&self) -> Vec<Issue> {
        let mut issues = Vec::new();
        let mut seen: HashMap<&str, &SourceLocation> = HashMap::new();
        let mut fk = G1Kinematics::new();
        let frames = G1Frames::new(fk.model()).ok();
        for e in &self.entries {
            let mut issue = |line: usize, message: String| {
                issues.push(Issue {
                    file: e.location.file.clone(),
                    line,
                    name: e.name.clone(),
                    message,
                })
            };
            let l = &e.lines;
            if !is_snake_case(&e.name) {
                issue(l.name, "name must be snake_case ([a-z][a-z0-9_]*)".into());
            }
            if let Some(first) = seen.get(e.name.as_str()) {
                issue(
                    l.name,
                    format!(
                        "duplicate name (first defined at {}:{})",
                        first.file, first.line
                    ),
                );
            } else {
                seen.insert(&e.name, &e.location);
            }
            if e.description.trim().is_empty() {
                issue(l.description, "description is empty".into());
            }
            if e.tags.is_empty() {
                issue(l.tags, "no stage tags".into());
            }
            for t in &e.tags {
                if !STAGE_TAGS.contains(&t.as_str()) {
                    issue(
                        l.tags,
                        format!("unknown tag {t:?} (known: {})", STAGE_TAGS.join(", ")),
                    );
                }
            }
            let p = &e.pose;
            if p.root_pos
                .iter()
                .chain(&p.root_quat)
                .chain(&p.q)
                .any(|v| !v.is_finite())
            {
                issue(l.root_pos, "pose has a non-finite value".into());
                continue;
            }
            let n = norm4(p.root_quat);
            if (n - 1.0).abs() > QUAT_TOLERANCE {
                issue(l.root_quat, format!("root_quat norm {n:.6} is not 1"));
            }
            for (j, (&v, jt)) in p.q.iter().zip(JOINTS.iter()).enumerate() {
                if v < jt.lower - JOINT_LIMIT_TOLERANCE || v > jt.upper + JOINT_LIMIT_TOLERANCE {
                    issue(
                        l.q,
                        format!(
                            "q[{j}] {} = {v} outside [{}, {}]",
                            jt.name, jt.lower, jt.upper
                        ),
                    );
                }
            }
            if let Some(fr) = frames {
                let quat = p.root_quat.map(|v| v / n.max(1e-12));
                for (side, f) in [("left", fr.left_foot), ("right", fr.right_foot)] {
                    let z = fk.frame_position(f, p.root_pos, quat, &p.q)[2];
                    if z < -SOLE_GROUND_TOLERANCE_M {
                        issue(
                            l.root_pos,
                            format!("{side} sole is {:.3} m below the ground", -z),
                        );
                    }
                }
            } else {
                issue(
                    l.root_pos,
                    "the robot model has no sole/palm sites; cannot check the pose".into(),
                );
            }
            // Object fields against the flags.
            if e.object_held && e.hands.is_empty() {
                issue(l.hands, "object_held = true but no hands listed".into());
            }
            if !e.object_held && !e.hands.is_empty() {
                issue(l.hands, "hands listed but object_held = false".into());
            }
            if e.object_held && e.task == Task::Any {
                issue(
                    l.hands,
                    "task \"any\" keyframes cannot hold an object".into(),
                );
            }
            let mut dup_hands = e.hands.clone();
            dup_hands.dedup();
            if dup_hands.len() != e.hands.len() {
                issue(l.hands, "a hand is listed twice".into());
            }
            match &e.object {
                None if e.object_held => issue(
                    l.hands,
                    "object_held = true but no [keyframe.object] frame".into(),
                ),
                None => {}
                Some(o) => {
                    if o.pos
                        .iter()
                        .chain(&o.quat)
                        .chain(&o.half_extents)
                        .any(|v| !v.is_finite())
                    {
                        issue(l.object, "object has a non-finite value".into());
                        continue;
                    }
                    let on = norm4(o.quat);
                    if (on - 1.0).abs() > QUAT_TOLERANCE {
                        issue(l.object, format!("object quat norm {on:.6} is not 1"));
                    }
                    if o.half_extents.iter().any(|&h| h <= 0.0) {
                        issue(
                            l.object,
                            format!("object half_extents {:?} must be > 0", o.half_extents),
                        );
                    }
                    if e.task == Task::Any {
                        issue(
                            l.object,
                            "task \"any\" keyframes have no object frame".into(),
                        );
                    }
                    if let (Some(fr), true) = (frames, e.object_held) {
                        let quat = p.root_quat.map(|v| v / n.max(1e-12));
                        for h in &e.hands {
                            let f: Frame = match h {
                                Hand::Left => fr.left_palm,
                                Hand::Right => fr.right_palm,
                            };
                            let palm = fk.frame_position(f, p.root_pos, quat, &p.q);
                            let d = box_distance(o, palm);
                            if d > PALM_CONTACT_MARGIN_M {
                                issue(l.hands, format!("{h:?} palm is {d:.3} m from the held object (max {PALM_CONTACT_MARGIN_M})"));
                            }
                        }
                    }
                }
            }
        }
        issues
    }
}

fn norm4(q: [f64; 4]) -> f64 {
    q.iter().map(|v| v * v).sum::<f64>().sqrt()
}

fn is_snake_case(s: &str) -> bool {
    let mut c = s.chars();
    matches!(c.next(), Some('a'..='z'))
        && c.all(|c| matches!(c, 'a'..='z' | '0'..='9' | '_'))
        && !s.ends_with('_')
        && !s.contains("__")
}

/// Distance from a world point to an oriented box (0 inside).
pub fn box_distance(o: &ObjectFrame, p: [f64; 3]) -> f64 {
    let d = [p[0] - o.pos[0], p[1] - o.pos[1], p[2] - o.pos[2]];
    let n = norm4(o.quat).max(1e-12);
    let [w, x, y, z] = o.quat.map(|v| v / n);
    // R^T d via the conjugate quaternion.
    let local = ipc_schemas::geom::quat_rotate_inv(&[w, x, y, z], &d);
    let mut s = 0.0;
    for (l, h) in local.iter().zip(&o.half_extents) {
        let e = (l.abs() - h).max(0.0);
        s += e * e;
    }
    s.sqrt()
}

fn parse_one(file: &str, text: &str) -> Result<Vec<Keyframe>, LibraryError> {
    let raw: RawFile = toml::from_str(text).map_err(|e| LibraryError::Parse {
        file: file.into(),
        line: e.span().map(|s| line_of(text, s.start)).unwrap_or(1),
        message: e.message().to_string(),
    })?;
    let line = |s: Range<usize>| line_of(text, s.start);
    let mut out = Vec::new();
    for entry in raw.keyframe {
        // The span of an array-of-tables element starts at its first key; report the `name` line for the entry.
        let r = entry.into_inner();
        let q_line = line(r.pose.q.span());
        let qv = r.pose.q.into_inner();
        let q: [f64; NUM_JOINTS] = qv.as_slice().try_into().map_err(|_| LibraryError::Parse {
            file: file.into(),
            line: q_line,
            message: format!(
                "keyframe {:?}: q has {} values, expected {NUM_JOINTS}",
                r.name.get_ref(),
                qv.len()
            ),
        })?;
        let lines_name = line(r.name.span());
        let lines = FieldLines {
            name: line(r.name.span()),
            description: line(r.description.span()),
            tags: line(r.tags.span()),
            hands: r
                .hands
                .as_ref()
                .map(|h| line(h.span()))
                .unwrap_or(lines_name),
            root_pos: line(r.pose.root_pos.span()),
            root_quat: line(r.pose.root_quat.span()),
            q: q_line,
            object: r.object.as_ref().map(|o| line(o.span())).unwrap_or(0),
        };
        out.push(Keyframe {
            location: SourceLocation {
                file: file.into(),
                line: lines.name,
            },
            name: r.name.into_inner(),
            description: r.description.into_inner(),
            task: r.task,
            tags: r.tags.into_inner(),
            object_held: r.object_held,
            hands: r.hands.map(Spanned::into_inner).unwrap_or_default(),
            pose: Pose {
                root_pos: *r.pose.root_pos.get_ref(),
                root_quat: *r.pose.root_quat.get_ref(),
                q,
            },
            object: r.object.map(Spanned::into_inner),
            provenance: r.provenance,
            lines,
        });
    }
    Ok(out)
}

/// Write one keyframe as a TOML `[[keyframe]]` block (the format above, fixed 6 decimals), for tools that
/// author library files.
pub fn to_toml_block(k: &Keyframe) -> String {
    use std::fmt::Write;
    let f = |v: &[f64]| {
        v.iter()
            .map(|x| format!("{x:.6}"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let strs = |v: &[String]| {
        v.iter()
            .map(|s| format!("{s:?}"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let mut s = String::new();
    let _ = writeln!(s, "[[keyframe]]");
    let _ = writeln!(s, "name = {:?}", k.name);
    let _ = writeln!(s, "description = {:?}", k.description);
    let _ = writeln!(s, "task = {:?}", k.task.as_str());
    let _ = writeln!(s, "tags = [{}]", strs(&k.tags));
    let _ = writeln!(s, "object_held = {}", k.object_held);
    let hands: Vec<String> = k
        .hands
        .iter()
        .map(|h| format!("{h:?}").to_lowercase())
        .collect();
    let _ = writeln!(s, "hands = [{}]", strs(&hands));
    let _ = writeln!(s, "\n[keyframe.pose]");
    let _ = writeln!(s, "root_pos = [{}]", f(&k.pose.root_pos));
    let _ = writeln!(s, "root_quat = [{}]", f(&k.pose.root_quat));
    let _ = writeln!(s, "q = [{}]", f(&k.pose.q));
    if let Some(o) = &k.object {
        let _ = writeln!(s, "\n[keyframe.object]");
        let _ = writeln!(s, "pos = [{}]", f(&o.pos));
        let _ = writeln!(s, "quat = [{}]", f(&o.quat));
        let _ = writeln!(s, "half_extents = [{}]", f(&o.half_extents));
    }
    let _ = writeln!(s, "\n[keyframe.provenance]");
    match &k.provenance {
        Provenance::Clip { clip, frame } => {
            let _ = writeln!(s, "source = \"clip\"\nclip = {clip:?}\nframe = {frame}");
        }
        Provenance::Ik { constraints } => {
            let _ = writeln!(
                s,
                "source = \"ik\"\nconstraints = [\n{}]",
                constraints
                    .iter()
                    .map(|c| format!("  {c:?},\n"))
                    .collect::<String>()
            );
        }
        Provenance::JointSpace { constraints } => {
            let _ = writeln!(
                s,
                "source = \"joint_space\"\nconstraints = [\n{}]",
                constraints
                    .iter()
                    .map(|c| format!("  {c:?},\n"))
                    .collect::<String>()
            );
        }
    }
    s
}

/// Build a keyframe in memory (for authoring tools; the location is the file it will be written to).
#[allow(clippy::too_many_arguments)]
pub fn new_keyframe(
    name: &str,
    description: &str,
    task: Task,
    tags: &[&str],
    hands: &[Hand],
    pose: Pose,
    object: Option<ObjectFrame>,
    provenance: Provenance,
    file: &str,
) -> Keyframe {
    Keyframe {
        name: name.into(),
        description: description.into(),
        task,
        tags: tags.iter().map(|s| s.to_string()).collect(),
        object_held: !hands.is_empty(),
        hands: hands.to_vec(),
        pose,
        object,
        provenance,
        location: SourceLocation {
            file: file.into(),
            line: 0,
        },
        lines: FieldLines::default(),
    }
}
