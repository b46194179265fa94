//! `vlm_gateway`: the planner's gateway process. The bus side is wired by the executive's
//! owner; these subcommands check a server, ask for one decision, benchmark, or serve a
//! protocol-faithful test server for demos.

use std::path::PathBuf;

use anyhow::{bail, Context as _, Result};
use clap::{Parser, Subcommand, ValueEnum};
use kino_vlm_gateway::bench::{bench_overhead, BenchConfig};
use kino_vlm_gateway::testserver::{MockConfig, MockServer, Policy, Protocol};
use kino_vlm_gateway::{
    BlockingGateway, GatewayConfig, ImageCompression, KeyframeInfo, PlannerContext, PlannerRequest,
};

#[derive(Parser)]
#[command(
    name = "vlm_gateway",
    about = "KINO planner gateway to Ollama / OpenAI-compatible VLM servers"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(clap::Args)]
struct Target {
    /// `ollama:URL#MODEL`, `openai:URL#MODEL`, `openai+vllm:URL#MODEL` or `openai+llamacpp:URL#MODEL`.
    #[arg(long)]
    planner: Option<String>,
    /// A TOML gateway config (timeouts, options, backend); `--planner` replaces its backend.
    #[arg(long)]
    config: Option<PathBuf>,
    /// A JSON file: `[{"name": ..., "description": ...}, ...]`.
    #[arg(long)]
    keyframes: Option<PathBuf>,
    /// A keyframe as `NAME=DESCRIPTION` (repeatable; added after `--keyframes`).
    #[arg(long = "keyframe")]
    keyframe: Vec<String>,
}

#[derive(Clone, Copy, ValueEnum)]
enum ProtocolArg {
    Ollama,
    Openai,
}

impl From<ProtocolArg> for Protocol {
    fn from(p: ProtocolArg) -> Protocol {
        match p {
            ProtocolArg::Ollama => Protocol::Ollama,
            ProtocolArg::Openai => Protocol::OpenAi,
        }
    }
}

#[derive(Subcommand)]
enum Command {
    /// Run the start-up self-test against the configured server.
    SelfTest {
        #[command(flatten)]
        target: Target,
    },
    /// Ask for one decision (text only) and print it as JSON.
    Choose {
        #[command(flatten)]
        target: Target,
        #[arg(long)]
        instruction: String,
        /// The planner context as JSON (default: the first step).
        #[arg(long)]
        context_json: Option<String>,
    },
    /// Measure the gateway's own overhead per request against a loopback test server.
    Bench {
        #[arg(long, default_value_t = 1000)]
        requests: usize,
        #[arg(long, default_value_t = 320)]
        width: u32,
        #[arg(long, default_value_t = 240)]
        height: u32,
        #[arg(long, default_value_t = 24)]
        keyframes: usize,
        #[arg(long, value_enum, default_value_t = ProtocolArg::Ollama)]
        protocol: ProtocolArg,
        /// PNG compression: none, fastest, fast, balanced.
        #[arg(long, default_value = "none")]
        compression: String,
        /// Print the report as JSON.
        #[arg(long)]
        json: bool,
    },
    /// Serve a protocol-faithful test server on 127.0.0.1 until killed.
    Mock {
        #[arg(long, value_enum, default_value_t = ProtocolArg::Ollama)]
        protocol: ProtocolArg,
        /// Keyframes to walk through, `name` or `name:object` (advances on success).
        #[arg(long, value_delimiter = ',')]
        sequence: Vec<String>,
    },
}

fn load_target(t: &Target) -> Result<(GatewayConfig, Vec<KeyframeInfo>)> {
    let mut config = match &t.config {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("reading {}", path.display()))?;
            toml::from_str::<GatewayConfig>(&text)
                .with_context(|| format!("parsing {}", path.display()))?
        }
        None => match &t.planner {
            Some(spec) => GatewayConfig::from_planner_spec(spec)?,
            None => bail!("give --planner or --config"),
        },
    };
    if let (Some(_), Some(spec)) = (&t.config, &t.planner) {
        config.backend = spec.parse()?;
    }
    let mut keyframes: Vec<KeyframeInfo> = match &t.keyframes {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("reading {}", path.display()))?;
            serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))?
        }
        None => Vec::new(),
    };
    for k in &t.keyframe {
        let (name, description) = k.split_once('=').unwrap_or((k.as_str(), ""));
        keyframes.push(KeyframeInfo::new(name, description));
    }
    Ok((config, keyframes))
}

fn main() -> Result<()> {
    tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::from_default_env())
        .with_writer(std::io::stderr)
        .init();
    match Cli::parse().command {
        Command::SelfTest { target } => {
            let (config, keyframes) = load_target(&target)?;
            let gw = BlockingGateway::new(config, &keyframes)?;
            let report = gw.self_test()?;
            println!(
                "ready: preloaded={} schema_enforced={} provocation={:?} wall={:?}",
                report.preloaded,
                report.schema_enforced(),
                report.provocation,
                report.timing.wall
            );
        }
        Command::Choose {
            target,
            instruction,
            context_json,
        } => {
            let (config, keyframes) = load_target(&target)?;
            let context: PlannerContext = match context_json {
                Some(j) => serde_json::from_str(&j).context("parsing --context-json")?,
                None => PlannerContext::default(),
            };
            let gw = BlockingGateway::new(config, &keyframes)?;
            let (choice, timing) = gw.choose(&PlannerRequest {
                instruction,
                context,
                image: None,
            })?;
            println!(
                "{}",
                serde_json::json!({"choice": choice, "timing": timing})
            );
        }
        Command::Bench {
            requests,
            width,
            height,
            keyframes,
            protocol,
            compression,
            json,
        } => {
            let compression: ImageCompression =
                serde_json::from_value(serde_json::Value::String(compression))
                    .context("--compression must be none, fastest, fast or balanced")?;
            let cfg = BenchConfig {
                requests,
                image_width: width,
                image_height: height,
                keyframes,
                protocol: protocol.into(),
                compression,
                ..BenchConfig::default()
            };
            let report = bench_overhead(&cfg)?;
            if json {
                println!("{}", serde_json::to_string_pretty(&report)?);
            } else {
                print!("{report}");
            }
        }
        Command::Mock { protocol, sequence } => {
            let policy = if sequence.is_empty() {
                Policy::FirstKeyframe
            } else {
                Policy::sequence(sequence.iter().map(|s| match s.split_once(':') {
                    Some((name, flag)) => (name.to_string(), flag == "object"),
                    None => (s.clone(), false),
                }))
            };
            let server = MockServer::start(MockConfig::new(protocol.into(), policy))?;
            println!("{}", server.planner_spec("mock-model"));
            loop {
                std::thread::park();
            }
        }
    }
    Ok(())
}
