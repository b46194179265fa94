//! `kino bench planner`, gateway half (moved from `kino_vlm_gateway`): the gateway's own cost per request — request build
//! (prompt, PNG + base64 image encoding, JSON) and reply parsing + validation — measured on real
//! requests to a loopback `kino_vlm_gateway::testserver` that answers at once, so the model's
//! time is zero and the network is loopback. Round trips are reported separately.

use std::fmt;
use std::time::Duration;

use serde::{Deserialize, Serialize};

use kino_vlm_gateway::config::{Backend, GatewayConfig, ImageCompression};
use kino_vlm_gateway::gateway::{BlockingGateway, GatewayError, VlmTiming};
use kino_vlm_gateway::library::KeyframeInfo;
use kino_vlm_gateway::request::{GoalErrors, PlannerContext, PlannerRequest, Pose2, RgbImage};
use kino_vlm_gateway::testserver::{MockConfig, MockServer, Policy, Protocol};

use crate::stats::Spread;

/// What to measure.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BenchConfig {
    pub requests: usize,
    /// Requests before measuring (connection setup, allocator warm-up).
    pub warmup: usize,
    pub image_width: u32,
    pub image_height: u32,
    /// Size of the synthetic keyframe library.
    pub keyframes: usize,
    pub protocol: Protocol,
    pub compression: ImageCompression,
}

impl Default for BenchConfig {
    fn default() -> Self {
        BenchConfig {
            requests: 1000,
            warmup: 20,
            image_width: 320,
            image_height: 240,
            keyframes: 24,
            protocol: Protocol::Ollama,
            compression: ImageCompression::default(),
        }
    }
}

/// Order statistics of a set of durations, µs.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Percentiles {
    pub p50_us: f64,
    pub p99_us: f64,
    pub max_us: f64,
}

impl Percentiles {
    /// Through the benchmarks' one percentile helper; all zero for an empty set.
    pub fn of(samples: &[Duration]) -> Percentiles {
        let mut us: Vec<f64> = samples.iter().map(|d| d.as_secs_f64() * 1e6).collect();
        let s = Spread::of(&mut us);
        Percentiles {
            p50_us: s.p50,
            p99_us: s.p99,
            max_us: s.max,
        }
    }
}

/// The measured costs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BenchReport {
    pub requests: usize,
    pub protocol: String,
    pub image_width: u32,
    pub image_height: u32,
    pub keyframes: usize,
    pub request_bytes: usize,
    /// Build + validation: the figure the ≤ 1 ms p99 goal is about.
    pub overhead: Percentiles,
    pub image_encode: Percentiles,
    pub validate: Percentiles,
    /// Loopback HTTP round trip including the test server's own request checks (PNG decoding).
    pub round_trip: Percentiles,
}

impl fmt::Display for BenchReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "vlm_gateway overhead: {} requests, {} protocol, {}x{} RGB image, {} keyframes, {} request bytes",
            self.requests, self.protocol, self.image_width, self.image_height, self.keyframes, self.request_bytes
        )?;
        writeln!(f, "{:<28} {:>10} {:>10} {:>10}", "µs", "p50", "p99", "max")?;
        for (name, p) in [
            ("overhead (build+validate)", self.overhead),
            ("  image encode (PNG+b64)", self.image_encode),
            ("  parse + validate", self.validate),
            ("loopback round trip", self.round_trip),
        ] {
            writeln!(
                f,
                "{:<28} {:>10.1} {:>10.1} {:>10.1}",
                name, p.p50_us, p.p99_us, p.max_us
            )?;
        }
        Ok(())
    }
}

/// A camera-like synthetic frame: smooth shading, a few flat regions and sensor noise, so PNG
/// compression sees neither a trivial nor an incompressible image.
pub fn synthetic_image(width: u32, height: u32, seed: u64) -> RgbImage {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
    let mut data = Vec::with_capacity(width as usize * height as usize * 3);
    for y in 0..height {
        for x in 0..width {
            let noise = (rng.next_u32() & 7) as u8;
            let in_box = (x / 40 + y / 30) % 5 == 0;
            let base = if in_box {
                [180u8, 120, 60]
            } else {
                [
                    (x * 255 / width.max(1)) as u8,
                    (y * 255 / height.max(1)) as u8,
                    128,
                ]
            };
            data.extend(base.iter().map(|c| c.saturating_add(noise)));
        }
    }
    RgbImage {
        width,
        height,
        data,
    }
}

fn library(n: usize) -> Vec<KeyframeInfo> {
    (0..n.max(1))
        .map(|i| {
            KeyframeInfo::new(
                format!("keyframe_{i:02}"),
                format!("Synthetic keyframe number {i} for the benchmark."),
            )
        })
        .collect()
}

fn request(image: RgbImage) -> PlannerRequest {
    PlannerRequest {
        instruction: "Pick up the box in front of you and place it on the table to your left."
            .into(),
        context: PlannerContext {
            previous_keyframe: Some("keyframe_03".into()),
            previous_finished: true,
            previous_succeeded: true,
            robot_root: Pose2::new(0.52, -0.11, 0.24),
            robot_root_z: 0.79,
            robot_root_quat: [0.99, 0.0, 0.0, 0.12],
            object: Some([1.2, 0.1, 0.3, 0.0]),
            target_object: Some([0.0, 1.5, 0.75, 0.0]),
            goal_errors: Some(GoalErrors {
                root_m: 0.04,
                joint_rmse_rad: 0.06,
                object_m: Some(0.02),
            }),
            ..Default::default()
        },
        image: Some(image),
    }
}

/// Runs the benchmark against a loopback test server.
pub fn bench_overhead(cfg: &BenchConfig) -> Result<BenchReport, GatewayError> {
    let server = MockServer::start(MockConfig::new(cfg.protocol, Policy::FirstKeyframe))
        .map_err(|e| GatewayError::Runtime(format!("cannot start the benchmark server: {e}")))?;
    let mut config = GatewayConfig::from_planner_spec(&server.planner_spec("bench-model"))?;
    if cfg.protocol == Protocol::OpenAi {
        // The test server requires thinking off, as the real Qwen3-class servers need.
        if let Backend::OpenAi { extras, .. } = &mut config.backend {
            extras.disable_thinking_template_kwarg = true;
        }
    }
    config.image_compression = cfg.compression;
    config.max_retries = 0;
    let keyframes = library(cfg.keyframes);
    let gateway = BlockingGateway::new(config, &keyframes)?;
    let req = request(synthetic_image(
        cfg.image_width,
        cfg.image_height,
        0x6b69_6e6f,
    ));
    let mut timings: Vec<VlmTiming> = Vec::with_capacity(cfg.requests);
    for i in 0..cfg.warmup + cfg.requests {
        let (_, timing) = gateway.choose(&req)?;
        if i >= cfg.warmup {
            timings.push(timing);
        }
    }
    let col =
        |f: fn(&VlmTiming) -> Duration| Percentiles::of(&timings.iter().map(f).collect::<Vec<_>>());
    Ok(BenchReport {
        requests: cfg.requests,
        protocol: format!("{:?}", cfg.protocol).to_lowercase(),
        image_width: cfg.image_width,
        image_height: cfg.image_height,
        keyframes: keyframes.len(),
        request_bytes: timings.first().map(|t| t.request_bytes).unwrap_or(0),
        overhead: col(|t| t.overhead),
        image_encode: col(|t| t.image_encode),
        validate: col(|t| t.validate),
        round_trip: col(|t| t.round_trip),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_synthetic_image_is_deterministic_and_sized() {
        let a = synthetic_image(64, 48, 1);
        assert_eq!(a.data.len(), 64 * 48 * 3);
        assert_eq!(a, synthetic_image(64, 48, 1));
        assert_ne!(a, synthetic_image(64, 48, 2));
    }

    #[test]
    fn a_short_benchmark_reports_consistent_figures_for_both_protocols() {
        for protocol in [Protocol::Ollama, Protocol::OpenAi] {
            let cfg = BenchConfig {
                requests: 20,
                warmup: 2,
                image_width: 64,
                image_height: 48,
                protocol,
                ..Default::default()
            };
            let r = bench_overhead(&cfg).unwrap();
            assert_eq!(r.requests, 20);
            assert!(r.request_bytes > 1000);
            assert!(
                r.overhead.p50_us <= r.overhead.p99_us && r.overhead.p99_us <= r.overhead.max_us
            );
            assert!(r.image_encode.p50_us <= r.overhead.max_us);
            assert!(r.overhead.p50_us > 0.0);
            assert!(r.to_string().contains("overhead (build+validate)"));
            let json = serde_json::to_value(&r).unwrap();
            assert!(json["overhead"]["p99_us"].as_f64().unwrap() > 0.0);
            let back: BenchReport = serde_json::from_value(json).unwrap();
            assert_eq!(back.requests, r.requests);
        }
    }
}
