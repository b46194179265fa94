//! Training sampler: per clip, the table a trainer reads to pick keyframe goals.
//!
//! At reference frame t the goal is, with probability `salient_ratio`, the next salient keyframe after t
//! (`next_salient[t]`), otherwise a uniformly drawn future frame in (t, t + horizon] (the paper's random future
//! frames, which suit locomotion). The paper's ablation baseline — one keyframe every 1.5 s — is in `baseline`
//! / `next_baseline`. `draws` holds reproducible pre-drawn (frame, goal) pairs (seeded) for trainers that want
//! them. Frames are 0-based. Written as JSON ([`SamplingTable::to_json`]) or NPZ ([`SamplingTable::write_npz`]).

use std::io::{Seek, Write};
use std::path::Path;

use npyz::WriterBuilder;
use serde::{Deserialize, Serialize};

/// Sampler settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SamplerParams {
    /// Share of goals that are salient keyframes (0 = uniform only, 1 = salient only). Default 0.5.
    pub salient_ratio: f64,
    /// Uniform goals lie at most this far ahead, s. Default 3.0 (about one task stage).
    pub horizon_s: f64,
    /// Spacing of the uniform baseline, s. Default 1.5 (paper's ablation).
    pub baseline_interval_s: f64,
    /// Number of pre-drawn pairs. Default 1024.
    pub draws: usize,
    /// Seed of the draws. Default 0.
    pub seed: u64,
}

impl Default for SamplerParams {
    fn default() -> Self {
        SamplerParams {
            salient_ratio: 0.5,
            horizon_s: 3.0,
            baseline_interval_s: 1.5,
            draws: 1024,
            seed: 0,
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum SamplerError {
    #[error("invalid sampler parameter {name}: {why}")]
    Param { name: &'static str, why: String },
    #[error("{path}: {source}")]
    Io {
        path: std::path::PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("sampling table needs at least 2 frames")]
    TooShort,
}

/// One pre-drawn goal.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Draw {
    pub frame: usize,
    pub goal: usize,
    pub salient: bool,
}

/// The table for one clip.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SamplingTable {
    pub clip: String,
    pub fps: f64,
    pub frames: usize,
    pub salient_ratio: f64,
    pub horizon_frames: usize,
    pub salient: Vec<usize>,
    /// First salient frame after t (the last frame for t = T − 1).
    pub next_salient: Vec<usize>,
    pub baseline: Vec<usize>,
    pub next_baseline: Vec<usize>,
    pub draws: Vec<Draw>,
}

/// The workspace's seeded generator (PCG) with the two draws the sampler needs.
struct Draws(rand_pcg::Pcg64);
impl Draws {
    fn seeded(seed: u64) -> Self {
        Draws(rand::SeedableRng::seed_from_u64(seed))
    }
    fn unit(&mut self) -> f64 {
        rand::RngExt::random::<f64>(&mut self.0)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.unit() * n as f64) as usize % n.max(1)
    }
}

fn next_after(sorted: &[usize], t: usize, last: usize) -> usize {
    let i = sorted.partition_point(|&s| s <= t);
    sorted.get(i).copied().unwrap_or(last)
}

/// Uniform baseline: frames 0, k, 2k, … and the last frame, k = round(interval · fps).
pub fn uniform_baseline(frames: usize, fps: f64, interval_s: f64) -> Vec<usize> {
    let step = ((interval_s * fps).round() as usize).max(1);
    let mut v: Vec<usize> = (0..frames).step_by(step).collect();
    if v.last() != Some(&(frames - 1)) {
        v.push(frames - 1);
    }
    v
}

impl SamplingTable {
    pub fn build(
        clip: &str,
        fps: f64,
        frames: usize,
        salient: &[usize],
        p: &SamplerParams,
    ) -> Result<SamplingTable, SamplerError> {
        if frames < 2 {
            return Err(SamplerError::TooShort);
        }
        if !(0.0..=1.0).contains(&p.salient_ratio) {
            return Err(SamplerError::Param {
                name: "salient_ratio",
                why: format!("{} not in [0, 1]", p.salient_ratio),
            });
        }
        if [p.horizon_s, p.baseline_interval_s, fps]
            .iter()
            .any(|v| v.is_nan() || *v <= 0.0)
        {
            return Err(SamplerError::Param {
                name: "horizon_s/baseline_interval_s",
                why: "must be > 0".into(),
            });
        }
        let last = frames - 1;
        let mut sal: Vec<usize> = salient.iter().copied().filter(|&s| s < frames).collect();
        sal.sort_unstable();
        sal.dedup();
        let horizon_frames = ((p.horizon_s * fps).round() as usize).max(1);
        let next_salient: Vec<usize> = (0..frames).map(|t| next_after(&sal, t, last)).collect();
        let baseline = uniform_baseline(frames, fps, p.baseline_interval_s);
        let next_baseline: Vec<usize> = (0..frames)
            .map(|t| next_after(&baseline, t, last))
            .collect();
        let mut rng = Draws::seeded(p.seed ^ 0x6B69_6E6F); // "kino": different streams for seed 0 of other tools
        let mut draws = Vec::with_capacity(p.draws);
        for _ in 0..p.draws {
            // The last frame has no future: draw current frames from 0..T-1.
            let frame = rng.below(last);
            let salient = rng.unit() < p.salient_ratio;
            let goal = if salient {
                next_salient[frame]
            } else {
                let ahead = horizon_frames.min(last - frame);
                frame + 1 + rng.below(ahead)
            };
            draws.push(Draw {
                frame,
                goal,
                salient,
            });
        }
        Ok(SamplingTable {
            clip: clip.into(),
            fps,
            frames,
            salient_ratio: p.salient_ratio,
            horizon_frames,
            salient: sal,
            next_salient,
            baseline,
            next_baseline,
            draws,
        })
    }

    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("table serialises")
    }

    /// NPZ with int64 arrays `salient`, `next_salient`, `baseline`, `next_baseline`, `draw_frame`, `draw_goal`,
    /// `draw_salient` (0/1) and float64 scalars-as-[1] `fps`, `salient_ratio`, `horizon_frames`.
    pub fn write_npz(&self, path: &Path) -> Result<(), SamplerError> {
        let io = |source| SamplerError::Io {
            path: path.into(),
            source,
        };
        let file = std::fs::File::create(path).map_err(io)?;
        self.write_npz_to(std::io::BufWriter::new(file)).map_err(io)
    }

    pub fn write_npz_to<W: Write + Seek>(&self, w: W) -> std::io::Result<()> {
        let mut zip = zip::ZipWriter::new(w);
        let opts = zip::write::SimpleFileOptions::default()
            .compression_method(zip::CompressionMethod::Stored);
        let ints = |v: &[usize]| v.iter().map(|&x| x as i64).collect::<Vec<i64>>();
        let int_arrays: [(&str, Vec<i64>); 7] = [
            ("salient", ints(&self.salient)),
            ("next_salient", ints(&self.next_salient)),
            ("baseline", ints(&self.baseline)),
            ("next_baseline", ints(&self.next_baseline)),
            (
                "draw_frame",
                self.draws.iter().map(|d| d.frame as i64).collect(),
            ),
            (
                "draw_goal",
                self.draws.iter().map(|d| d.goal as i64).collect(),
            ),
            (
                "draw_salient",
                self.draws.iter().map(|d| d.salient as i64).collect(),
            ),
        ];
        for (name, data) in int_arrays {
            zip.start_file(npyz::npz::file_name_from_array_name(name), opts)
                .map_err(std::io::Error::other)?;
            let mut wr = npyz::WriteOptions::new()
                .default_dtype()
                .shape(&[data.len() as u64])
                .writer(&mut zip)
                .begin_nd()?;
            wr.extend(data)?;
            wr.finish()?;
        }
        for (name, v) in [
            ("fps", self.fps),
            ("salient_ratio", self.salient_ratio),
            ("horizon_frames", self.horizon_frames as f64),
        ] {
            zip.start_file(npyz::npz::file_name_from_array_name(name), opts)
                .map_err(std::io::Error::other)?;
            let mut wr = npyz::WriteOptions::new()
                .default_dtype()
                .shape(&[1])
                .writer(&mut zip)
                .begin_nd()?;
            wr.push(&v)?;
            wr.finish()?;
        }
        zip.finish().map_err(std::io::Error::other)?;
        Ok(())
    }
}
