//! Motion clips: loading and validation of the three G1 29-DoF layouts.
//!
//! | format | detection | layout |
//! |---|---|---|
//! | [`ClipFormat::Npz`] | `.npz` | BeyondMimic `joint_pos`[T,29] (root from `body_pos_w`/`body_quat_w` of `pelvis`) or holosoma `joint_pos`[T,36] = root xyz + quat wxyz + 29 joints; `fps`; optional `joint_names` (mapped by name), `object_pos_w`[T,3], `object_quat_w`[T,4] (wxyz) |
//! | [`ClipFormat::Csv`] | `.csv` whose first line starts with `time_s` | header row `time_s, root_x, root_y, root_z, root_qw, root_qx, root_qy, root_qz, <29 joints>[, obj_x, obj_y, obj_z, obj_qw, obj_qx, obj_qy, obj_qz]`; joints mapped by header name; rate from `time_s` |
//! | [`ClipFormat::Lafan`] | any other `.csv` | LAFAN1-retargeted G1: no header, `x, y, z, qx, qy, qz, qw, <29 joints in SDK order>`, 30 fps unless given |
//!
//! (Layouts from `shared/motions/README.md`.) Every value is checked on load: wrong column counts, unparsable or
//! non-finite numbers, non-unit quaternions, joints far outside the G1 limits, non-uniform timestamps and a frame
//! rate ≤ 0 are refused with the file, the line (CSV, 1-based) or frame (NPZ, 0-based) and the column.
//! Quaternions are stored normalised, **w, x, y, z**.

use std::fmt;
use std::fs::File;
use std::io::{BufReader, Read, Seek};
use std::path::{Path, PathBuf};

use kino_robot::{joint_index, JOINTS, NUM_JOINTS};

/// Default frame rate of LAFAN1-style G1 CSVs (they carry none).
pub const LAFAN_DEFAULT_FPS: f64 = 30.0;

/// Which layout a file is in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ClipFormat {
    Npz,
    Csv,
    Lafan,
}

/// The object's trajectory, when the clip has one.
#[derive(Debug, Clone, PartialEq)]
pub struct ObjectTrack {
    pub pos: Vec<[f64; 3]>,
    /// w, x, y, z, unit.
    pub quat: Vec<[f64; 4]>,
}

/// One motion clip: root pose and joint angles per frame (SDK order), optionally an object.
#[derive(Debug, Clone, PartialEq)]
pub struct Clip {
    pub path: PathBuf,
    pub format: ClipFormat,
    pub fps: f64,
    pub root_pos: Vec<[f64; 3]>,
    /// w, x, y, z, unit.
    pub root_quat: Vec<[f64; 4]>,
    pub q: Vec<[f64; NUM_JOINTS]>,
    pub object: Option<ObjectTrack>,
}

impl Clip {
    pub fn frames(&self) -> usize {
        self.q.len()
    }
    pub fn duration_s(&self) -> f64 {
        self.frames().saturating_sub(1) as f64 / self.fps
    }
}

/// Where in a file a bad value sits.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Position {
    /// 1-based line of a text file.
    Line(usize),
    /// 0-based frame of an array file.
    Frame(usize),
    /// The file as a whole (e.g. a missing array).
    File,
}

impl fmt::Display for Position {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Position::Line(l) => write!(f, "line {l}"),
            Position::Frame(i) => write!(f, "frame {i}"),
            Position::File => write!(f, "file"),
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum ClipError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// A bad value: `column` names the CSV column or `array[index]`.
    #[error("{path}: {at}, column {column}: {problem}")]
    Invalid {
        path: PathBuf,
        at: Position,
        column: String,
        problem: String,
    },
}

/// Loader settings; defaults documented per field.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoadOptions {
    /// Frame rate to use instead of the file's (required meaning for LAFAN CSVs; overrides NPZ `fps` and CSV
    /// `time_s`). Default `None`.
    pub fps: Option<f64>,
    /// How far (rad) a joint may lie outside its URDF limit before the clip is refused. Retargeted clips touch
    /// limits and overshoot by rounding; a tenth of a radian is "far". Default 0.1.
    pub joint_limit_margin: f64,
    /// Allowed |‖quat‖ − 1| (6-decimal CSVs give ≈ 1e-6). Default 1e-3.
    pub quat_norm_tolerance: f64,
}

impl Default for LoadOptions {
    fn default() -> Self {
        LoadOptions {
            fps: None,
            joint_limit_margin: 0.1,
            quat_norm_tolerance: 1e-3,
        }
    }
}

/// Detect the layout of `path` (extension, then the first line of a CSV).
pub fn detect_format(path: &Path) -> Result<ClipFormat, ClipError> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase();
    if ext == "npz" {
        return Ok(ClipFormat::Npz);
    }
    let mut head = [0u8; 64];
    let mut f = File::open(path).map_err(|source| ClipError::Io {
        path: path.into(),
        source,
    })?;
    let n = f.read(&mut head).map_err(|source| ClipError::Io {
        path: path.into(),
        source,
    })?;
    let first = String::from_utf8_lossy(&head[..n]);
    if first.trim_start().starts_with("time_s") {
        Ok(ClipFormat::Csv)
    } else {
        Ok(ClipFormat::Lafan)
    }
}

/// Load and validate a clip in any supported layout.
pub fn load(path: impl AsRef<Path>, opts: &LoadOptions) -> Result<Clip, ClipError> {
    let path = path.as_ref();
    match detect_format(path)? {
        ClipFormat::Npz => load_npz(path, opts),
        ClipFormat::Csv => {
            let text = std::fs::read_to_string(path).map_err(|source| ClipError::Io {
                path: path.into(),
                source,
            })?;
            parse_csv(path, &text, opts)
        }
        ClipFormat::Lafan => {
            let text = std::fs::read_to_string(path).map_err(|source| ClipError::Io {
                path: path.into(),
                source,
            })?;
            parse_lafan(path, &text, opts)
        }
    }
}

fn invalid(
    path: &Path,
    at: Position,
    column: impl Into<String>,
    problem: impl Into<String>,
) -> ClipError {
    ClipError::Invalid {
        path: path.into(),
        at,
        column: column.into(),
        problem: problem.into(),
    }
}

/// Checks shared by every layout, applied to one frame as it is read.
struct FrameChecker<'a> {
    path: &'a Path,
    opts: &'a LoadOptions,
}

impl FrameChecker<'_> {
    fn finite(&self, at: Position, column: &str, v: f64) -> Result<f64, ClipError> {
        if v.is_finite() {
            Ok(v)
        } else {
            Err(invalid(
                self.path,
                at,
                column,
                format!("value {v} is not finite"),
            ))
        }
    }

    fn unit_quat(&self, at: Position, column: &str, q: [f64; 4]) -> Result<[f64; 4], ClipError> {
        let n = q.iter().map(|x| x * x).sum::<f64>().sqrt();
        if (n - 1.0).abs() > self.opts.quat_norm_tolerance {
            return Err(invalid(
                self.path,
                at,
                column,
                format!(
                    "quaternion norm {n:.6} is not 1 (tolerance {})",
                    self.opts.quat_norm_tolerance
                ),
            ));
        }
        Ok(q.map(|x| x / n))
    }

    fn joint(&self, at: Position, column: &str, j: usize, v: f64) -> Result<f64, ClipError> {
        let jt = &JOINTS[j];
        let m = self.opts.joint_limit_margin;
        if v < jt.lower - m || v > jt.upper + m {
            return Err(invalid(
                self.path,
                at,
                column,
                format!(
                    "{} = {v:.4} rad is outside its limits [{}, {}] by more than {m} rad",
                    jt.name, jt.lower, jt.upper
                ),
            ));
        }
        Ok(v)
    }
}

fn check_fps(path: &Path, at: Position, column: &str, fps: f64) -> Result<f64, ClipError> {
    if fps.is_finite() && fps > 0.0 {
        Ok(fps)
    } else {
        Err(invalid(
            path,
            at,
            column,
            format!("frame rate {fps} must be finite and > 0"),
        ))
    }
}

fn parse_fields<'a>(
    path: &Path,
    line_no: usize,
    line: &'a str,
    names: &[String],
) -> Result<Vec<f64>, ClipError> {
    let fields: Vec<&'a str> = line.split(',').map(str::trim).collect();
    if fields.len() != names.len() {
        return Err(invalid(
            path,
            Position::Line(line_no),
            format!("{}", fields.len().min(names.len()) + 1),
            format!("expected {} columns, found {}", names.len(), fields.len()),
        ));
    }
    fields
        .iter()
        .zip(names)
        .map(|(f, name)| {
            f.parse::<f64>().map_err(|_| {
                invalid(
                    path,
                    Position::Line(line_no),
                    name.as_str(),
                    format!("cannot parse {f:?} as a number"),
                )
            })
        })
        .collect()
}

/// Parse the header CSV of `shared/motions/README.md`.
pub fn parse_csv(path: &Path, text: &str, opts: &LoadOptions) -> Result<Clip, ClipError> {
    let chk = FrameChecker { path, opts };
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty());
    let (_, header) = lines
        .next()
        .ok_or_else(|| invalid(path, Position::Line(1), "time_s", "empty file"))?;
    let names: Vec<String> = header.split(',').map(|s| s.trim().to_string()).collect();
    let col = |n: &str| names.iter().position(|h| h == n);
    let need = |n: &str| {
        col(n).ok_or_else(|| invalid(path, Position::Line(1), n, "missing column in header"))
    };
    let t_col = need("time_s")?;
    let root_cols = ["root_x", "root_y", "root_z"].map(&need);
    let root_q_cols = ["root_qw", "root_qx", "root_qy", "root_qz"].map(&need);
    let [rx, ry, rz] = root_cols;
    let root_cols = [rx?, ry?, rz?];
    let [qw, qx, qy, qz] = root_q_cols;
    let root_q_cols = [qw?, qx?, qy?, qz?];
    let mut joint_cols = [0usize; NUM_JOINTS];
    for (j, jt) in JOINTS.iter().enumerate() {
        joint_cols[j] = need(jt.name)?;
    }
    let obj_names = [
        "obj_x", "obj_y", "obj_z", "obj_qw", "obj_qx", "obj_qy", "obj_qz",
    ];
    let obj_cols: Vec<Option<usize>> = obj_names.iter().map(|n| col(n)).collect();
    let has_obj = obj_cols.iter().all(Option::is_some);
    if !has_obj {
        if let Some(k) = obj_cols.iter().position(Option::is_some) {
            return Err(invalid(
                path,
                Position::Line(1),
                obj_names[k],
                "object columns must come as the full set obj_x..obj_qz",
            ));
        }
    }
    // Every header column must be understood: a stray column means the layout is not what we think.
    for (k, n) in names.iter().enumerate() {
        let known = k == t_col
            || root_cols.contains(&k)
            || root_q_cols.contains(&k)
            || joint_cols.contains(&k)
            || obj_cols.contains(&Some(k));
        if !known {
            return Err(invalid(
                path,
                Position::Line(1),
                n.as_str(),
                "unknown column",
            ));
        }
    }

    let mut clip = empty_clip(path, ClipFormat::Csv, has_obj);
    let mut times = Vec::new();
    for (i, line) in lines {
        let ln = i + 1;
        let at = Position::Line(ln);
        let v = parse_fields(path, ln, line, &names)?;
        for (x, n) in v.iter().zip(&names) {
            chk.finite(at, n, *x)?;
        }
        times.push((ln, v[t_col]));
        clip.root_pos.push(root_cols.map(|c| v[c]));
        clip.root_quat
            .push(chk.unit_quat(at, "root_qw", root_q_cols.map(|c| v[c]))?);
        let mut q = [0.0; NUM_JOINTS];
        for j in 0..NUM_JOINTS {
            q[j] = chk.joint(at, JOINTS[j].name, j, v[joint_cols[j]])?;
        }
        clip.q.push(q);
        if let Some(o) = clip.object.as_mut() {
            let c: Vec<usize> = obj_cols.iter().map(|c| c.unwrap_or_default()).collect();
            o.pos.push([v[c[0]], v[c[1]], v[c[2]]]);
            o.quat
                .push(chk.unit_quat(at, "obj_qw", [v[c[3]], v[c[4]], v[c[5]], v[c[6]]])?);
        }
    }
    if clip.q.len() < 3 {
        return Err(invalid(
            path,
            Position::File,
            "time_s",
            format!("{} frames; need at least 3", clip.q.len()),
        ));
    }
    clip.fps = match opts.fps {
        Some(f) => check_fps(path, Position::File, "--fps", f)?,
        None => fps_from_times(path, &times)?,
    };
    Ok(clip)
}

/// Frame rate from a `time_s` column: strictly increasing and uniform to 1 % of the step.
fn fps_from_times(path: &Path, times: &[(usize, f64)]) -> Result<f64, ClipError> {
    let (l0, t0) = times[0];
    let (_, tn) = times[times.len() - 1];
    let dt = (tn - t0) / (times.len() - 1) as f64;
    if dt.is_nan() || dt <= 0.0 {
        return Err(invalid(
            path,
            Position::Line(l0),
            "time_s",
            format!("time does not increase (step {dt})"),
        ));
    }
    for w in times.windows(2) {
        let step = w[1].1 - w[0].1;
        if (step - dt).abs() > 0.01 * dt {
            return Err(invalid(
                path,
                Position::Line(w[1].0),
                "time_s",
                format!("time step {step:.6} s differs from the clip's mean step {dt:.6} s"),
            ));
        }
    }
    check_fps(path, Position::Line(l0), "time_s", 1.0 / dt)
}

/// Parse a LAFAN1-style G1 CSV: no header, x y z qx qy qz qw + 29 joints (SDK order).
pub fn parse_lafan(path: &Path, text: &str, opts: &LoadOptions) -> Result<Clip, ClipError> {
    let chk = FrameChecker { path, opts };
    let mut names: Vec<String> = ["x", "y", "z", "qx", "qy", "qz", "qw"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    names.extend(JOINTS.iter().map(|j| j.name.to_string()));
    let mut clip = empty_clip(path, ClipFormat::Lafan, false);
    clip.fps = check_fps(
        path,
        Position::File,
        "--fps",
        opts.fps.unwrap_or(LAFAN_DEFAULT_FPS),
    )?;
    for (i, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let ln = i + 1;
        let at = Position::Line(ln);
        let v = parse_fields(path, ln, line, &names)?;
        for (x, n) in v.iter().zip(&names) {
            chk.finite(at, n, *x)?;
        }
        clip.root_pos.push([v[0], v[1], v[2]]);
        // LAFAN stores x, y, z, w; we keep w first.
        clip.root_quat
            .push(chk.unit_quat(at, "qx", [v[6], v[3], v[4], v[5]])?);
        let mut q = [0.0; NUM_JOINTS];
        for j in 0..NUM_JOINTS {
            q[j] = chk.joint(at, JOINTS[j].name, j, v[7 + j])?;
        }
        clip.q.push(q);
    }
    if clip.q.len() < 3 {
        return Err(invalid(
            path,
            Position::File,
            "x",
            format!("{} frames; need at least 3", clip.q.len()),
        ));
    }
    Ok(clip)
}

fn empty_clip(path: &Path, format: ClipFormat, object: bool) -> Clip {
    Clip {
        path: path.into(),
        format,
        fps: 0.0,
        root_pos: Vec::new(),
        root_quat: Vec::new(),
        q: Vec::new(),
        object: object.then(|| ObjectTrack {
            pos: Vec::new(),
            quat: Vec::new(),
        }),
    }
}

/// One array read from an NPZ member.
struct Array<T> {
    shape: Vec<usize>,
    data: Vec<T>,
}

fn read_member<T: npyz::Deserialize, R: Read + Seek>(
    path: &Path,
    zip: &mut zip::ZipArchive<R>,
    name: &str,
) -> Result<Option<Array<T>>, ClipError> {
    let file_name = npyz::npz::file_name_from_array_name(name);
    let member = match zip.by_name(&file_name) {
        Ok(m) => m,
        Err(zip::result::ZipError::FileNotFound) => return Ok(None),
        Err(e) => {
            return Err(invalid(
                path,
                Position::File,
                name,
                format!("cannot read member: {e}"),
            ))
        }
    };
    // The member's size bounds what its header may claim (below).
    let member_len = member.size();
    let npy = npyz::NpyFile::new(member).map_err(|e| {
        invalid(
            path,
            Position::File,
            name,
            format!("not an .npy array: {e}"),
        )
    })?;
    if npy.order() != npyz::Order::C {
        return Err(invalid(
            path,
            Position::File,
            name,
            "Fortran-order arrays are not supported",
        ));
    }
    let shape: Vec<usize> = npy.shape().iter().map(|&s| s as usize).collect();
    let dtype = npy.dtype().descr();
    // A corrupt header may claim more elements than 64 bits count (npyz's product wraps) or than the member
    // holds: refuse before reading, so the data always holds exactly the elements the shape says.
    let count = shape.iter().try_fold(1usize, |a, &s| a.checked_mul(s));
    let bytes = match (count, npy.dtype().num_bytes()) {
        (Some(c), Some(size)) => c.checked_mul(size),
        (Some(_), None) => Some(0), // variable-size items: checked against the count after reading
        (None, _) => None,
    };
    if bytes.is_none_or(|b| b as u64 > member_len) {
        return Err(invalid(
            path,
            Position::File,
            name,
            format!(
                "shape {shape:?} of {dtype} claims more data than the member's {member_len} bytes"
            ),
        ));
    }
    let data = npy.into_vec::<T>().map_err(|e| {
        invalid(
            path,
            Position::File,
            name,
            format!("unexpected dtype {dtype}: {e}"),
        )
    })?;
    if Some(data.len()) != count {
        return Err(invalid(
            path,
            Position::File,
            name,
            format!(
                "shape {shape:?} needs {count:?} elements, the member holds {}",
                data.len()
            ),
        ));
    }
    Ok(Some(Array { shape, data }))
}

fn require<T>(path: &Path, name: &str, a: Option<Array<T>>) -> Result<Array<T>, ClipError> {
    a.ok_or_else(|| invalid(path, Position::File, name, "array missing from the archive"))
}

fn check_shape(
    path: &Path,
    name: &str,
    shape: &[usize],
    frames: usize,
    width: &[usize],
) -> Result<(), ClipError> {
    let ok = shape.len() == 1 + width.len() && shape[0] == frames && shape[1..] == *width;
    if ok {
        Ok(())
    } else {
        Err(invalid(
            path,
            Position::File,
            name,
            format!("shape {shape:?}, expected [{frames}, {width:?}]"),
        ))
    }
}

/// Load a BeyondMimic / holosoma NPZ.
pub fn load_npz(path: &Path, opts: &LoadOptions) -> Result<Clip, ClipError> {
    let file = File::open(path).map_err(|source| ClipError::Io {
        path: path.into(),
        source,
    })?;
    let mut zip = zip::ZipArchive::new(BufReader::new(file)).map_err(|e| {
        invalid(
            path,
            Position::File,
            "archive",
            format!("not a zip/npz archive: {e}"),
        )
    })?;
    parse_npz(path, &mut zip, opts)
}

fn read_f64<R: Read + Seek>(
    path: &Path,
    zip: &mut zip::ZipArchive<R>,
    name: &str,
) -> Result<Option<Array<f64>>, ClipError> {
    read_member::<f64, R>(path, zip, name)
}

fn parse_npz<R: Read + Seek>(
    path: &Path,
    zip: &mut zip::ZipArchive<R>,
    opts: &LoadOptions,
) -> Result<Clip, ClipError> {
    let chk = FrameChecker { path, opts };
    // fps is int64 in BeyondMimic files; accept float too.
    let fps_file = match read_member::<i64, R>(path, zip, "fps") {
        Ok(Some(a)) => a.data.first().map(|&v| v as f64),
        Ok(None) => None,
        Err(_) => read_f64(path, zip, "fps")?.and_then(|a| a.data.first().copied()),
    };
    let fps = match (opts.fps, fps_file) {
        (Some(f), _) => check_fps(path, Position::File, "--fps", f)?,
        (None, Some(f)) => check_fps(path, Position::File, "fps", f)?,
        (None, None) => {
            return Err(invalid(
                path,
                Position::File,
                "fps",
                "array missing and no --fps given",
            ))
        }
    };
    let jp = require(path, "joint_pos", read_f64(path, zip, "joint_pos")?)?;
    if jp.shape.len() != 2 || !(jp.shape[1] == 36 || jp.shape[1] == NUM_JOINTS) {
        return Err(invalid(
            path,
            Position::File,
            "joint_pos",
            format!("shape {:?}, expected [T, 36] or [T, 29]", jp.shape),
        ));
    }
    let frames = jp.shape[0];
    if frames < 3 {
        return Err(invalid(
            path,
            Position::File,
            "joint_pos",
            format!("{frames} frames; need at least 3"),
        ));
    }
    let width = jp.shape[1];
    let joint_off = width - NUM_JOINTS;

    // Joint order: by name when the file says, else SDK order (both BeyondMimic layouts in the README are SDK).
    let mut file_col_of_sdk: [usize; NUM_JOINTS] = std::array::from_fn(|j| j);
    if let Some(names) = read_member::<String, R>(path, zip, "joint_names")? {
        if names.data.len() != NUM_JOINTS {
            return Err(invalid(
                path,
                Position::File,
                "joint_names",
                format!("{} names, expected 29", names.data.len()),
            ));
        }
        for (k, n) in names.data.iter().enumerate() {
            let j = joint_index(n).ok_or_else(|| {
                invalid(
                    path,
                    Position::File,
                    format!("joint_names[{k}]"),
                    format!("unknown joint {n:?}"),
                )
            })?;
            file_col_of_sdk[j] = k;
        }
    }

    // Root: holosoma prepends it; plain BeyondMimic keeps it as body `pelvis` (or body 0 without names).
    let root: Option<(Array<f64>, Array<f64>, usize)> = if joint_off == 0 {
        let bp = require(path, "body_pos_w", read_f64(path, zip, "body_pos_w")?)?;
        let bq = require(path, "body_quat_w", read_f64(path, zip, "body_quat_w")?)?;
        let nb = bp.shape.get(1).copied().unwrap_or(0);
        check_shape(path, "body_pos_w", &bp.shape, frames, &[nb, 3])?;
        check_shape(path, "body_quat_w", &bq.shape, frames, &[nb, 4])?;
        let idx = match read_member::<String, R>(path, zip, "body_names")? {
            Some(n) => n.data.iter().position(|b| b == "pelvis").ok_or_else(|| {
                invalid(path, Position::File, "body_names", "no body named pelvis")
            })?,
            None => 0,
        };
        // The names may list more bodies than the arrays hold.
        if idx >= nb {
            return Err(invalid(
                path,
                Position::File,
                "body_names",
                format!("pelvis is body {idx}, body_pos_w holds {nb} bodies"),
            ));
        }
        Some((bp, bq, idx))
    } else {
        None
    };

    let obj_pos = read_f64(path, zip, "object_pos_w")?;
    let obj_quat = read_f64(path, zip, "object_quat_w")?;
    let object = match (obj_pos, obj_quat) {
        (Some(p), Some(q)) => {
            check_shape(path, "object_pos_w", &p.shape, frames, &[3])?;
            check_shape(path, "object_quat_w", &q.shape, frames, &[4])?;
            Some((p, q))
        }
        (None, None) => None,
        (Some(_), None) => {
            return Err(invalid(
                path,
                Position::File,
                "object_quat_w",
                "object_pos_w without object_quat_w",
            ))
        }
        (None, Some(_)) => {
            return Err(invalid(
                path,
                Position::File,
                "object_pos_w",
                "object_quat_w without object_pos_w",
            ))
        }
    };

    let mut clip = empty_clip(path, ClipFormat::Npz, object.is_some());
    clip.fps = fps;
    for t in 0..frames {
        let at = Position::Frame(t);
        let row = &jp.data[t * width..(t + 1) * width];
        for (k, &v) in row.iter().enumerate() {
            chk.finite(at, &format!("joint_pos[{k}]"), v)?;
        }
        let (pos, quat) = match &root {
            None => (
                [row[0], row[1], row[2]],
                chk.unit_quat(at, "joint_pos[3]", [row[3], row[4], row[5], row[6]])?,
            ),
            Some((bp, bq, b)) => {
                let nb = bp.shape[1];
                let p = &bp.data[(t * nb + b) * 3..(t * nb + b) * 3 + 3];
                let q = &bq.data[(t * nb + b) * 4..(t * nb + b) * 4 + 4];
                for (k, &v) in p.iter().chain(q).enumerate() {
                    chk.finite(
                        at,
                        &format!(
                            "body_{}_w[{b}][{}]",
                            if k < 3 { "pos" } else { "quat" },
                            k % 3
                        ),
                        v,
                    )?;
                }
                (
                    [p[0], p[1], p[2]],
                    chk.unit_quat(at, &format!("body_quat_w[{b}]"), [q[0], q[1], q[2], q[3]])?,
                )
            }
        };
        clip.root_pos.push(pos);
        clip.root_quat.push(quat);
        let mut q = [0.0; NUM_JOINTS];
        for j in 0..NUM_JOINTS {
            let c = joint_off + file_col_of_sdk[j];
            q[j] = chk.joint(at, &format!("joint_pos[{c}]"), j, row[c])?;
        }
        clip.q.push(q);
        if let (Some((p, qq)), Some(o)) = (&object, clip.object.as_mut()) {
            let pp = [p.data[3 * t], p.data[3 * t + 1], p.data[3 * t + 2]];
            for (k, v) in pp.iter().enumerate() {
                chk.finite(at, &format!("object_pos_w[{k}]"), *v)?;
            }
            let oq = [
                qq.data[4 * t],
                qq.data[4 * t + 1],
                qq.data[4 * t + 2],
                qq.data[4 * t + 3],
            ];
            for (k, v) in oq.iter().enumerate() {
                chk.finite(at, &format!("object_quat_w[{k}]"), *v)?;
            }
            o.pos.push(pp);
            o.quat.push(chk.unit_quat(at, "object_quat_w", oq)?);
        }
    }
    Ok(clip)
}
