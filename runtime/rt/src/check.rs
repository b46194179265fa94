//! Real-time readiness of the host (`kino rt check`): one item per setting that decides the control CPU's wake-up
//! latency, each with what was found, a verdict and the fix. The parsers are pure functions of the files' contents
//! (tested on sample contents); [`check_host`] reads this host's `/proc` and `/sys` and calls them. Nothing here
//! changes the host.
//!
//! Facts used (the kernel's `Documentation/admin-guide/kernel-parameters.txt` and `Documentation/timers/no_hz.rst`):
//! `isolcpus=` takes optional flags (`nohz`, `domain`, `managed_irq`) before the CPU list; CPU lists are
//! `a-b,c` with an optional `:used/group` stride; `nohz_full` CPUs are also RCU-offloaded (as `rcu_nocbs=`) by the
//! kernel; `/sys/kernel/realtime` exists (and reads `1`) only on PREEMPT_RT kernels; on PREEMPT_DYNAMIC kernels
//! `/sys/kernel/debug/sched/preempt` lists the modes with the current one in parentheses.

use crate::wake::{measure_wake_latency, LatencySummary, WakeConfig, WakeReport};
use crate::Outcome;
use serde::Serialize;
use std::path::Path;

/// How an item stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    Ok,
    Warn,
    Fail,
    /// The host does not say (file absent or unreadable).
    Unknown,
}

impl Verdict {
    pub fn name(self) -> &'static str {
        match self {
            Verdict::Ok => "ok",
            Verdict::Warn => "warn",
            Verdict::Fail => "fail",
            Verdict::Unknown => "unknown",
        }
    }
}

/// One checked setting.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct CheckItem {
    pub name: String,
    /// What was found, in words.
    pub value: String,
    pub verdict: Verdict,
    /// What to do about it (empty when nothing needs doing).
    pub fix: String,
}

fn item(name: &str, value: impl Into<String>, verdict: Verdict, fix: &str) -> CheckItem {
    CheckItem {
        name: name.into(),
        value: value.into(),
        verdict,
        fix: if verdict == Verdict::Ok {
            String::new()
        } else {
            fix.into()
        },
    }
}

/// Parses a kernel CPU list (`2-3,5`, `0-7:2/4`, `all`; empty, `(null)` or blank: none). `ncpu` bounds `all`.
/// Returns the CPUs sorted and unique, or None when a part does not parse.
pub fn parse_cpu_list(s: &str, ncpu: usize) -> Option<Vec<usize>> {
    let s = s.trim();
    let mut out = Vec::new();
    if s.is_empty() || s == "(null)" {
        return Some(out);
    }
    if s == "all" {
        return Some((0..ncpu).collect());
    }
    for part in s.split(',') {
        let part = part.trim();
        let (range, stride) = match part.split_once(':') {
            Some((r, st)) => {
                let (used, group) = st.split_once('/')?;
                let (used, group) = (used.parse::<usize>().ok()?, group.parse::<usize>().ok()?);
                if group == 0 || used > group {
                    return None;
                }
                (r, Some((used, group)))
            }
            None => (part, None),
        };
        let (a, b) = match range.split_once('-') {
            Some((a, b)) => (a.parse::<usize>().ok()?, b.parse::<usize>().ok()?),
            None => {
                let a = range.parse::<usize>().ok()?;
                (a, a)
            }
        };
        if b < a {
            return None;
        }
        for c in a..=b {
            let take = stride.is_none_or(|(used, group)| (c - a) % group < used);
            if take {
                out.push(c);
            }
        }
    }
    out.sort_unstable();
    out.dedup();
    Some(out)
}

/// Writes a CPU set back as a kernel CPU list (`0-2,5`).
pub fn format_cpu_list(cpus: &[usize]) -> String {
    let mut parts: Vec<String> = Vec::new();
    let mut i = 0;
    while i < cpus.len() {
        let mut j = i;
        while j + 1 < cpus.len() && cpus[j + 1] == cpus[j] + 1 {
            j += 1;
        }
        parts.push(if i == j {
            cpus[i].to_string()
        } else {
            format!("{}-{}", cpus[i], cpus[j])
        });
        i = j + 1;
    }
    parts.join(",")
}

/// The kernel's own parameters of a `/proc/cmdline` (everything after a lone `--` goes to init): the value of
/// the last `key=` (the kernel lets a later one win), or `Some("")` for a bare `key`.
pub fn cmdline_param<'a>(cmdline: &'a str, key: &str) -> Option<&'a str> {
    let mut found = None;
    for tok in cmdline.split_whitespace() {
        if tok == "--" {
            break;
        }
        match tok.split_once('=') {
            Some((k, v)) if k == key => found = Some(v),
            None if tok == key => found = Some(""),
            _ => {}
        }
    }
    found
}

/// The CPU list of an `isolcpus=` value, without its flags (`nohz`, `domain`, `managed_irq`).
pub fn isolcpus_list(value: &str, ncpu: usize) -> Option<Vec<usize>> {
    let cpus: Vec<&str> = value
        .split(',')
        .filter(|t| !matches!(*t, "nohz" | "domain" | "managed_irq"))
        .collect();
    parse_cpu_list(&cpus.join(","), ncpu)
}

/// The preemption model the kernel reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Preemption {
    /// PREEMPT_RT.
    Rt,
    /// Fully preemptible, not RT (`PREEMPT`, or PREEMPT_DYNAMIC in `full` / `lazy` mode).
    Full,
    /// Voluntary or no forced preemption.
    Voluntary,
    /// PREEMPT_DYNAMIC with the current mode unreadable.
    DynamicUnknown,
}

/// The current mode of `/sys/kernel/debug/sched/preempt` (`none voluntary (full) lazy` → `full`).
pub fn dynamic_preempt_mode(s: &str) -> Option<&str> {
    s.split_whitespace()
        .find_map(|t| t.strip_prefix('(').and_then(|t| t.strip_suffix(')')))
}

/// Classifies the kernel from `/sys/kernel/realtime`, `uname -v`, the dynamic mode file and `preempt=` of the
/// command line (the boot-time mode of a PREEMPT_DYNAMIC kernel).
pub fn classify_preemption(
    realtime: Option<&str>,
    uname_version: &str,
    dynamic_mode: Option<&str>,
    cmdline_preempt: Option<&str>,
) -> Preemption {
    if realtime.is_some_and(|r| r.trim() == "1") {
        return Preemption::Rt;
    }
    let toks: Vec<&str> = uname_version.split_whitespace().collect();
    // "PREEMPT_RT" (6.x) or "PREEMPT RT" (older RT kernels, NVIDIA's L4T RT kernel).
    let rt =
        toks.windows(2).any(|w| w[0] == "PREEMPT" && w[1] == "RT") || toks.contains(&"PREEMPT_RT");
    if rt {
        return Preemption::Rt;
    }
    let mode_of = |m: &str| match m {
        "full" | "lazy" => Some(Preemption::Full),
        "none" | "voluntary" => Some(Preemption::Voluntary),
        _ => None,
    };
    if toks.contains(&"PREEMPT_DYNAMIC") {
        return dynamic_mode
            .and_then(dynamic_preempt_mode)
            .or(cmdline_preempt)
            .and_then(mode_of)
            .unwrap_or(Preemption::DynamicUnknown);
    }
    if toks.contains(&"PREEMPT") {
        Preemption::Full
    } else {
        Preemption::Voluntary
    }
}

const FIX_RT: &str =
    "boot a PREEMPT_RT kernel (docs/G1_BRINGUP.md, section 8); `uname -v` then says \
                      PREEMPT_RT and /sys/kernel/realtime reads 1";

/// The preemption item.
pub fn preemption_item(p: Preemption, uname_version: &str) -> CheckItem {
    let v = |what: &str| format!("{what} (uname -v: {})", uname_version.trim());
    match p {
        Preemption::Rt => item("kernel preemption", v("PREEMPT_RT"), Verdict::Ok, ""),
        Preemption::Full => item(
            "kernel preemption",
            v("fully preemptible, not PREEMPT_RT"),
            Verdict::Warn,
            FIX_RT,
        ),
        Preemption::DynamicUnknown => item(
            "kernel preemption",
            v("PREEMPT_DYNAMIC, current mode unreadable (/sys/kernel/debug/sched/preempt needs root)"),
            Verdict::Warn,
            FIX_RT,
        ),
        Preemption::Voluntary => item(
            "kernel preemption",
            v("voluntary or no forced preemption"),
            Verdict::Fail,
            FIX_RT,
        ),
    }
}

/// `isolcpus`, `nohz_full` and `rcu_nocbs` for `cpu`: the command line, and what the kernel applied
/// (`/sys/devices/system/cpu/isolated`, `…/nohz_full`; None when the file is absent).
pub fn isolation_items(
    cpu: usize,
    ncpu: usize,
    cmdline: &str,
    sys_isolated: Option<&str>,
    sys_nohz_full: Option<&str>,
) -> Vec<CheckItem> {
    let list = |o: Option<&str>| o.and_then(|s| parse_cpu_list(s, ncpu));
    let isol_cmd = cmdline_param(cmdline, "isolcpus").and_then(|v| isolcpus_list(v, ncpu));
    let isolated = list(sys_isolated).or(isol_cmd.clone());
    let nohz = list(sys_nohz_full).or_else(|| list(cmdline_param(cmdline, "nohz_full")));
    let nocb = list(cmdline_param(cmdline, "rcu_nocbs"));
    let desc = |name: &str, set: &Option<Vec<usize>>| match set {
        Some(s) if s.is_empty() => format!("{name}: none"),
        Some(s) => format!("{name}: {}", format_cpu_list(s)),
        None => format!("{name}: not set"),
    };
    let has = |set: &Option<Vec<usize>>| set.as_ref().is_some_and(|s| s.contains(&cpu));
    let verdict = |ok: bool| if ok { Verdict::Ok } else { Verdict::Warn };
    let fix = |param: &str| {
        format!(
            "add {param}={cpu} (the control CPU; with its SMT sibling if it has one) to the kernel command line \
             and reboot"
        )
    };
    let nocb_ok = has(&nocb) || has(&nohz);
    vec![
        item(
            "isolcpus",
            format!("cpu {cpu}: {}", desc("isolated", &isolated)),
            verdict(has(&isolated)),
            &fix("isolcpus"),
        ),
        item(
            "nohz_full",
            format!("cpu {cpu}: {}", desc("nohz_full", &nohz)),
            verdict(has(&nohz)),
            &fix("nohz_full"),
        ),
        item(
            "rcu_nocbs",
            format!(
                "cpu {cpu}: {}{}",
                desc("rcu_nocbs", &nocb),
                if !has(&nocb) && has(&nohz) {
                    " (offloaded through nohz_full)"
                } else {
                    ""
                }
            ),
            verdict(nocb_ok),
            &fix("rcu_nocbs"),
        ),
    ]
}

/// RT throttling from `/proc/sys/kernel/sched_rt_runtime_us` (and the period).
pub fn rt_throttling_item(runtime_us: Option<&str>, period_us: Option<&str>) -> CheckItem {
    const NAME: &str = "rt throttling";
    let Some(rt) = runtime_us.and_then(|s| s.trim().parse::<i64>().ok()) else {
        return item(
            NAME,
            "/proc/sys/kernel/sched_rt_runtime_us unreadable",
            Verdict::Unknown,
            "",
        );
    };
    let period = period_us
        .and_then(|s| s.trim().parse::<i64>().ok())
        .unwrap_or(1_000_000);
    let fix = "sysctl -w kernel.sched_rt_runtime_us=-1 (persist in /etc/sysctl.d/); the loop sleeps every \
               period, so throttling can only ever stop it, never protect it";
    if rt < 0 {
        item(NAME, "off (sched_rt_runtime_us = -1)", Verdict::Ok, "")
    } else {
        let share = 100.0 * rt as f64 / period as f64;
        let verdict = if share >= 90.0 {
            Verdict::Warn
        } else {
            Verdict::Fail
        };
        item(
            NAME,
            format!(
                "on: real-time threads get {rt} µs of every {period} µs ({share:.0} %), then the CPU is taken away"
            ),
            verdict,
            fix,
        )
    }
}

/// CPU frequency scaling of `cpu` (`…/cpufreq/scaling_governor`, min and max frequency). No cpufreq directory
/// (a VM, or a fixed clock) is unknown.
pub fn governor_item(
    cpu: usize,
    governor: Option<&str>,
    min_khz: Option<&str>,
    max_khz: Option<&str>,
) -> CheckItem {
    const NAME: &str = "cpu frequency governor";
    let fix = "echo performance | sudo tee /sys/devices/system/cpu/cpu*/cpufreq/scaling_governor (on a Jetson: \
               sudo jetson_clocks, after selecting the power mode with nvpmodel)";
    let Some(g) = governor.map(str::trim) else {
        return item(
            NAME,
            format!("cpu {cpu}: no cpufreq interface (virtual machine or fixed clock)"),
            Verdict::Unknown,
            "on real hardware, load the cpufreq driver and set the performance governor",
        );
    };
    let (min, max) = (
        min_khz.and_then(|s| s.trim().parse::<u64>().ok()),
        max_khz.and_then(|s| s.trim().parse::<u64>().ok()),
    );
    let pinned = matches!((min, max), (Some(a), Some(b)) if a == b);
    let value = match (min, max) {
        (Some(a), Some(b)) => format!("cpu {cpu}: {g}, {a}–{b} kHz"),
        _ => format!("cpu {cpu}: {g}"),
    };
    let ok = g == "performance" || pinned;
    item(
        NAME,
        value,
        if ok { Verdict::Ok } else { Verdict::Warn },
        fix,
    )
}

/// IRQs that may fire on `cpu`: `(irq, affinity list)` pairs from `/proc/irq/*/effective_affinity_list` (or
/// `smp_affinity_list`). None when `/proc/irq` was unreadable.
pub fn irq_item(cpu: usize, ncpu: usize, irqs: Option<&[(u32, String)]>) -> CheckItem {
    const NAME: &str = "irq affinity";
    let Some(irqs) = irqs else {
        return item(NAME, "/proc/irq unreadable", Verdict::Unknown, "");
    };
    let on: Vec<u32> = irqs
        .iter()
        .filter(|(_, l)| parse_cpu_list(l, ncpu).is_some_and(|s| s.contains(&cpu)))
        .map(|(n, _)| *n)
        .collect();
    let fix = format!(
        "boot with irqaffinity=<the other CPUs> and set /proc/irq/*/smp_affinity_list to exclude cpu {cpu} \
         (irqbalance off, or IRQBALANCE_BANNED_CPULIST={cpu})"
    );
    if on.is_empty() {
        item(
            NAME,
            format!("none of {} IRQs may fire on cpu {cpu}", irqs.len()),
            Verdict::Ok,
            "",
        )
    } else {
        let shown: Vec<String> = on.iter().take(12).map(u32::to_string).collect();
        item(
            NAME,
            format!(
                "{} of {} IRQs may fire on cpu {cpu} ({}{})",
                on.len(),
                irqs.len(),
                shown.join(" "),
                if on.len() > shown.len() { " …" } else { "" }
            ),
            Verdict::Warn,
            &fix,
        )
    }
}

/// The soft RLIMIT_MEMLOCK (None: unlimited) and whether the process holds CAP_IPC_LOCK (which lifts it).
pub fn memlock_item(limit_bytes: Option<u64>, cap_ipc_lock: bool) -> CheckItem {
    const NAME: &str = "memlock limit";
    let fix = "LimitMEMLOCK=infinity in the systemd unit (tools/systemd/kino-control.service has it), or \
               `<user> - memlock unlimited` in /etc/security/limits.d/ for interactive runs";
    match (limit_bytes, cap_ipc_lock) {
        (None, _) => item(NAME, "unlimited", Verdict::Ok, ""),
        (Some(b), true) => item(
            NAME,
            format!("{} KiB, lifted by CAP_IPC_LOCK", b / 1024),
            Verdict::Ok,
            "",
        ),
        (Some(b), false) => item(
            NAME,
            format!(
                "{} KiB: mlockall(MCL_CURRENT | MCL_FUTURE) of the control process fails",
                b / 1024
            ),
            Verdict::Fail,
            fix,
        ),
    }
}

/// Permission to use SCHED_FIFO: the soft RLIMIT_RTPRIO (None: unlimited) or CAP_SYS_NICE.
pub fn rtprio_item(limit: Option<u64>, cap_sys_nice: bool, wanted: i32) -> CheckItem {
    const NAME: &str = "sched_fifo permission";
    let fix = "LimitRTPRIO=90 and CPUSchedulingPolicy=fifo in the systemd unit, or `<user> - rtprio 90` in \
               /etc/security/limits.d/";
    let ok = cap_sys_nice || limit.is_none_or(|l| l >= wanted as u64);
    let value = match (limit, cap_sys_nice) {
        (_, true) => "CAP_SYS_NICE".to_string(),
        (None, false) => "RLIMIT_RTPRIO unlimited".to_string(),
        (Some(l), false) => format!("RLIMIT_RTPRIO {l} (priority {wanted} wanted)"),
    };
    item(
        NAME,
        value,
        if ok { Verdict::Ok } else { Verdict::Fail },
        fix,
    )
}

/// SMT siblings of `cpu` (`topology/thread_siblings_list`): a sibling that is not isolated too shares the
/// core's pipeline and caches with whatever runs on it.
pub fn smt_item(cpu: usize, ncpu: usize, siblings: Option<&str>, isolated: &[usize]) -> CheckItem {
    const NAME: &str = "smt siblings";
    let Some(sib) = siblings.and_then(|s| parse_cpu_list(s, ncpu)) else {
        return item(
            NAME,
            format!("cpu {cpu}: topology/thread_siblings_list unreadable"),
            Verdict::Unknown,
            "",
        );
    };
    let others: Vec<usize> = sib.into_iter().filter(|&c| c != cpu).collect();
    if others.is_empty() {
        return item(
            NAME,
            format!("cpu {cpu} has no SMT sibling"),
            Verdict::Ok,
            "",
        );
    }
    let exposed: Vec<usize> = others
        .iter()
        .copied()
        .filter(|c| !isolated.contains(c))
        .collect();
    let value = format!(
        "cpu {cpu} shares its core with cpu {}",
        format_cpu_list(&others)
    );
    if exposed.is_empty() {
        item(NAME, format!("{value} (isolated too)"), Verdict::Ok, "")
    } else {
        item(
            NAME,
            value,
            Verdict::Warn,
            &format!(
                "isolate the sibling as well (isolcpus={},{}) or boot with nosmt",
                cpu,
                format_cpu_list(&exposed)
            ),
        )
    }
}

/// Swap from `/proc/swaps` (header line, then one line per active area).
pub fn swap_item(proc_swaps: Option<&str>) -> CheckItem {
    const NAME: &str = "swap";
    let Some(s) = proc_swaps else {
        return item(NAME, "/proc/swaps unreadable", Verdict::Unknown, "");
    };
    let areas: Vec<&str> = s
        .lines()
        .skip(1)
        .filter_map(|l| l.split_whitespace().next())
        .collect();
    if areas.is_empty() {
        item(NAME, "off", Verdict::Ok, "")
    } else {
        item(
            NAME,
            format!("on: {}", areas.join(", ")),
            Verdict::Warn,
            "swapoff -a and remove the swap entries from /etc/fstab (the locked control process is immune; the \
             bridge and services beside it are not)",
        )
    }
}

/// Reads a file of this host, None when absent or unreadable.
fn read(path: impl AsRef<Path>) -> Option<String> {
    std::fs::read_to_string(path).ok()
}

fn uname_version() -> String {
    // SAFETY: utsname is plain data that uname fills; the fields are NUL-terminated C strings.
    unsafe {
        let mut u: libc::utsname = core::mem::zeroed();
        if libc::uname(&mut u) != 0 {
            return String::new();
        }
        std::ffi::CStr::from_ptr(u.version.as_ptr())
            .to_string_lossy()
            .into_owned()
    }
}

/// The soft limit of a resource (None: unlimited).
fn soft_limit(resource: libc::__rlimit_resource_t) -> Option<u64> {
    let mut r = libc::rlimit {
        rlim_cur: 0,
        rlim_max: 0,
    };
    // SAFETY: getrlimit writes the rlimit we pass.
    let rc = unsafe { libc::getrlimit(resource, &mut r) };
    (rc == 0 && r.rlim_cur != libc::RLIM_INFINITY).then_some(r.rlim_cur)
}

/// Whether capability bit `cap` is in the `CapEff:` line of a `/proc/<pid>/status`.
pub fn has_capability(proc_status: &str, cap: u32) -> bool {
    proc_status
        .lines()
        .find_map(|l| l.strip_prefix("CapEff:"))
        .and_then(|h| u64::from_str_radix(h.trim(), 16).ok())
        .is_some_and(|mask| mask & (1u64 << cap) != 0)
}

const CAP_IPC_LOCK: u32 = 14;
const CAP_SYS_NICE: u32 = 23;

fn irq_affinities() -> Option<Vec<(u32, String)>> {
    let mut out = Vec::new();
    for e in std::fs::read_dir("/proc/irq").ok()?.flatten() {
        let Some(n) = e.file_name().to_str().and_then(|s| s.parse::<u32>().ok()) else {
            continue;
        };
        let p = e.path();
        // The effective affinity is where the interrupt is routed now; the requested one is a superset of it.
        if let Some(l) =
            read(p.join("effective_affinity_list")).or_else(|| read(p.join("smp_affinity_list")))
        {
            out.push((n, l.trim().to_string()));
        }
    }
    out.sort_unstable();
    Some(out)
}

/// Every host item for control CPU `cpu`, from this host's files. `fifo_priority` is the priority the loop asks for.
pub fn check_host(cpu: usize, fifo_priority: i32) -> Vec<CheckItem> {
    let ncpu = crate::num_cpus();
    let cmdline = read("/proc/cmdline").unwrap_or_default();
    let uname = uname_version();
    let realtime = read("/sys/kernel/realtime");
    let dynamic = read("/sys/kernel/debug/sched/preempt");
    let p = classify_preemption(
        realtime.as_deref(),
        &uname,
        dynamic.as_deref(),
        cmdline_param(&cmdline, "preempt"),
    );
    let sys_cpu = Path::new("/sys/devices/system/cpu");
    let isolated_raw = read(sys_cpu.join("isolated"));
    let mut items = vec![preemption_item(p, &uname)];
    items.extend(isolation_items(
        cpu,
        ncpu,
        &cmdline,
        isolated_raw.as_deref(),
        read(sys_cpu.join("nohz_full")).as_deref(),
    ));
    items.push(rt_throttling_item(
        read("/proc/sys/kernel/sched_rt_runtime_us").as_deref(),
        read("/proc/sys/kernel/sched_rt_period_us").as_deref(),
    ));
    let cpufreq = sys_cpu.join(format!("cpu{cpu}/cpufreq"));
    items.push(governor_item(
        cpu,
        read(cpufreq.join("scaling_governor")).as_deref(),
        read(cpufreq.join("scaling_min_freq")).as_deref(),
        read(cpufreq.join("scaling_max_freq")).as_deref(),
    ));
    items.push(irq_item(cpu, ncpu, irq_affinities().as_deref()));
    let status = read("/proc/self/status").unwrap_or_default();
    items.push(memlock_item(
        soft_limit(libc::RLIMIT_MEMLOCK),
        has_capability(&status, CAP_IPC_LOCK),
    ));
    items.push(rtprio_item(
        soft_limit(libc::RLIMIT_RTPRIO),
        has_capability(&status, CAP_SYS_NICE),
        fifo_priority,
    ));
    let isolated = isolated_raw
        .as_deref()
        .and_then(|s| parse_cpu_list(s, ncpu))
        .unwrap_or_default();
    items.push(smt_item(
        cpu,
        ncpu,
        read(sys_cpu.join(format!("cpu{cpu}/topology/thread_siblings_list"))).as_deref(),
        &isolated,
    ));
    items.push(swap_item(read("/proc/swaps").as_deref()));
    items
}

/// Wake-up latency thresholds on the worst wake-up, µs: within 100 µs the 2 ms tick keeps ≥ 95 % of its budget;
/// beyond 500 µs a quarter of it is gone before the loop starts.
pub const WAKE_OK_MAX_US: u64 = 100;
pub const WAKE_WARN_MAX_US: u64 = 500;

/// The whole check: the host items, then the wake-up measurement and its items.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RtCheckReport {
    pub items: Vec<CheckItem>,
    /// All rates together.
    pub wake_latency_us: LatencySummary,
    /// Per rate, and how the measuring thread was scheduled.
    pub wake: WakeReport,
}

/// The items of the measurement: how the thread was scheduled, and the latency against the thresholds.
pub fn wake_items(w: &WakeReport) -> Vec<CheckItem> {
    let sched = match (&w.affinity, &w.fifo) {
        (Outcome::Granted, Outcome::Granted) => item(
            "wake-up thread",
            format!("pinned to cpu {}, SCHED_FIFO {}", w.cpu, w.fifo_priority),
            Verdict::Ok,
            "",
        ),
        (a, f) => {
            let say = |o: &Outcome| match o {
                Outcome::Refused(why) => format!("refused: {why}"),
                _ => "granted".to_string(),
            };
            item(
                "wake-up thread",
                format!(
                    "cpu {} affinity {}; SCHED_FIFO {} {} (measured under SCHED_OTHER where refused)",
                    w.cpu,
                    say(a),
                    w.fifo_priority,
                    say(f)
                ),
                Verdict::Fail,
                "run as the control unit runs (CAP_SYS_NICE or LimitRTPRIO; --cpu one of the online CPUs)",
            )
        }
    };
    let samples: u64 = w.per_rate.iter().map(|r| r.samples).sum();
    let l = &w.overall_us;
    let latency = if samples == 0 {
        item(
            "wake-up latency",
            "not measured (--seconds 0)",
            Verdict::Unknown,
            "",
        )
    } else {
        let rates: Vec<String> = w
            .per_rate
            .iter()
            .map(|r| {
                format!(
                    "{} Hz: p99 {} µs, max {} µs, {} skipped",
                    r.rate_hz, r.latency_us.p99, r.latency_us.max, r.skipped
                )
            })
            .collect();
        let verdict = if l.max <= WAKE_OK_MAX_US {
            Verdict::Ok
        } else if l.max <= WAKE_WARN_MAX_US {
            Verdict::Warn
        } else {
            Verdict::Fail
        };
        item(
            "wake-up latency",
            format!(
                "{samples} wake-ups: p50 {} µs, p99 {} µs, p99.9 {} µs, max {} µs ({})",
                l.p50,
                l.p99,
                l.p999,
                l.max,
                rates.join("; ")
            ),
            verdict,
            &format!(
                "worst wake-up over {WAKE_OK_MAX_US} µs: fix the items above (PREEMPT_RT, isolation, IRQs, governor) \
                 and measure again"
            ),
        )
    };
    vec![sched, latency]
}

/// Runs the whole check on control CPU `cpu`: host items, then `seconds` of wake-ups at 500 Hz and 1 kHz each.
pub fn run_check(cpu: usize, seconds: f64, fifo_priority: i32) -> RtCheckReport {
    let mut items = check_host(cpu, fifo_priority);
    let wake = measure_wake_latency(&WakeConfig {
        cpu,
        rates_hz: vec![500, 1000],
        seconds_per_rate: seconds,
        fifo_priority,
    });
    items.extend(wake_items(&wake));
    RtCheckReport {
        items,
        wake_latency_us: wake.overall_us,
        wake,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cpu_lists_parse_ranges_singles_strides_and_the_empty_forms() {
        assert_eq!(parse_cpu_list("2-3,5", 8), Some(vec![2, 3, 5]));
        assert_eq!(parse_cpu_list("5,2-3\n", 8), Some(vec![2, 3, 5]));
        assert_eq!(parse_cpu_list("0-7:2/4", 8), Some(vec![0, 1, 4, 5]));
        assert_eq!(parse_cpu_list("", 8), Some(vec![]));
        assert_eq!(parse_cpu_list("(null)\n", 8), Some(vec![]));
        assert_eq!(parse_cpu_list("all", 3), Some(vec![0, 1, 2]));
        assert_eq!(parse_cpu_list("3-1", 8), None);
        assert_eq!(parse_cpu_list("x", 8), None);
        assert_eq!(format_cpu_list(&[0, 1, 2, 5, 7, 8]), "0-2,5,7-8");
    }

    #[test]
    fn kernel_parameters_stop_at_the_init_separator_and_the_last_one_wins() {
        let c = "ro quiet isolcpus=1 isolcpus=nohz,domain,managed_irq,2-3,5 nohz_full=2-3 -- isolcpus=7";
        assert_eq!(
            cmdline_param(c, "isolcpus"),
            Some("nohz,domain,managed_irq,2-3,5")
        );
        assert_eq!(
            isolcpus_list(cmdline_param(c, "isolcpus").unwrap(), 8),
            Some(vec![2, 3, 5])
        );
        assert_eq!(cmdline_param(c, "quiet"), Some(""));
        assert_eq!(cmdline_param(c, "rcu_nocbs"), None);
    }

    #[test]
    fn preemption_is_read_from_realtime_uname_and_the_dynamic_mode() {
        use Preemption::*;
        let c = |rt, u, d, p| classify_preemption(rt, u, d, p);
        assert_eq!(c(Some("1\n"), "#1 SMP PREEMPT_DYNAMIC", None, None), Rt);
        assert_eq!(c(None, "#1 SMP PREEMPT_RT Thu Jan 1", None, None), Rt);
        assert_eq!(c(None, "#1 SMP PREEMPT RT Fri Jun 6", None, None), Rt);
        assert_eq!(c(None, "#1 SMP PREEMPT Tue", None, None), Full);
        assert_eq!(c(None, "#1 SMP Tue", None, None), Voluntary);
        assert_eq!(
            c(None, "#1 SMP PREEMPT_DYNAMIC @0", None, None),
            DynamicUnknown
        );
        assert_eq!(
            c(
                None,
                "#1 SMP PREEMPT_DYNAMIC",
                Some("none voluntary (full) lazy\n"),
                None
            ),
            Full
        );
        assert_eq!(
            c(
                None,
                "#1 SMP PREEMPT_DYNAMIC",
                Some("none (voluntary) full\n"),
                Some("full")
            ),
            Voluntary,
            "the live mode wins over the boot parameter"
        );
        assert_eq!(
            c(None, "#1 SMP PREEMPT_DYNAMIC", None, Some("none")),
            Voluntary
        );
        assert_eq!(preemption_item(Rt, "x").verdict, Verdict::Ok);
        assert_eq!(preemption_item(Full, "x").verdict, Verdict::Warn);
        assert_eq!(preemption_item(Voluntary, "x").verdict, Verdict::Fail);
        assert!(!preemption_item(Full, "x").fix.is_empty());
        assert!(preemption_item(Rt, "x").fix.is_empty());
    }

    #[test]
    fn isolation_is_ok_only_for_the_control_cpu_and_nohz_full_implies_rcu_offload() {
        let c = "isolcpus=domain,2-3,5 nohz_full=2-3";
        let v = |items: &[CheckItem]| items.iter().map(|i| i.verdict).collect::<Vec<_>>();
        let on = isolation_items(3, 8, c, None, None);
        assert_eq!(v(&on), [Verdict::Ok; 3]);
        assert!(on[2].value.contains("nohz_full"), "{}", on[2].value);
        let off = isolation_items(4, 8, c, None, None);
        assert_eq!(v(&off), [Verdict::Warn; 3]);
        assert!(off[0].fix.contains("isolcpus=4"), "{}", off[0].fix);
        // What the kernel applied (sysfs) wins over the command line; this VM's empty `isolated` file is "none".
        let vm = isolation_items(1, 2, "console=ttyS0 -- x", Some(""), None);
        assert_eq!(v(&vm), [Verdict::Warn; 3]);
        assert!(vm[0].value.contains("none"), "{}", vm[0].value);
        let only_nocb = isolation_items(5, 8, "rcu_nocbs=5", None, Some("(null)"));
        assert_eq!(v(&only_nocb), [Verdict::Warn, Verdict::Warn, Verdict::Ok]);
    }

    #[test]
    fn rt_throttling_is_ok_only_when_off() {
        assert_eq!(
            rt_throttling_item(Some("-1\n"), Some("1000000")).verdict,
            Verdict::Ok
        );
        let on = rt_throttling_item(Some("950000\n"), Some("1000000\n"));
        assert_eq!(on.verdict, Verdict::Warn);
        assert!(on.value.contains("95 %"), "{}", on.value);
        assert_eq!(
            rt_throttling_item(Some("500000"), None).verdict,
            Verdict::Fail
        );
        assert_eq!(rt_throttling_item(None, None).verdict, Verdict::Unknown);
    }

    #[test]
    fn the_governor_is_ok_at_performance_or_a_pinned_clock_and_unknown_without_cpufreq() {
        let g = |gov, lo, hi| governor_item(2, gov, lo, hi).verdict;
        assert_eq!(g(Some("performance\n"), None, None), Verdict::Ok);
        assert_eq!(
            g(Some("schedutil\n"), Some("1984000"), Some("1984000")),
            Verdict::Ok
        );
        assert_eq!(
            g(Some("schedutil"), Some("115200"), Some("1984000")),
            Verdict::Warn
        );
        assert_eq!(g(None, None, None), Verdict::Unknown);
    }

    #[test]
    fn irqs_routed_to_the_control_cpu_are_listed() {
        let irqs = vec![
            (1, "0-1".to_string()),
            (24, "0".to_string()),
            (30, "3".to_string()),
        ];
        let i = irq_item(1, 4, Some(&irqs));
        assert_eq!(i.verdict, Verdict::Warn);
        assert!(i.value.starts_with("1 of 3"), "{}", i.value);
        assert_eq!(irq_item(2, 4, Some(&irqs)).verdict, Verdict::Ok);
        assert_eq!(irq_item(2, 4, None).verdict, Verdict::Unknown);
    }

    #[test]
    fn memlock_and_rtprio_follow_the_limits_and_capabilities() {
        assert_eq!(memlock_item(None, false).verdict, Verdict::Ok);
        assert_eq!(memlock_item(Some(8 << 20), true).verdict, Verdict::Ok);
        let low = memlock_item(Some(8 << 20), false);
        assert_eq!(low.verdict, Verdict::Fail);
        assert!(low.value.starts_with("8192 KiB"), "{}", low.value);
        assert_eq!(rtprio_item(Some(0), false, 80).verdict, Verdict::Fail);
        assert_eq!(rtprio_item(Some(90), false, 80).verdict, Verdict::Ok);
        assert_eq!(rtprio_item(Some(0), true, 80).verdict, Verdict::Ok);
        let status = "Name:\tx\nCapEff:\t0000000000804000\n";
        assert!(has_capability(status, 14) && has_capability(status, 23));
        assert!(!has_capability("CapEff:\t0000000000000000\n", 14));
    }

    #[test]
    fn an_smt_sibling_is_fine_only_when_isolated_too() {
        assert_eq!(smt_item(3, 8, Some("3\n"), &[]).verdict, Verdict::Ok);
        let w = smt_item(2, 8, Some("2,6\n"), &[2]);
        assert_eq!(w.verdict, Verdict::Warn);
        assert!(w.fix.contains("isolcpus=2,6"), "{}", w.fix);
        assert_eq!(smt_item(2, 8, Some("2,6"), &[2, 6]).verdict, Verdict::Ok);
        assert_eq!(smt_item(2, 8, None, &[]).verdict, Verdict::Unknown);
    }

    #[test]
    fn swap_is_off_with_only_the_header() {
        let header = "Filename\t\t\t\tType\t\tSize\t\tUsed\t\tPriority\n";
        assert_eq!(swap_item(Some(header)).verdict, Verdict::Ok);
        let on = format!("{header}/swapfile  file  2097148  0  -2\n");
        let i = swap_item(Some(&on));
        assert_eq!(i.verdict, Verdict::Warn);
        assert_eq!(i.value, "on: /swapfile");
    }

    #[test]
    fn the_wake_up_items_judge_the_worst_wake_up_and_report_a_refused_fifo() {
        let rate = |max| crate::wake::RateLatency {
            rate_hz: 500,
            samples: 100,
            skipped: 0,
            mean_us: 5.0,
            latency_us: LatencySummary {
                p50: 5,
                p99: 20,
                p999: 30,
                max,
            },
        };
        let report = |fifo: Outcome, max| WakeReport {
            cpu: 1,
            affinity: Outcome::Granted,
            fifo,
            fifo_priority: 80,
            per_rate: vec![rate(max)],
            overall_us: rate(max).latency_us,
        };
        let v = |w: &WakeReport| wake_items(w).iter().map(|i| i.verdict).collect::<Vec<_>>();
        assert_eq!(v(&report(Outcome::Granted, 40)), [Verdict::Ok, Verdict::Ok]);
        assert_eq!(v(&report(Outcome::Granted, 400))[1], Verdict::Warn);
        assert_eq!(v(&report(Outcome::Granted, 4000))[1], Verdict::Fail);
        let refused = wake_items(&report(Outcome::Refused("EPERM".into()), 40));
        assert_eq!(refused[0].verdict, Verdict::Fail);
        assert!(
            refused[0].value.contains("refused: EPERM"),
            "{}",
            refused[0].value
        );
        let mut none = report(Outcome::Granted, 0);
        none.per_rate[0].samples = 0;
        assert_eq!(v(&none)[1], Verdict::Unknown);
    }

    #[test]
    fn this_host_yields_every_item_with_a_fix_wherever_it_is_not_ok() {
        let items = check_host(0, 80);
        let names: Vec<&str> = items.iter().map(|i| i.name.as_str()).collect();
        assert_eq!(
            names,
            [
                "kernel preemption",
                "isolcpus",
                "nohz_full",
                "rcu_nocbs",
                "rt throttling",
                "cpu frequency governor",
                "irq affinity",
                "memlock limit",
                "sched_fifo permission",
                "smt siblings",
                "swap"
            ]
        );
        for i in &items {
            assert!(!i.value.is_empty(), "{i:?}");
            assert!(
                matches!(i.verdict, Verdict::Ok | Verdict::Unknown) || !i.fix.is_empty(),
                "{i:?}"
            );
        }
    }
}
