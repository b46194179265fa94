//! Recording injection: `kino up` and `kino demo` record by default, through a `recorder` process added to the
//! launch file (see [`with_recorder`]).

use std::path::{Path, PathBuf};

use crate::spec::{LaunchFile, ProcessKind, ProcessSpec};

/// The file name of the recording, inside the run directory.
pub const RECORDING_NAME: &str = "recording.mcap";

/// Why a recorder could not be added.
#[derive(Debug, thiserror::Error)]
pub enum RecordingError {
    #[error("creating the run directory {}: {source}", dir.display())]
    RunDir {
        dir: PathBuf,
        source: std::io::Error,
    },
    #[error("{} exists already: pass another --run-dir (or --no-record)", .0.display())]
    Exists(PathBuf),
}

/// `runs/<prefix>-<unix seconds>`: the default run directory.
pub fn default_run_dir(prefix: &str) -> PathBuf {
    let t = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    PathBuf::from("runs").join(format!("{prefix}-{t}"))
}

/// The CPUs the control process of a launch file is pinned to (`--cpu N` or its `cpus`).
pub fn control_cpus(file: &LaunchFile) -> Vec<usize> {
    let mut out = Vec::new();
    for p in file
        .process
        .iter()
        .filter(|p| p.kind == ProcessKind::Control)
    {
        out.extend(&p.cpus);
        let mut args = p.args.iter();
        while let Some(arg) = args.next() {
            let v = match arg.strip_prefix("--cpu=") {
                Some(v) => Some(v.to_string()),
                None if arg == "--cpu" => args.next().cloned(),
                None => None,
            };
            if let Some(c) = v.and_then(|v| v.parse().ok()) {
                out.push(c);
            }
        }
    }
    out
}

/// The `recorder` process writing `<run_dir>/<name>`, restarted or not.
pub fn recorder_process(
    name: &str,
    run_dir: &Path,
    cpus: Vec<usize>,
    restart: bool,
) -> ProcessSpec {
    ProcessSpec {
        cpus,
        restart,
        ..ProcessSpec::new(
            name,
            ProcessKind::Recorder,
            vec![
                "--out".into(),
                run_dir.display().to_string(),
                "--name".into(),
                RECORDING_NAME.into(),
            ],
        )
    }
}

/// Adds a `recorder` process writing `<run_dir>/recording.mcap` to a launch file; returns the file and the path.
/// The recorder is started first (so it sees the set from its first message) and therefore stopped last, keeps
/// off the control process's CPU, and is not restarted: a second recorder could not reuse the file name, and
/// what the first one wrote stays readable (`kino inspect --recover` completes a file cut short).
pub fn with_recorder(
    mut file: LaunchFile,
    run_dir: &Path,
    ncpu: usize,
) -> Result<(LaunchFile, PathBuf), RecordingError> {
    kino_rt::paths::create_private_dir(run_dir).map_err(|source| RecordingError::RunDir {
        dir: run_dir.into(),
        source,
    })?;
    let path = run_dir.join(RECORDING_NAME);
    if path.exists() {
        return Err(RecordingError::Exists(path));
    }
    let control = control_cpus(&file);
    let cpus: Vec<usize> = if control.is_empty() {
        vec![]
    } else {
        (0..ncpu).filter(|c| !control.contains(c)).collect()
    };
    let mut name = "recorder".to_string();
    while file.process.iter().any(|p| p.name == name) {
        name.push('_');
    }
    file.process
        .insert(0, recorder_process(&name, run_dir, cpus, false));
    Ok((file, path))
}

/// Whether an MCAP file ends with the closing magic, i.e. its writer finished it (footer and summary written).
pub fn finished_mcap(path: &Path) -> bool {
    use std::io::{Read, Seek, SeekFrom};
    const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";
    let Ok(mut f) = std::fs::File::open(path) else {
        return false;
    };
    let mut tail = [0u8; 8];
    f.seek(SeekFrom::End(-8)).is_ok() && f.read_exact(&mut tail).is_ok() && &tail == MAGIC
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn control_cpus_come_from_cpus_and_both_spellings_of_the_cpu_flag() {
        let mut f = LaunchFile::new("r");
        let mut c = ProcessSpec::new(
            "control",
            ProcessKind::Control,
            vec!["--cpu".into(), "3".into()],
        );
        c.cpus = vec![1];
        f.process.push(c);
        let mut s = ProcessSpec::new("sim", ProcessKind::Sim, vec!["--cpu=7".into()]);
        s.cpus = vec![0];
        f.process.push(s);
        assert_eq!(control_cpus(&f), vec![1, 3]);
        f.process[0].args = vec!["--cpu=2".into()];
        assert_eq!(control_cpus(&f), vec![1, 2]);
    }

    #[test]
    fn the_recorder_goes_first_off_the_control_cpu_and_is_not_restarted() {
        let dir = std::env::temp_dir().join(format!("kino-rec-inject-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let mut f = LaunchFile::new("r");
        f.process
            .push(ProcessSpec::new("recorder", ProcessKind::Sim, vec![]));
        f.process.push(ProcessSpec::new(
            "control",
            ProcessKind::Control,
            vec!["--cpu".into(), "1".into()],
        ));
        let (f, path) = with_recorder(f, &dir, 4).unwrap();
        let r = &f.process[0];
        assert_eq!(r.name, "recorder_", "the name is made unique");
        assert!(r.is_recorder() && !r.restart);
        assert_eq!(r.cpus, vec![0, 2, 3]);
        assert_eq!(path, dir.join(RECORDING_NAME));
        std::fs::write(&path, b"x").unwrap();
        assert!(matches!(
            with_recorder(LaunchFile::new("r"), &dir, 4),
            Err(RecordingError::Exists(_))
        ));
        assert!(!finished_mcap(&path));
        std::fs::write(&path, b"\x89MCAP0\r\n...\x89MCAP0\r\n").unwrap();
        assert!(finished_mcap(&path));
        let _ = std::fs::remove_dir_all(&dir);
    }
}
