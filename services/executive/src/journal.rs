//! The executive's journal: one JSON line per stage begun (its goals, before they are published) and per stage
//! finished, appended and fsync'd in the run directory, so that an executive killed mid-task and restarted by the
//! supervisor continues from where it was instead of starting over: it follows the stage that was under way to its
//! end when control still follows one of its goals, else it goes on after the last finished stage, once the world
//! agrees with it (see [`crate::Executive::resume`]).

use std::fs::{File, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::executive::{HeldRule, StageRecord, Summary};
use ipc_schemas::{Goal, ObjectFrame, NUM_JOINTS};

/// One line of the journal.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "event", rename_all = "snake_case")]
pub enum Entry {
    /// The task this journal belongs to (a journal of another task is not resumed).
    Start {
        instruction: String,
        target: [f64; 2],
    },
    /// A stage's goals were made and are about to be published to control: what a restarted executive needs to
    /// follow the stage to its end and judge it by its own rule.
    Begin {
        record: StageRecord,
        goals: Vec<JournalGoal>,
        held: Option<HeldRule>,
        /// Where the object stood from the robot at the pick (heading frame, m): the carry puts the feet so that
        /// the controller sets it down on the target from there.
        #[serde(default)]
        pick_offset: Option<[f64; 2]>,
        /// The object's resting height where it was first seen untouched: the height it is put down at. A
        /// restarted executive whose first sight of it is in the hands would otherwise take the carried height.
        #[serde(default)]
        target_z: Option<f64>,
        /// Where the picked object was realised and the keyframe's own object pose there: the held keyframes
        /// (lift) are realised relative to it.
        #[serde(default)]
        held_transform: Option<HeldTransform>,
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
        /// The stage under way at the kill, followed to its end because control still followed its goal.
        #[serde(default)]
        adopted: Option<String>,
    },
    /// The task ended; a restarted executive reports this summary and exits.
    Done { summary: Box<Summary> },
}

/// The object frame a pick was realised in, and the keyframe's object pose it was matched from.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct HeldTransform {
    pub pos: [f32; 3],
    pub quat: [f32; 4],
    pub half_extents: [f32; 3],
    pub keyframe_pos: [f64; 3],
    pub keyframe_quat: [f64; 4],
}

impl HeldTransform {
    pub fn of(t: &(ObjectFrame, [f64; 3], [f64; 4])) -> Self {
        Self {
            pos: t.0.pos,
            quat: t.0.quat,
            half_extents: t.0.half_extents,
            keyframe_pos: t.1,
            keyframe_quat: t.2,
        }
    }

    pub fn get(&self) -> (ObjectFrame, [f64; 3], [f64; 4]) {
        let frame = ObjectFrame {
            pos: self.pos,
            quat: self.quat,
            half_extents: self.half_extents,
        };
        (frame, self.keyframe_pos, self.keyframe_quat)
    }
}

/// A goal as journaled: the bus message without its header (stamps belong to the process that sent it).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct JournalGoal {
    pub goal_id: u64,
    pub root_pos: [f32; 3],
    pub root_quat: [f32; 4],
    pub q: [f32; NUM_JOINTS],
    pub object_pos: [f32; 3],
    pub object_quat: [f32; 4],
    pub has_object: u8,
    pub library_index: u32,
    pub kind: u32,
    pub duration_s: f32,
}

impl From<&Goal> for JournalGoal {
    fn from(g: &Goal) -> Self {
        Self {
            goal_id: g.goal_id,
            root_pos: g.root_pos,
            root_quat: g.root_quat,
            q: g.q,
            object_pos: g.object_pos,
            object_quat: g.object_quat,
            has_object: g.has_object,
            library_index: g.library_index,
            kind: g.kind,
            duration_s: g.duration_s,
        }
    }
}

impl From<&JournalGoal> for Goal {
    fn from(g: &JournalGoal) -> Self {
        Goal {
            goal_id: g.goal_id,
            root_pos: g.root_pos,
            root_quat: g.root_quat,
            q: g.q,
            object_pos: g.object_pos,
            object_quat: g.object_quat,
            has_object: g.has_object,
            library_index: g.library_index,
            kind: g.kind,
            duration_s: g.duration_s,
            ..Default::default()
        }
    }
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

    fn begin() -> Entry {
        let mut g = Goal {
            goal_id: 1_000_017,
            root_pos: [1.25, -0.5, 0.62],
            root_quat: [0.0, 0.0, 0.0, 1.0],
            object_pos: [1.6, -0.5, 0.41],
            object_quat: [1.0, 0.0, 0.0, 0.0],
            has_object: 1,
            library_index: 2,
            kind: ipc_schemas::goal_kind::KEYFRAME,
            duration_s: 1.5,
            ..Default::default()
        };
        g.q[3] = 0.1 + f32::EPSILON;
        Entry::Begin {
            record: StageRecord {
                name: "lift_box".into(),
                start_s: 16.9,
                end_s: None,
                succeeded: None,
                goals: 1,
                root_err_m: None,
                joint_rmse_rad: None,
                object_err_m: None,
                planner_ms: 0.2,
                planner: "builtin".into(),
                note: None,
            },
            goals: vec![JournalGoal::from(&g)],
            held: Some(HeldRule::Held),
            pick_offset: Some([0.42, -0.01]),
            target_z: Some(0.204),
            held_transform: Some(HeldTransform {
                pos: [1.6, -0.5, 0.2],
                quat: [1.0, 0.0, 0.0, 0.0],
                half_extents: [0.2355, 0.2295, 0.204],
                keyframe_pos: [0.6, 0.0, 0.204],
                keyframe_quat: [1.0, 0.0, 0.0, 0.0],
            }),
        }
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
                adopted: None,
            })
            .unwrap();
            j.append(&begin()).unwrap();
        }
        let (_, l) = Journal::open(&p).unwrap();
        assert_eq!(l.entries.len(), 3);
        assert_eq!(l.entries[0], start);
        // A stage's goals come back exactly (what a restarted executive compares with control's goal id).
        assert_eq!(l.entries[2], begin());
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
