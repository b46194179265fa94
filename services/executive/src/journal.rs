//! The executive's journal: one JSON line per finished stage, appended and fsync'd in the run directory, so that an
//! executive killed mid-task and restarted by the supervisor continues from the stage it had reached instead of
//! starting over. What it restores is checked against the world before it is trusted (see
//! [`crate::Executive::resume`]).

use std::fs::{File, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::executive::{StageRecord, Summary};

/// One line of the journal.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "event", rename_all = "snake_case")]
pub enum Entry {
    /// The task this journal belongs to (a journal of another task is not resumed).
    Start {
        instruction: String,
        target: [f64; 2],
    },
    /// A stage finished: its record and the planner's view of the task after it.
    Stage {
        record: StageRecord,
        succeeded: bool,
        failures_in_a_row: u32,
        goal_failures: u32,
        /// Whether the backend reported the object held when the stage ended.
        object_held: bool,
        /// The next goal id (ids stay unique across restarts: control takes a goal whose id differs from its own).
        next_goal_id: u64,
        /// Task time when the stage ended, s.
        elapsed_s: f64,
    },
    /// An executive resumed the task from this journal.
    Resumed {
        stages: usize,
        after: Option<String>,
        /// Whether the world agreed with the journal's last stage (object held or not).
        world_agrees: bool,
        elapsed_s: f64,
    },
    /// The task ended; a restarted executive reports this summary and exits.
    Done { summary: Box<Summary> },
}

/// Why a journal could not be used.
#[derive(Debug, thiserror::Error)]
pub enum JournalError {
    #[error("journal {}: {source}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("journal {}, line {line}: {detail}", path.display())]
    Corrupt {
        path: PathBuf,
        line: usize,
        detail: String,
    },
}

/// An open journal (append-only).
pub struct Journal {
    path: PathBuf,
    file: File,
}

/// What an existing journal held.
#[derive(Debug, Default)]
pub struct Loaded {
    pub entries: Vec<Entry>,
    /// A last line cut short (the process was killed while writing it): ignored.
    pub torn_tail: bool,
}

impl Journal {
    /// Opens (creating) the journal at `path` and reads what it holds. A torn last line is dropped; a malformed
    /// line before it is an error naming the line (the journal was not written by this program).
    pub fn open(path: &Path) -> Result<(Journal, Loaded), JournalError> {
        let io = |source| JournalError::Io {
            path: path.to_path_buf(),
            source,
        };
        let mut loaded = Loaded::default();
        // Bytes up to the end of the last complete line: a torn tail is cut off before appending.
        let mut keep = 0u64;
        if path.exists() {
            let text = std::fs::read_to_string(path).map_err(io)?;
            let lines: Vec<&str> = text.split_inclusive('\n').collect();
            let n = lines.len();
            for (i, raw) in lines.iter().enumerate() {
                let l = raw.trim();
                if !l.is_empty() {
                    match serde_json::from_str::<Entry>(l) {
                        Ok(e) => loaded.entries.push(e),
                        Err(_) if i + 1 == n => {
                            loaded.torn_tail = true;
                            break;
                        }
                        Err(e) => {
                            return Err(JournalError::Corrupt {
                                path: path.to_path_buf(),
                                line: i + 1,
                                detail: e.to_string(),
                            })
                        }
                    }
                }
                keep += raw.len() as u64;
            }
        }
        let file = OpenOptions::new()
            .create(true)
            .append(true)
            .open(path)
            .map_err(io)?;
        if loaded.torn_tail {
            file.set_len(keep).map_err(io)?;
        }
        Ok((
            Journal {
                path: path.to_path_buf(),
                file,
            },
            loaded,
        ))
    }

    /// Appends one entry and waits until it is on disk.
    pub fn append(&mut self, e: &Entry) -> Result<(), JournalError> {
        let io = |source| JournalError::Io {
            path: self.path.clone(),
            source,
        };
        let mut line = serde_json::to_string(e).map_err(|e| JournalError::Corrupt {
            path: self.path.clone(),
            line: 0,
            detail: e.to_string(),
        })?;
        line.push('\n');
        self.file.write_all(line.as_bytes()).map_err(io)?;
        self.file.sync_data().map_err(io)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dir(tag: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("kino-journal-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn entries_written_are_read_back_in_order_by_the_next_process() {
        let p = dir("order").join("j");
        let start = Entry::Start {
            instruction: "pick".into(),
            target: [2.5, 1.0],
        };
        {
            let (mut j, l) = Journal::open(&p).unwrap();
            assert!(l.entries.is_empty());
            j.append(&start).unwrap();
            j.append(&Entry::Resumed {
                stages: 0,
                after: None,
                world_agrees: true,
                elapsed_s: 1.5,
            })
            .unwrap();
        }
        let (_, l) = Journal::open(&p).unwrap();
        assert_eq!(l.entries.len(), 2);
        assert_eq!(l.entries[0], start);
        assert!(!l.torn_tail);
    }

    #[test]
    fn a_line_cut_short_by_a_kill_is_dropped_and_the_journal_goes_on() {
        let p = dir("torn").join("j");
        std::fs::write(
            &p,
            "{\"event\":\"start\",\"instruction\":\"x\",\"target\":[1.0,2.0]}\n{\"event\":\"resu",
        )
        .unwrap();
        let (mut j, l) = Journal::open(&p).unwrap();
        assert_eq!(l.entries.len(), 1);
        assert!(l.torn_tail);
        j.append(&Entry::Start {
            instruction: "y".into(),
            target: [0.0, 0.0],
        })
        .unwrap();
        let (_, l) = Journal::open(&p).unwrap();
        assert_eq!(l.entries.len(), 2, "{l:?}");
    }

    #[test]
    fn a_malformed_line_before_the_end_is_an_error_naming_the_file_and_line() {
        let p = dir("bad").join("j");
        std::fs::write(
            &p,
            "not json\n{\"event\":\"start\",\"instruction\":\"x\",\"target\":[1.0,2.0]}\n",
        )
        .unwrap();
        let e = Journal::open(&p)
            .err()
            .expect("corrupt journal")
            .to_string();
        assert!(
            e.contains(&p.display().to_string()) && e.contains("line 1"),
            "{e}"
        );
    }
}
