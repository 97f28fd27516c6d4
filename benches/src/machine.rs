//! What machine the figures come from.

use serde_json::{json, Value};

use grasp_rt::RtGrant;

fn read(path: &str) -> Option<String> {
    std::fs::read_to_string(path).ok()
}

/// The CPU model from /proc/cpuinfo ("unknown" when not found).
pub fn cpu_model() -> String {
    read("/proc/cpuinfo")
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split_once(':'))
                .map(|(_, v)| v.trim().to_string())
        })
        .unwrap_or_else(|| "unknown".to_string())
}

/// Logical CPUs of the machine (the `processor` entries of /proc/cpuinfo; not the affinity mask
/// of this process, which pinning narrows).
pub fn cores() -> usize {
    let listed = read("/proc/cpuinfo").map_or(0, |s| {
        s.lines().filter(|l| l.starts_with("processor")).count()
    });
    if listed > 0 {
        listed
    } else {
        std::thread::available_parallelism().map_or(1, |n| n.get())
    }
}

/// The kernel release (`uname -r`).
pub fn kernel() -> String {
    read("/proc/sys/kernel/osrelease").map_or_else(|| "unknown".to_string(), |s| s.trim().into())
}

/// The 1, 5 and 15 minute load averages.
pub fn load_average() -> Option<[f64; 3]> {
    let s = read("/proc/loadavg")?;
    let mut it = s.split_whitespace().map(|v| v.parse::<f64>().ok());
    Some([it.next()??, it.next()??, it.next()??])
}

/// The RT throttling budget (`/proc/sys/kernel/sched_rt_runtime_us`), µs per second.
pub fn rt_runtime_us() -> Option<i64> {
    read("/proc/sys/kernel/sched_rt_runtime_us").and_then(|s| s.trim().parse().ok())
}

/// The kernel's preemption model: `none`, `voluntary`, `full`, `lazy` or `rt`, from (in this
/// order) debugfs, the `preempt=` boot parameter, `uname -v` (PREEMPT_RT) and the kernel config.
pub fn preemption_model() -> Option<String> {
    if let Some(s) = read("/sys/kernel/debug/sched/preempt") {
        // "none voluntary (full) lazy": the active one is in parentheses.
        if let Some(m) = s.split_whitespace().find(|w| w.starts_with('(')) {
            return Some(m.trim_matches(|c| c == '(' || c == ')').to_string());
        }
    }
    if let Some(cmd) = read("/proc/cmdline") {
        if let Some(v) = cmd
            .split_whitespace()
            .find_map(|w| w.strip_prefix("preempt="))
        {
            return Some(v.to_string());
        }
    }
    if read("/proc/sys/kernel/version").is_some_and(|v| v.contains("PREEMPT_RT")) {
        return Some("rt".into());
    }
    let cfg = std::process::Command::new("zcat")
        .arg("/proc/config.gz")
        .output()
        .ok()
        .map(|o| String::from_utf8_lossy(&o.stdout).into_owned())?;
    for (key, model) in [
        ("CONFIG_PREEMPT_RT=y", "rt"),
        ("CONFIG_PREEMPT_NONE=y", "none"),
        ("CONFIG_PREEMPT_VOLUNTARY=y", "voluntary"),
        ("CONFIG_PREEMPT_LAZY=y", "lazy"),
        ("CONFIG_PREEMPT=y", "full"),
    ] {
        if cfg.lines().any(|l| l.trim() == key) {
            return Some(model.into());
        }
    }
    None
}

/// A grant as JSON.
pub fn grant_json(g: &RtGrant) -> Value {
    json!({
        "memory_locked": g.memory_locked,
        "pinned_cpu": g.pinned_cpu,
        "fifo_priority": g.fifo_priority,
        "refusals": g.refusals,
    })
}

/// The machine as JSON (the grant of the measuring process goes with it).
pub fn machine_json(grant: Option<&RtGrant>) -> Value {
    json!({
        "cpu_model": cpu_model(),
        "cores": cores(),
        "kernel": kernel(),
        "load_average": load_average(),
        "sched_rt_runtime_us": rt_runtime_us(),
        "preemption_model": preemption_model(),
        "rt": grant.map(grant_json),
    })
}

/// Time stolen from this virtual machine by the hypervisor, all CPUs together, ms since boot
/// (the `steal` column of /proc/stat, in USER_HZ = 100 ticks per second). `None` when not
/// reported.
pub fn steal_ms() -> Option<u64> {
    let s = read("/proc/stat")?;
    let line = s.lines().find(|l| l.starts_with("cpu "))?;
    let ticks: u64 = line.split_whitespace().nth(8)?.parse().ok()?;
    Some(ticks * 10)
}
