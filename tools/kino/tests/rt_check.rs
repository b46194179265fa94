//! `kino rt check` on any host (this VM is not an RT host): it reports every item and a measured wake-up latency
//! in the documented JSON shape and exits 0.

use std::process::Command;

#[test]
fn rt_check_prints_every_item_and_the_wake_latency_as_json_and_succeeds() {
    let out = Command::new(env!("CARGO_BIN_EXE_kino"))
        .args(["rt", "check", "--seconds", "0.2", "--json"])
        .output()
        .expect("running kino rt check");
    assert!(
        out.status.success(),
        "kino rt check failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("one JSON object");
    let items = v["items"].as_array().expect("items");
    let names: Vec<&str> = items.iter().map(|i| i["name"].as_str().unwrap()).collect();
    for want in [
        "kernel preemption",
        "isolcpus",
        "nohz_full",
        "rcu_nocbs",
        "rt throttling",
        "cpu frequency governor",
        "irq affinity",
        "memlock limit",
        "smt siblings",
        "swap",
        "wake-up thread",
        "wake-up latency",
    ] {
        assert!(names.contains(&want), "no item {want:?} in {names:?}");
    }
    for i in items {
        let o = i.as_object().unwrap();
        let mut keys: Vec<&str> = o.keys().map(String::as_str).collect();
        keys.sort_unstable();
        assert_eq!(keys, ["fix", "name", "value", "verdict"], "{i}");
        assert!(
            ["ok", "warn", "fail", "unknown"].contains(&i["verdict"].as_str().unwrap()),
            "{i}"
        );
        assert!(!i["value"].as_str().unwrap().is_empty(), "{i}");
    }
    let w = &v["wake_latency_us"];
    let get = |k: &str| {
        w[k].as_u64()
            .unwrap_or_else(|| panic!("wake_latency_us.{k}: {w}"))
    };
    let (p50, p99, p999, max) = (get("p50"), get("p99"), get("p999"), get("max"));
    assert!(p50 <= p99 && p99 <= p999 && p999 <= max, "{w}");
    // 0.2 s at 500 Hz and at 1 kHz: 100 + 200 wake-ups were measured.
    let samples: u64 = v["wake"]["per_rate"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["samples"].as_u64().unwrap())
        .sum();
    assert_eq!(samples, 300, "{}", v["wake"]);
}
