//! The holosoma-inference 0.1.3 G1 29-DoF locomotion policies (PPO and FastSAC) with the project's contract
//! `weights/holosoma_g1_29dof_loco.json`: the contract agrees with the ONNX metadata, the compiled graphs agree
//! with onnxruntime, and the observation builder agrees with the package's own observation and phase code
//! (`tests/py/holosoma_reference.py` runs it).
mod common;
use std::path::{Path, PathBuf};
use std::process::Command;

use kino_policy::holosoma::{contract_path, HolosomaLoco};
use kino_policy::onnx::OnnxModel;
use kino_policy::{
    projected_gravity, LoadOptions, ObservationBuilder, ObservationInput, Policy, PolicyContract,
};
use kino_policy_reference::holosoma::onnx;

const N: usize = 29;

fn python() -> PathBuf {
    kino_policy_reference::reference::python()
        .unwrap_or_else(|e| panic!("the project venv is required: {e}"))
}

fn reference(args: &[&std::ffi::OsStr]) {
    let script = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/py/holosoma_reference.py"
    );
    let out = Command::new(python())
        .arg(script)
        .args(args)
        .output()
        .expect("run the venv's Python");
    assert!(
        out.status.success(),
        "holosoma_reference.py {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

fn write_rows(path: &Path, rows: &[Vec<f64>]) {
    let text: String = rows
        .iter()
        .map(|r| {
            let v: Vec<String> = r.iter().map(|x| format!("{x:e}")).collect();
            v.join(",") + "\n"
        })
        .collect();
    std::fs::write(path, text).unwrap();
}

fn read_rows(path: &Path) -> Vec<Vec<f64>> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .filter(|l| !l.is_empty())
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect()
}

/// Deterministic values in [lo, hi) from the workspace's seeded generator (PCG).
struct Rng(rand_pcg::Pcg64);
impl Rng {
    fn seeded(seed: u64) -> Rng {
        use rand::SeedableRng;
        Rng(rand_pcg::Pcg64::seed_from_u64(seed))
    }
    fn next(&mut self, lo: f64, hi: f64) -> f64 {
        use rand::RngExt;
        lo + (hi - lo) * self.0.random::<f64>()
    }
}

fn load(v: HolosomaLoco) -> Policy {
    Policy::load_with_contract(onnx(v).unwrap(), contract_path(), LoadOptions::default())
        .unwrap_or_else(|e| panic!("{}: {e}", v.name()))
}

#[test]
fn the_contract_agrees_with_the_onnx_metadata_of_both_variants() {
    let c = PolicyContract::from_file(&contract_path()).unwrap();
    assert_eq!(c.obs_dim(), 100);
    // dof_names is the SDK order: policy joint i is SDK joint i.
    assert_eq!(c.joint_sdk, (0..N).collect::<Vec<_>>());
    for v in HolosomaLoco::ALL {
        let m = OnnxModel::load(&onnx(v).unwrap()).unwrap();
        let md = |k: &str| -> serde_json::Value {
            let (_, s) = m.metadata.iter().find(|(key, _)| key == k).unwrap();
            serde_json::from_str(s).unwrap()
        };
        let names: Vec<String> = serde_json::from_value(md("dof_names")).unwrap();
        assert_eq!(names, c.joint_names, "{}", v.name());
        let kp: Vec<f64> = serde_json::from_value(md("kp")).unwrap();
        let kd: Vec<f64> = serde_json::from_value(md("kd")).unwrap();
        for i in 0..N {
            assert_eq!(c.kp[i], kp[i] as f32, "{} kp {}", v.name(), names[i]);
            assert_eq!(c.kd[i], kd[i] as f32, "{} kd {}", v.name(), names[i]);
        }
        let p = load(v);
        assert_eq!((p.obs_dim(), p.action_dim()), (100, 29));
    }
}

/// Observations as the builder makes them from plausible robot states (tilted up to ~10°, joints within 0.3 rad of
/// the default pose, the command within its training range, previous actions of a few units).
fn plausible_observations(c: &PolicyContract, n: usize, rng: &mut Rng) -> Vec<Vec<f64>> {
    let mut b = ObservationBuilder::new(c);
    (0..n)
        .map(|k| {
            let quat = [
                1.0,
                rng.next(-0.08, 0.08),
                rng.next(-0.08, 0.08),
                rng.next(-1.0, 1.0),
            ];
            let norm = quat.iter().map(|v| v * v).sum::<f64>().sqrt();
            let quat = quat.map(|v| (v / norm) as f32);
            let input = ObservationInput {
                base_ang_vel: std::array::from_fn(|_| rng.next(-1.0, 1.0) as f32),
                projected_gravity: projected_gravity(quat),
                q: std::array::from_fn(|i| (c.default_q[i] as f64 + rng.next(-0.3, 0.3)) as f32),
                dq: std::array::from_fn(|_| rng.next(-3.0, 3.0) as f32),
                velocity_command: if k % 10 < 2 {
                    [0.0; 3]
                } else {
                    std::array::from_fn(|_| rng.next(-1.0, 1.0) as f32)
                },
                ..ObservationInput::default()
            };
            let last: Vec<f32> = (0..N).map(|_| rng.next(-2.0, 2.0) as f32).collect();
            let mut obs = vec![0.0f32; b.dim()];
            b.build(&input, &last, &mut obs);
            obs.into_iter().map(f64::from).collect()
        })
        .collect()
}

/// Max |ours − onnxruntime| over all actions, and the same relative to max(1, |onnxruntime|).
fn parity(v: HolosomaLoco, rows: &[Vec<f64>], tag: &str) -> (f64, f64, f64) {
    let dir = common::cache_dir("holosoma_parity");
    let mut p = load(v);
    let (inp, out) = (
        dir.join(format!("{}.{tag}.obs.csv", v.name())),
        dir.join(format!("{}.{tag}.ort.csv", v.name())),
    );
    write_rows(&inp, rows);
    let model = onnx(v).unwrap();
    reference(&[
        "ort".as_ref(),
        "--model".as_ref(),
        model.as_os_str(),
        "--in".as_ref(),
        inp.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
    ]);
    let theirs = read_rows(&out);
    assert_eq!(theirs.len(), rows.len());
    let (mut abs, mut rel, mut peak) = (0.0f64, 0.0f64, 0.0f64);
    let mut act = vec![0.0f32; N];
    for (r, t) in rows.iter().zip(&theirs) {
        let obs: Vec<f32> = r.iter().map(|&x| x as f32).collect();
        p.step(&obs, &mut act);
        for (a, b) in act.iter().zip(t) {
            assert!(a.is_finite());
            let e = (f64::from(*a) - b).abs();
            abs = abs.max(e);
            rel = rel.max(e / b.abs().max(1.0));
            peak = peak.max(b.abs());
        }
    }
    println!(
        "{} ({tag}, {} rows): max |ours − onnxruntime| {abs:.2e}, relative to max(1, |a|) {rel:.2e}, |a| up to {peak:.2}",
        v.name(),
        rows.len()
    );
    (abs, rel, peak)
}

#[test]
fn both_variants_match_onnxruntime_within_1e5_on_plausible_observations() {
    let c = PolicyContract::from_file(&contract_path()).unwrap();
    for (k, v) in HolosomaLoco::ALL.into_iter().enumerate() {
        let rows = plausible_observations(&c, 60, &mut Rng::seeded(0x5eed + k as u64));
        let (abs, _, _) = parity(v, &rows, "plausible");
        assert!(abs <= 1e-5, "{}: {abs:e}", v.name());
    }
}

#[test]
fn both_variants_match_onnxruntime_within_2e5_relative_on_arbitrary_inputs() {
    // Uniform [-2, 2] inputs are far outside FastSAC's normaliser (std down to 0.041, so normalised inputs reach
    // ~50) and its tanh output is scaled by up to 12.8: f32 rounding (different summation orders, our and MLAS's
    // exp approximations) grows with the output, hence relative, and measured at 1.0e-5 here.
    for (k, v) in HolosomaLoco::ALL.into_iter().enumerate() {
        let mut rng = Rng::seeded(k as u64);
        let rows: Vec<Vec<f64>> = (0..40)
            .map(|_| {
                (0..100)
                    .map(|_| rng.next(-2.0, 2.0) as f32 as f64)
                    .collect()
            })
            .collect();
        let (_, rel, _) = parity(v, &rows, "uniform");
        assert!(rel <= 2e-5, "{}: {rel:e}", v.name());
    }
}

/// (command, steps): standing, walking, stopping, a command below the stand threshold, turning.
const SCHEDULE: &[([f64; 3], usize)] = &[
    ([0.0, 0.0, 0.0], 3),
    ([0.5, 0.0, 0.0], 8),
    ([0.0, 0.0, 0.0], 3),
    ([0.2, -0.3, 0.4], 60),
    ([0.005, 0.0, 0.0], 2),
    ([0.0, 0.0, 0.3], 4),
];

#[test]
fn the_observation_builder_matches_the_packages_own_observation_and_phase_code() {
    let c = PolicyContract::from_file(&contract_path()).unwrap();
    let mut b = ObservationBuilder::new(&c);
    b.reset();
    let mut rng = Rng::seeded(12345);
    let mut states = Vec::new();
    let mut ours = Vec::new();
    let mut phases = Vec::new();
    for &(cmd, steps) in SCHEDULE {
        for _ in 0..steps {
            // A tilted, turning robot with joints spread around the default pose.
            let mut quat = [
                1.0,
                rng.next(-0.15, 0.15),
                rng.next(-0.15, 0.15),
                rng.next(-1.0, 1.0),
            ];
            let n = quat.iter().map(|v| v * v).sum::<f64>().sqrt();
            quat.iter_mut().for_each(|v| *v /= n);
            let quat = quat.map(|v| v as f32);
            let gyro: [f32; 3] = std::array::from_fn(|_| rng.next(-2.0, 2.0) as f32);
            let q: [f32; N] =
                std::array::from_fn(|i| (c.default_q[i] as f64 + rng.next(-0.5, 0.5)) as f32);
            let dq: [f32; N] = std::array::from_fn(|_| rng.next(-6.0, 6.0) as f32);
            let last: Vec<f32> = (0..N).map(|_| rng.next(-3.0, 3.0) as f32).collect();
            let cmd32 = cmd.map(|v| v as f32);
            let input = ObservationInput {
                base_ang_vel: gyro,
                projected_gravity: projected_gravity(quat),
                imu_quat: quat,
                root_quat: quat,
                q,
                dq,
                velocity_command: cmd32,
                ..ObservationInput::default()
            };
            let mut obs = vec![0.0f32; b.dim()];
            b.build(&input, &last, &mut obs);
            ours.push(obs);
            phases.push(b.leg_phase());
            let mut row: Vec<f64> = quat.iter().map(|&v| v as f64).collect();
            row.extend(gyro.iter().map(|&v| v as f64));
            row.extend(q.iter().map(|&v| v as f64));
            row.extend(dq.iter().map(|&v| v as f64));
            row.extend(cmd32.iter().map(|&v| v as f64));
            row.extend(last.iter().map(|&v| v as f64));
            states.push(row);
        }
    }
    let dir = common::cache_dir("holosoma_obs");
    let (inp, out) = (dir.join("states.csv"), dir.join("obs.csv"));
    write_rows(&inp, &states);
    reference(&[
        "obs".as_ref(),
        "--in".as_ref(),
        inp.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
    ]);
    let theirs = read_rows(&out);
    assert_eq!(theirs.len(), ours.len());
    let names = [
        ("actions", 29),
        ("base_ang_vel", 3),
        ("command_ang_vel", 1),
        ("command_lin_vel", 2),
        ("cos_phase", 2),
        ("dof_pos", 29),
        ("dof_vel", 29),
        ("projected_gravity", 3),
        ("sin_phase", 2),
    ];
    let term_of = |j: usize| {
        let mut off = 0;
        for (n, d) in names {
            if j < off + d {
                return n;
            }
            off += d;
        }
        "?"
    };
    let mut worst = (0.0f64, 0, 0);
    for (k, (a, t)) in ours.iter().zip(&theirs).enumerate() {
        assert_eq!(t.len(), 102, "100 observations + the two phases");
        for j in 0..100 {
            let e = (f64::from(a[j]) - t[j]).abs();
            if e > worst.0 {
                worst = (e, k, j);
            }
        }
        for leg in 0..2 {
            assert!(
                (phases[k][leg] - t[100 + leg]).abs() < 1e-12,
                "step {k}: leg {leg} phase {} vs holosoma {}",
                phases[k][leg],
                t[100 + leg]
            );
        }
    }
    println!(
        "max |ours − holosoma| over {} steps × 100: {:.2e} (step {}, {})",
        ours.len(),
        worst.0,
        worst.1,
        term_of(worst.2)
    );
    // f32 rounding of f64 products (dof_vel × 0.05, q − default) is the only difference.
    assert!(
        worst.0 <= 2e-6,
        "step {}: {} differs by {:e}",
        worst.1,
        term_of(worst.2),
        worst.0
    );
    // The facts the contract encodes, seen in the package's output: standing holds both phases at π …
    for (k, t) in theirs.iter().take(3).enumerate() {
        assert_eq!(
            (t[100], t[101]),
            (std::f64::consts::PI, std::f64::consts::PI),
            "step {k}"
        );
    }
    // … and the first walking step restarts the legs at (0, π); the next advances by 2π/50.
    assert_eq!(
        (theirs[3][100], theirs[3][101]),
        (0.0, std::f64::consts::PI)
    );
    assert!((theirs[4][100] - std::f64::consts::TAU / 50.0).abs() < 1e-12);
}
