//! Motion-clip loading, saliency keyframe extraction, training sampler and the keyframe library.
//!
//! # Pieces
//! - [`clip`]: load and validate G1 clips — BeyondMimic/holosoma NPZ, the header CSV of
//!   `shared/motions/README.md`, LAFAN1-style CSV. Malformed values are refused with file, line/frame, column.
//! - [`bodies`]: body positions per frame; [`bodies::G1Kinematics`] runs `kino_robot` FK, tests feed synthetic
//!   [`bodies::BodyTracks`].
//! - [`saliency`]: the paper's saliency keyframes, every stage inspectable ([`saliency::Extraction`]), every
//!   parameter in [`saliency::SaliencyParams`] with a documented default.
//! - [`sampler`]: per-clip sampling table for a trainer (salient + uniform future goals, and the 1.5 s uniform
//!   baseline), JSON and NPZ.
//! - [`plot`]: the keyframe-selection figure.
//! - [`library`]: the keyframe library (TOML) — the interface the executive, the retargeter and the VLM
//!   gateway use:
//!
//! ```
//! use kino_keyframes::library::{Library, Task};
//! let lib = Library::embedded_g1();                 // compiled in: works without any files
//! let k = lib.get("crouch_to_pick_box").unwrap();   // names are stable once published (g1/README.md)
//! assert_eq!(k.task, Task::Box);
//! assert_eq!(k.pose.q.len(), 29);                   // SDK order; root_quat is w, x, y, z
//! assert!(k.object.is_some());                      // the source object frame B_i for retargeting
//! let names: Vec<&str> = lib.names().collect();     // the VLM's enum
//! assert!(names.contains(&"stand"));
//! ```
//!
//! `Library::load(path)` reads a file or a directory of `*.toml` and runs [`library::Library::check`]; a
//! broken library is refused with every issue (file:line).
//!
//! # Clip → keyframes
//! [`process_clip`] = load + FK + extraction + sampling table; `kino keyframes extract` is a thin wrapper.

pub mod bodies;
pub mod clip;
pub mod library;
pub mod plot;
pub mod saliency;
pub mod sampler;
pub mod signal;

/// Progress bars for the CLI (re-exported so the `kino` binary needs no extra dependency).
pub use indicatif;

use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::bodies::BodyKinematics;
use crate::clip::{Clip, LoadOptions};
use crate::saliency::{Extraction, SaliencyParams};
use crate::sampler::{SamplerParams, SamplingTable};

/// Everything [`process_clip`] needs.
#[derive(Debug, Clone, Default)]
pub struct ExtractOptions {
    pub load: LoadOptions,
    pub saliency: SaliencyParams,
    pub sampler: SamplerParams,
}

#[derive(Debug, thiserror::Error)]
pub enum KeyframesError {
    #[error(transparent)]
    Clip(#[from] clip::ClipError),
    #[error("{path}: {source}")]
    Saliency {
        path: PathBuf,
        #[source]
        source: saliency::SaliencyError,
    },
    #[error("{path}: {source}")]
    Sampler {
        path: PathBuf,
        #[source]
        source: sampler::SamplerError,
    },
}

/// One processed clip.
#[derive(Debug, Clone)]
pub struct ClipResult {
    pub clip: Clip,
    pub extraction: Extraction,
    pub table: SamplingTable,
}

/// Summary line of a processed clip (the `--json` output of `kino keyframes extract`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ClipSummary {
    pub path: String,
    pub frames: usize,
    pub fps: f64,
    /// 0-based frame indices.
    pub salient: Vec<usize>,
    pub object_events: Vec<usize>,
    pub t_o: Option<usize>,
}

impl ClipResult {
    pub fn summary(&self) -> ClipSummary {
        let o = self.extraction.object.as_ref();
        ClipSummary {
            path: self.clip.path.display().to_string(),
            frames: self.clip.frames(),
            fps: self.clip.fps,
            salient: self.extraction.salient.clone(),
            object_events: o.map(|o| o.events.clone()).unwrap_or_default(),
            t_o: o.and_then(|o| o.t_o),
        }
    }
}

/// Load a clip, run FK and the saliency extraction, build its sampling table.
pub fn process_clip<K: BodyKinematics>(
    path: &Path,
    opts: &ExtractOptions,
    fk: &mut K,
) -> Result<ClipResult, KeyframesError> {
    let clip = clip::load(path, &opts.load)?;
    let extraction = saliency::extract_clip(&clip, fk, &opts.saliency).map_err(|source| {
        KeyframesError::Saliency {
            path: path.into(),
            source,
        }
    })?;
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let table = SamplingTable::build(
        &name,
        clip.fps,
        clip.frames(),
        &extraction.salient,
        &opts.sampler,
    )
    .map_err(|source| KeyframesError::Sampler {
        path: path.into(),
        source,
    })?;
    Ok(ClipResult {
        clip,
        extraction,
        table,
    })
}

/// The reference-data folder for tests and benchmarks (`kino_rt`'s one copy of the `KINO_SHARED` fallback).
pub use kino_rt::shared_dir;
