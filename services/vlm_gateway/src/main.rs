//! `vlm_gateway`: the planner's gateway process. `serve` is the process the supervisor runs (the
//! bus side: VlmRequest in, validated VlmReply out); the other subcommands check a server, ask for
//! one decision, or serve a protocol-faithful test server for demos.
//!
//! The supervisor passes `--root R` before the subcommand (`vlm_gateway --root R serve ...`), so
//! `--root` is a global option.

use std::io::Write as _;
use std::path::PathBuf;

use anyhow::{bail, Context as _, Result};
use clap::{Parser, Subcommand};
use ipc_schemas::source;
use kino_bus::Bus;
use kino_keyframes::library::Library;
use kino_vlm_gateway::serve::{ServeOptions, Server};
use kino_vlm_gateway::testserver::{MockConfig, MockServer, Policy, Protocol};
use kino_vlm_gateway::{
    BlockingGateway, Gateway, GatewayConfig, KeyframeInfo, PlannerContext, PlannerRequest,
};

#[derive(Parser)]
#[command(
    name = "vlm_gateway",
    about = "KINO planner gateway to Ollama / OpenAI-compatible VLM servers"
)]
struct Cli {
    /// Bus root (`serve`): services are `kino/<root>/...`.
    #[arg(long, global = true, default_value = "g1")]
    root: String,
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
    /// Serve planner requests on the bus: self-test the server, report ready, then answer
    /// every VlmRequest with a validated VlmReply until SIGINT/SIGTERM.
    Serve {
        #[command(flatten)]
        target: Target,
        /// Keyframe library (TOML file or directory) whose names and descriptions the model
        /// chooses from; default: the embedded G1 library. `--keyframes`/`--keyframe` replace it.
        #[arg(long)]
        library: Option<PathBuf>,
        /// Skip the start-up self-test (a server known to be up; every reply is still validated).
        #[arg(long)]
        no_self_test: bool,
    },
    /// Serve a protocol-faithful test server on 127.0.0.1 until killed.
    Mock {
        #[arg(long, value_enum, default_value_t = Protocol::Ollama)]
        protocol: Protocol,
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

/// The names and descriptions the model chooses from: explicit `--keyframes`/`--keyframe`, else the
/// library file, else the embedded G1 library.
fn serve_keyframes(
    explicit: Vec<KeyframeInfo>,
    library: Option<&PathBuf>,
) -> Result<Vec<KeyframeInfo>> {
    if !explicit.is_empty() {
        return Ok(explicit);
    }
    let lib = match library {
        Some(p) => {
            Library::load(p).with_context(|| format!("loading keyframe library {}", p.display()))?
        }
        None => Library::embedded_g1(),
    };
    let keyframes: Vec<KeyframeInfo> = lib
        .entries
        .iter()
        .map(|k| KeyframeInfo::new(k.name.clone(), k.description.clone()))
        .collect();
    if keyframes.is_empty() {
        bail!("the keyframe library is empty: nothing for the model to choose from");
    }
    Ok(keyframes)
}

fn serve(root: &str, target: &Target, library: Option<&PathBuf>, no_self_test: bool) -> Result<()> {
    let stop = kino_rt::signals::install_stop_handlers();
    let (config, explicit) = load_target(target)?;
    let keyframes = serve_keyframes(explicit, library)?;
    let gateway = Gateway::new(config, &keyframes).context("configuring the gateway")?;
    let bus = Bus::new(root, "vlm_gateway", source::VLM_GATEWAY)?;
    let mut server = Server::new(&bus, gateway, ServeOptions::default())?;
    if no_self_test {
        eprintln!("vlm_gateway[{root}]: self-test not run (--no-self-test)");
    } else {
        let report = server
            .self_test()
            .context("start-up self-test of the VLM server")?;
        eprintln!(
            "vlm_gateway[{root}]: self-test passed: preloaded={} schema_enforced={} wall={:?}",
            report.preloaded,
            report.schema_enforced(),
            report.timing.wall
        );
    }
    let backend = &server.gateway().config().backend;
    println!(
        "ready: root={root} backend={} model={} keyframes={}",
        backend.url(),
        backend.model(),
        keyframes.len()
    );
    std::io::stdout().flush()?;
    let stats = server.run(stop);
    eprintln!(
        "vlm_gateway[{root}]: stopped: {} requests, {} ok, {} failed, {} refused busy, {} with an image",
        stats.requests, stats.ok, stats.failed, stats.rejected_busy, stats.with_image
    );
    Ok(())
}

fn main() -> Result<()> {
    tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::from_default_env())
        .with_writer(std::io::stderr)
        .init();
    let cli = Cli::parse();
    match cli.command {
        Command::Serve {
            target,
            library,
            no_self_test,
        } => serve(&cli.root, &target, library.as_ref(), no_self_test)?,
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
        Command::Mock { protocol, sequence } => {
            let policy = if sequence.is_empty() {
                Policy::FirstKeyframe
            } else {
                Policy::sequence(sequence.iter().map(|s| match s.split_once(':') {
                    Some((name, flag)) => (name.to_string(), flag == "object"),
                    None => (s.clone(), false),
                }))
            };
            let server = MockServer::start(MockConfig::new(protocol, policy))?;
            println!("{}", server.planner_spec("mock-model"));
            loop {
                std::thread::park();
            }
        }
    }
    Ok(())
}
