//! Offline evaluation used by `kino policy run`: CSV in, one step per row, CSV out.
use std::path::Path;

use crate::compile::{compile, CompileOptions};
use crate::exec::Executor;
use crate::onnx::OnnxModel;
use crate::policy::Policy;
use crate::PolicyError;

/// An optional header row and the numeric rows of a CSV.
pub type CsvTable = (Option<Vec<String>>, Vec<Vec<f32>>);

/// Rows of floats from a CSV; a first row that is not all numbers is returned as the header.
pub fn read_csv(path: &Path) -> Result<CsvTable, PolicyError> {
    let text = std::fs::read_to_string(path).map_err(|source| PolicyError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let mut header = None;
    let mut rows = Vec::new();
    for (k, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() {
            continue;
        }
        let cells: Vec<&str> = line.split(',').map(str::trim).collect();
        match cells
            .iter()
            .map(|c| c.parse::<f32>())
            .collect::<Result<Vec<f32>, _>>()
        {
            Ok(v) => rows.push(v),
            Err(_) if header.is_none() && rows.is_empty() => {
                header = Some(cells.iter().map(|c| c.to_string()).collect())
            }
            Err(e) => {
                return Err(PolicyError::Input(format!(
                    "{} line {}: {e}",
                    path.display(),
                    k + 1
                )))
            }
        }
    }
    Ok((header, rows))
}

pub fn write_csv(path: &Path, header: &[String], rows: &[Vec<f32>]) -> Result<(), PolicyError> {
    let mut s = header.join(",");
    s.push('\n');
    for r in rows {
        // `{:?}` prints the shortest representation that round-trips the f32 exactly.
        let cells: Vec<String> = r.iter().map(|v| format!("{v:?}")).collect();
        s.push_str(&cells.join(","));
        s.push('\n');
    }
    std::fs::write(path, s).map_err(|source| PolicyError::Io {
        path: path.to_path_buf(),
        source,
    })
}

fn output_header(ex: &Executor) -> Vec<String> {
    ex.outputs()
        .iter()
        .flat_map(|o| (0..o.len()).map(move |k| format!("{}{k}", o.name)))
        .collect()
}

fn collect_outputs(ex: &Executor) -> Vec<f32> {
    (0..ex.outputs().len())
        .flat_map(|k| ex.output(k).iter().copied())
        .collect()
}

/// An ONNX file without metadata, run with the rsl_rl convention: each input `X_in` is fed from output
/// `X_out` of the previous step (zeros at the start); the other inputs come from the rows, in graph order.
pub struct RawRunner {
    exec: Executor,
    /// (output index, input index).
    feeds: Vec<(usize, usize)>,
    free: Vec<usize>,
}

impl RawRunner {
    pub fn load(path: &Path, opts: CompileOptions) -> Result<Self, PolicyError> {
        let model = OnnxModel::load(path)?;
        let exec = compile(&model, opts)?;
        let mut feeds = Vec::new();
        let mut free = Vec::new();
        for (i, p) in exec.inputs().iter().enumerate() {
            let pair = p
                .name
                .strip_suffix("_in")
                .and_then(|stem| exec.output_index(&format!("{stem}_out")));
            match pair {
                Some(o) if exec.outputs()[o].len() == p.len() => feeds.push((o, i)),
                Some(o) => {
                    return Err(PolicyError::Binding(format!(
                        "recurrent pair '{}' ({} floats) / '{}' ({} floats) differ in size",
                        p.name,
                        p.len(),
                        exec.outputs()[o].name,
                        exec.outputs()[o].len()
                    )))
                }
                None => free.push(i),
            }
        }
        Ok(RawRunner { exec, feeds, free })
    }

    pub fn executor(&self) -> &Executor {
        &self.exec
    }

    /// Number of floats one input row must hold.
    pub fn row_len(&self) -> usize {
        self.free.iter().map(|&i| self.exec.inputs()[i].len()).sum()
    }

    pub fn header(&self) -> Vec<String> {
        output_header(&self.exec)
    }

    /// Runs one step per row, carrying recurrent state; returns every output flattened per row.
    pub fn run_rows(&mut self, rows: &[Vec<f32>]) -> Result<Vec<Vec<f32>>, PolicyError> {
        let want = self.row_len();
        let mut out = Vec::with_capacity(rows.len());
        for (k, row) in rows.iter().enumerate() {
            if row.len() != want {
                let names: Vec<String> = self
                    .free
                    .iter()
                    .map(|&i| {
                        format!(
                            "{} {:?}",
                            self.exec.inputs()[i].name,
                            self.exec.inputs()[i].shape
                        )
                    })
                    .collect();
                return Err(PolicyError::Input(format!(
                    "row {} has {} values, inputs {} take {want}",
                    k + 1,
                    row.len(),
                    names.join(", ")
                )));
            }
            let mut off = 0;
            for &i in &self.free {
                let n = self.exec.inputs()[i].len();
                self.exec.input_mut(i).copy_from_slice(&row[off..off + n]);
                off += n;
            }
            self.exec.run();
            out.push(collect_outputs(&self.exec));
            for &(o, i) in &self.feeds {
                self.exec.feed_back(o, i);
            }
        }
        Ok(out)
    }
}

/// A policy with its contract on observation rows: one step per row, every graph output per row.
pub fn run_policy_rows(
    policy: &mut Policy,
    rows: &[Vec<f32>],
) -> Result<(Vec<String>, Vec<Vec<f32>>), PolicyError> {
    policy.reset();
    let mut action = vec![0.0; policy.action_dim()];
    let mut out = Vec::with_capacity(rows.len());
    for (k, row) in rows.iter().enumerate() {
        if row.len() != policy.obs_dim() {
            return Err(PolicyError::Input(format!(
                "row {} has {} values, the observation has {}",
                k + 1,
                row.len(),
                policy.obs_dim()
            )));
        }
        policy.step(row, &mut action);
        out.push(collect_outputs(policy.executor()));
    }
    Ok((output_header(policy.executor()), out))
}
