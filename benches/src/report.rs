//! The merged report: criterion's estimates, the IPC and loop-timing JSON of the binaries, the
//! targets of the issue (measured, never asserted), `report.json` and `BENCHMARKS.md`.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;
use std::process::ExitCode;

use serde_json::{json, Value};

use crate::plot::Curve;
use crate::BenchError;

/// What each compute benchmark measures (criterion id, description).
pub const COMPUTE: [(&str, &str); 12] = [
    (
        "step/f64_min_max",
        "controller step, f64, exact min-max policy (the paper scenario's)",
    ),
    (
        "step/f64_least_squeeze",
        "controller step, f64, least-squeeze policy (grasp-core's default)",
    ),
    (
        "step/f32_min_max",
        "controller step, f32, exact min-max policy",
    ),
    (
        "step/f32_least_squeeze",
        "controller step, f32, least-squeeze policy",
    ),
    (
        "minmax/exact_f64",
        "min-max alone: closed form (crossings of eq 12 and limits)",
    ),
    (
        "minmax/golden_section_f64",
        "baseline: golden-section search over k, tolerance 1e-9 N",
    ),
    (
        "policy/none",
        "grip policy none (k = 0): the two reported friction angles and the cone test only",
    ),
    (
        "policy/paper_rule",
        "grip policy: the paper's root selection (limits prepared once, as in the step)",
    ),
    (
        "policy/min_max",
        "grip policy: exact min-max (limits prepared once)",
    ),
    (
        "policy/least_squeeze",
        "grip policy: least squeeze, closed-form LP in k (limits prepared once)",
    ),
    (
        "clarabel/least_squeeze_lp_new_solver",
        "baseline: least-squeeze LP, Clarabel, new solver per call",
    ),
    (
        "clarabel/least_squeeze_lp_reused_solver",
        "baseline: least-squeeze LP, Clarabel, one solver, data overwritten per call",
    ),
];

/// Criterion's estimates of one benchmark, ns.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Estimate {
    /// Median time per iteration, ns.
    pub median_ns: f64,
    /// Mean time per iteration, ns.
    pub mean_ns: f64,
    /// 95 % confidence interval of the median, ns.
    pub median_ci_ns: (f64, f64),
}

/// Reads every `<group>/<function>/new/{benchmark,estimates}.json` under criterion's output
/// directory, keyed by the benchmark's full id.
pub fn read_criterion(dir: &Path) -> Result<BTreeMap<String, Estimate>, BenchError> {
    let mut out = BTreeMap::new();
    let groups = std::fs::read_dir(dir).map_err(BenchError::io_path("reading", dir))?;
    for g in groups.flatten() {
        let Ok(funcs) = std::fs::read_dir(g.path()) else {
            continue;
        };
        for f in funcs.flatten() {
            let new = f.path().join("new");
            let (Ok(b), Ok(e)) = (
                std::fs::read_to_string(new.join("benchmark.json")),
                std::fs::read_to_string(new.join("estimates.json")),
            ) else {
                continue;
            };
            let b: Value = serde_json::from_str(&b).map_err(|e| BenchError::parse(&new, e))?;
            let e: Value = serde_json::from_str(&e).map_err(|e| BenchError::parse(&new, e))?;
            let Some(id) = b["full_id"].as_str() else {
                continue;
            };
            let pe = |k: &str| e[k]["point_estimate"].as_f64();
            if let (Some(median), Some(mean)) = (pe("median"), pe("mean")) {
                let ci = &e["median"]["confidence_interval"];
                out.insert(
                    id.to_string(),
                    Estimate {
                        median_ns: median,
                        mean_ns: mean,
                        median_ci_ns: (
                            ci["lower_bound"].as_f64().unwrap_or(median),
                            ci["upper_bound"].as_f64().unwrap_or(median),
                        ),
                    },
                );
            }
        }
    }
    Ok(out)
}

/// The compute section of the report.
pub fn compute_json(
    est: &BTreeMap<String, Estimate>,
    clarabel_iterations: Option<f64>,
    rt: Value,
) -> Value {
    let mut rows = Vec::new();
    for (id, what) in COMPUTE.iter() {
        if let Some(e) = est.get(*id) {
            rows.push(json!({
                "id": id, "what": what, "unit": "ns",
                "median": round1(e.median_ns), "mean": round1(e.mean_ns),
                "median_ci95": [round1(e.median_ci_ns.0), round1(e.median_ci_ns.1)],
            }));
        }
    }
    let m = |id: &str| est.get(id).map(|e| e.median_ns);
    let ratio = |a: &str, b: &str| m(a).zip(m(b)).map(|(x, y)| round1(x / y));
    json!({
        "source": "criterion 0.7, median time per call over a cycle of 64 problems",
        "benchmarks": rows,
        "clarabel_mean_iterations": clarabel_iterations,
        "rt": rt,
        "ratios": {
            "unit": "times (first over second)",
            "golden_section_over_exact_minmax": ratio("minmax/golden_section_f64", "minmax/exact_f64"),
            "clarabel_new_over_least_squeeze_policy": ratio("clarabel/least_squeeze_lp_new_solver", "policy/least_squeeze"),
            "clarabel_reused_over_least_squeeze_policy": ratio("clarabel/least_squeeze_lp_reused_solver", "policy/least_squeeze"),
            "clarabel_new_over_step_f64_least_squeeze": ratio("clarabel/least_squeeze_lp_new_solver", "step/f64_least_squeeze"),
            "clarabel_reused_over_step_f64_least_squeeze": ratio("clarabel/least_squeeze_lp_reused_solver", "step/f64_least_squeeze"),
            "step_f32_over_f64_min_max": ratio("step/f32_min_max", "step/f64_min_max"),
        },
    })
}

fn round1(x: f64) -> f64 {
    (x * 10.0).round() / 10.0
}

fn round2(x: f64) -> f64 {
    (x * 100.0).round() / 100.0
}

/// The IPC result of one transport and mode.
pub fn ipc_result<'a>(ipc: &'a Value, transport: &str, mode: &str) -> Option<&'a Value> {
    ipc["results"]
        .as_array()?
        .iter()
        .find(|r| r["transport"] == transport && r["mode"] == mode)
}

/// The loop-timing result at a rate.
pub fn loop_result(lt: &Value, rate_hz: f64) -> Option<&Value> {
    lt["loops"]
        .as_array()?
        .iter()
        .find(|r| r["rate_hz"].as_f64() == Some(rate_hz))
}

fn target(
    name: &str,
    goal: &str,
    measured: Option<f64>,
    unit: &str,
    met: Option<bool>,
    by: String,
) -> Value {
    json!({
        "target": name, "goal": goal, "measured": measured, "unit": unit,
        "met": met, "by": by,
    })
}

/// The goal for the full loop's busy-poll round trip over the raw iceoryx2 floor, at p50 and
/// at p99, in the same run.
const LOOP_OVER_FLOOR_GOAL: f64 = 1.2;

/// The targets of the issue, each measured and judged (never asserted).
pub fn targets(compute: &Value, ipc: &Value, lt: &Value) -> Vec<Value> {
    let median = |id: &str| {
        compute["benchmarks"]
            .as_array()
            .and_then(|a| a.iter().find(|b| b["id"] == id))
            .and_then(|b| b["median"].as_f64())
    };
    let mut out = Vec::new();
    for (id, what) in [
        ("step/f64_min_max", "min-max policy"),
        ("step/f64_least_squeeze", "least-squeeze policy"),
    ] {
        let v = median(id);
        let by = v.map_or("not measured".into(), |v| {
            if v < 100.0 {
                format!("{:.0} ns under", 100.0 - v)
            } else {
                format!("{:.0} ns over ({:.2}x the target)", v - 100.0, v / 100.0)
            }
        });
        out.push(target(
            &format!("controller step f64 median ({what})"),
            "< 100 ns",
            v,
            "ns",
            v.map(|v| v < 100.0),
            by,
        ));
    }
    for (what, id) in [
        ("reused solver", "clarabel/least_squeeze_lp_reused_solver"),
        ("new solver", "clarabel/least_squeeze_lp_new_solver"),
    ] {
        let r = median(id)
            .zip(median("step/f64_least_squeeze"))
            .map(|(c, s)| c / s);
        let by = r.map_or("not measured".into(), |r| {
            if r >= 1000.0 {
                format!("{r:.0}x, {:.1}x over the goal", r / 1000.0)
            } else {
                format!("{r:.0}x: {:.1}x short of the goal", 1000.0 / r)
            }
        });
        out.push(target(
            &format!("Clarabel ({what}) time over the f64 step (least squeeze, same problems)"),
            ">= 1000x",
            r.map(round1),
            "times",
            r.map(|r| r >= 1000.0),
            by,
        ));
    }
    let full = ipc_result(ipc, "grasp-loop", "busy-poll");
    let floor = ipc_result(ipc, "iceoryx2-raw", "busy-poll");
    for q in ["p50", "p99"] {
        let r = full
            .zip(floor)
            .and_then(|(f, b)| Some(f[q].as_f64()? / b[q].as_f64()?));
        let by = r.map_or("not measured".into(), |r| {
            if r <= LOOP_OVER_FLOOR_GOAL {
                format!("{r:.2}x the floor")
            } else {
                format!(
                    "{r:.2}x the floor: {:.0}% over the {LOOP_OVER_FLOOR_GOAL}x goal",
                    (r / LOOP_OVER_FLOOR_GOAL - 1.0) * 100.0
                )
            }
        });
        out.push(target(
            &format!("full loop busy-poll {q} over the raw iceoryx2 floor"),
            &format!("<= {LOOP_OVER_FLOOR_GOAL}x"),
            r.map(round2),
            "times",
            r.map(|r| r <= LOOP_OVER_FLOOR_GOAL),
            by,
        ));
    }
    for q in ["p50", "p99"] {
        let sockets: Vec<(String, f64)> = ["uds", "udp"]
            .iter()
            .flat_map(|t| {
                ["busy-poll", "blocking"].iter().filter_map(move |m| {
                    let r = ipc_result(ipc, t, m)?;
                    Some((format!("{t} {m}"), r[q].as_f64()?))
                })
            })
            .collect();
        let best = sockets.iter().min_by(|a, b| a.1.total_cmp(&b.1)).cloned();
        let f = full.and_then(|f| f[q].as_f64());
        let (met, by) = match (f, &best) {
            (Some(f), Some((name, b))) => (
                Some(f < *b),
                format!(
                    "{:.2} µs against the best socket ({name}, {:.2} µs): {:.2}x",
                    f / 1000.0,
                    b / 1000.0,
                    f / b
                ),
            ),
            _ => (None, "not measured".into()),
        };
        out.push(target(
            &format!("full loop busy-poll {q} below both socket baselines"),
            "< best of uds and udp",
            f,
            "ns",
            met,
            by,
        ));
    }
    let one = loop_result(lt, 1000.0);
    let misses = one.and_then(|r| r["deadline_misses"].as_u64());
    let fifo = one
        .map(|r| {
            !r["plant_rt"]["fifo_priority"].is_null()
                && !r["controller_rt"]["fifo_priority"].is_null()
        })
        .unwrap_or(false);
    let dur = one.and_then(|r| r["duration_s"].as_f64()).unwrap_or(0.0);
    let by = match misses {
        None => "not measured".into(),
        Some(m) if !fifo => {
            format!("{m} misses, but SCHED_FIFO was not granted: target not applicable")
        }
        Some(0) if dur < 60.0 => {
            format!("0 misses over {dur} s (the target asks for 60 s: quick run)")
        }
        Some(0) => format!("0 misses over {dur} s"),
        Some(m) => format!("{m} misses over {dur} s"),
    };
    out.push(target(
        "deadline misses at 1 kHz over 60 s with SCHED_FIFO",
        "0",
        misses.map(|m| m as f64),
        "count",
        misses.filter(|_| fifo).map(|m| m == 0),
        by,
    ));
    out
}

/// The distribution curves of the IPC results, for the plot.
pub fn curves(ipc: &Value) -> Vec<Curve> {
    ipc["results"]
        .as_array()
        .map(|a| {
            a.iter()
                .map(|r| Curve {
                    label: format!(
                        "{} {}",
                        r["transport"].as_str().unwrap_or("?"),
                        r["mode"].as_str().unwrap_or("?")
                    ),
                    spinning: r["receiver"] == "spinning",
                    points: r["round_trip"]["curve_nines_ns"]
                        .as_array()
                        .map(|pts| {
                            pts.iter()
                                .filter_map(|p| Some((p[0].as_f64()?, p[1].as_f64()?)))
                                .collect()
                        })
                        .unwrap_or_default(),
                })
                .collect()
        })
        .unwrap_or_default()
}

/// Today's date (UTC) as `YYYY-MM-DD`.
pub fn utc_date() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs()) as i64;
    let days = secs.div_euclid(86_400);
    // Civil from days (proleptic Gregorian), after H. Hinnant's algorithm.
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!("{y:04}-{m:02}-{d:02}")
}

fn us(v: &Value) -> String {
    v.as_f64()
        .map_or("–".into(), |ns| format!("{:.2}", ns / 1000.0))
}

fn num(v: &Value) -> String {
    match v {
        Value::Null => "–".into(),
        Value::Number(n) => n.as_f64().map_or(n.to_string(), |f| {
            if f.fract() == 0.0 {
                format!("{f:.0}")
            } else {
                format!("{f:.3}")
                    .trim_end_matches('0')
                    .trim_end_matches('.')
                    .to_string()
            }
        }),
        other => other.to_string(),
    }
}

fn fmt_ns(ns: f64) -> String {
    if ns >= 10_000.0 {
        format!("{:.2} µs", ns / 1000.0)
    } else {
        format!("{ns:.1} ns")
    }
}

fn yes_no(v: &Value) -> &'static str {
    if v.is_null() || v == &Value::Bool(false) {
        "no"
    } else {
        "yes"
    }
}

/// BENCHMARKS.md from the merged report.
pub fn markdown(r: &Value) -> String {
    let mut s = String::new();
    let m = &r["machine"];
    let quick = r["quick"].as_bool().unwrap_or(false);
    let _ = writeln!(s, "# Benchmarks\n");
    let _ = writeln!(
        s,
        "Figures of a {} run of `scripts/bench{}` on {} (UTC), {} min. Every figure below is in \
         `bench-out/report.json` with its unit; the plot is `bench-out/latency.svg` (and `.png`).\n",
        if quick { "quick (CI-sized, not for comparison)" } else { "full" },
        if quick { " --quick" } else { "" },
        r["date"].as_str().unwrap_or("?"),
        num(&r["wall_time_min"]),
    );
    let _ = writeln!(
        s,
        "Reproduce on your machine with one command: `scripts/bench` (about 8 minutes of \
        measurements, after waiting up to 5 minutes for a quiet machine; `scripts/bench --quick` for a \
        short run). It builds what it runs, installs cyclictest (Debian rt-tests) when missing, and \
        rewrites this file. The busy-poll cases keep both cores at 100 %: run nothing else meanwhile.\n"
    );
    let _ = writeln!(s, "## Machine\n");
    let _ = writeln!(s, "| | |\n|---|---|");
    let _ = writeln!(s, "| CPU | {} |", m["cpu_model"].as_str().unwrap_or("?"));
    let _ = writeln!(s, "| logical cores | {} |", num(&m["cores"]));
    let _ = writeln!(s, "| kernel | {} |", m["kernel"].as_str().unwrap_or("?"));
    let rt = &m["rt"];
    let _ = writeln!(
        s,
        "| SCHED_FIFO granted | {}{} |",
        yes_no(&rt["fifo_priority"]),
        rt["fifo_priority"]
            .as_i64()
            .map_or(String::new(), |p| format!(" (priority {p})"))
    );
    let _ = writeln!(s, "| mlockall granted | {} |", yes_no(&rt["memory_locked"]));
    let _ = writeln!(
        s,
        "| kernel preemption model | {} |",
        m["preemption_model"].as_str().unwrap_or("unknown")
    );
    let _ = writeln!(
        s,
        "| RT throttling (`sched_rt_runtime_us`) | {} |",
        num(&m["sched_rt_runtime_us"])
    );
    let la = |v: &Value| {
        v.as_array().map_or("?".into(), |a| {
            a.iter().map(num).collect::<Vec<_>>().join(", ")
        })
    };
    let _ = writeln!(
        s,
        "| load average (1, 5, 15 min) at start / end | {} / {} |",
        la(&r["load_average_start"]),
        la(&r["load_average_end"])
    );
    if let Some(steps) = r["load_by_step"].as_array().filter(|a| !a.is_empty()) {
        let list: Vec<String> = steps
            .iter()
            .map(|x| {
                format!(
                    "step {}: {}",
                    x["step"].as_str().unwrap_or("?"),
                    num(&x["load_1min"])
                )
            })
            .collect();
        let _ = writeln!(
            s,
            "| 1-min load average before each step | {} |",
            list.join("; ")
        );
    }
    let _ = writeln!(
        s,
        "| hypervisor steal during the run | {} ms |\n",
        num(&r["hypervisor_steal_ms"])
    );

    let _ = writeln!(s, "## Targets (measured, not asserted)\n");
    let _ = writeln!(
        s,
        "| target | goal | measured | result |\n|---|---|---|---|"
    );
    for t in r["targets"].as_array().into_iter().flatten() {
        let res = match t["met"].as_bool() {
            Some(true) => "met",
            Some(false) => "**missed**",
            None => "n/a",
        };
        let _ = writeln!(
            s,
            "| {} | {} | {} {} | {res}: {} |",
            t["target"].as_str().unwrap_or("?"),
            t["goal"].as_str().unwrap_or("?"),
            num(&t["measured"]),
            t["unit"].as_str().unwrap_or(""),
            t["by"].as_str().unwrap_or("")
        );
    }

    let c = &r["compute"];
    let _ = writeln!(
        s,
        "\n## Compute (criterion, time per call, 64 problems in turn)\n"
    );
    let crt = &c["rt"];
    if let Some(cpu) = crt["pinned_cpu"].as_u64() {
        let _ = write!(
            s,
            "The bench ran pinned to cpu {cpu}{}. ",
            crt["fifo_priority"]
                .as_i64()
                .map_or(" (SCHED_FIFO refused)".to_string(), |p| format!(
                    " at SCHED_FIFO {p}"
                ))
        );
    }
    let _ = writeln!(
        s,
        "On a virtual machine repeated runs can differ noticeably (the host's other guests share \
         the physical cores): compare figures taken in the same run.\n"
    );
    let _ = writeln!(s, "| benchmark | median | mean | what |\n|---|---|---|---|");
    for b in c["benchmarks"].as_array().into_iter().flatten() {
        let _ = writeln!(
            s,
            "| `{}` | {} | {} | {} |",
            b["id"].as_str().unwrap_or("?"),
            fmt_ns(b["median"].as_f64().unwrap_or(f64::NAN)),
            fmt_ns(b["mean"].as_f64().unwrap_or(f64::NAN)),
            b["what"].as_str().unwrap_or("")
        );
    }
    let rat = &c["ratios"];
    let _ = writeln!(s, "\nRatios of medians: golden section / exact min-max **{}x**; Clarabel / least-squeeze \
        policy **{}x** (new solver) and **{}x** (reused solver); Clarabel / whole f64 step (least squeeze) \
        **{}x** and **{}x**; f32 / f64 step (min-max) {}x. Clarabel needs {} interior-point iterations on \
        average on these LPs.",
        num(&rat["golden_section_over_exact_minmax"]),
        num(&rat["clarabel_new_over_least_squeeze_policy"]),
        num(&rat["clarabel_reused_over_least_squeeze_policy"]),
        num(&rat["clarabel_new_over_step_f64_least_squeeze"]),
        num(&rat["clarabel_reused_over_step_f64_least_squeeze"]),
        num(&rat["step_f32_over_f64_min_max"]),
        num(&c["clarabel_mean_iterations"]));

    let ipc = &r["ipc"];
    let _ = writeln!(s, "\n## IPC round trip on 2 cores\n");
    let _ = writeln!(
        s,
        "The plant (this process, cpu {}) sends an 80-byte sensor sample and waits for the 328-byte \
         command (peer on cpu {}); {} timed round trips per case after {} untimed, back to back, \
         HDR histogram. µs.\n",
        num(&ipc["cpus"]["plant"]),
        num(&ipc["cpus"]["peer"]),
        num(&ipc["round_trips_per_case"]),
        num(&ipc["warmup_per_case"])
    );
    let _ = writeln!(s, "| transport | mode | controller in loop | p50 | p90 | p99 | p99.9 | max |\n|---|---|---|---|---|---|---|---|");
    for x in ipc["results"].as_array().into_iter().flatten() {
        let rt = &x["round_trip"];
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {} | {} | {} |",
            x["transport"].as_str().unwrap_or("?"),
            x["mode"].as_str().unwrap_or("?"),
            if x["controller_in_loop"].as_bool().unwrap_or(false) {
                "yes"
            } else {
                "no"
            },
            us(&rt["p50"]),
            us(&rt["p90"]),
            us(&rt["p99"]),
            us(&rt["p999"]),
            us(&rt["max"])
        );
    }
    if let Some(fig) = r["figure"].as_str() {
        let _ = writeln!(
            s,
            "\n![Round-trip latency distribution of each transport and mode]({fig})"
        );
    }
    let _ = writeln!(s, "\n`grasp-loop`: plant-side grasp-ipc link to the real `rt-loop` binary (validation, \
        screening, the watchdog, the controller step, two clock reads and the histograms per sample, \
        one event notification per send). `iceoryx2-raw`: bare \
        iceoryx2 publish-subscribe echo, same payload types, no controller: the floor; `+notify` adds \
        the notification grasp-ipc sends after each sample; `+ahead` uses the ports as grasp-ipc does \
        (the next chunk loaned while waiting, a received sample released after the answer; the plain \
        floor does both between a sample and its answer). `uds` (Unix datagram) and `udp` (127.0.0.1): \
        hand-rolled byte encoding, the controller step in the peer; busy-poll is a non-blocking `recv` \
        in a loop. ROS 2 is not measured: its client libraries (rclcpp, rclpy with a DDS middleware) are not packaged in Debian and not installable from the registries this machine reaches.");

    let lt = &r["loop_timing"];
    let _ = writeln!(
        s,
        "\n## Loop timing (plant-sim --mode realtime against rt-loop, both SCHED_FIFO)\n"
    );
    let _ = writeln!(s, "| rate | duration | wait | wake-up lateness p50 / p99 / p99.9 / max (µs) | deadline misses | late commands | round trip p50 / p99 (µs) | FIFO granted | hypervisor steal |\n|---|---|---|---|---|---|---|---|---|");
    for x in lt["loops"].as_array().into_iter().flatten() {
        let w = &x["wakeup_lateness_us"];
        let fifo = !x["plant_rt"]["fifo_priority"].is_null()
            && !x["controller_rt"]["fifo_priority"].is_null();
        let _ = writeln!(
            s,
            "| {} kHz | {} s | {} | {} / {} / {} / {} | {} of {} | {} | {} / {} | {} | {} ms |",
            num(&json!(x["rate_hz"].as_f64().unwrap_or(0.0) / 1000.0)),
            num(&x["duration_s"]),
            x["wait"].as_str().unwrap_or("?"),
            num(&w["p50"]),
            num(&w["p99"]),
            num(&w["p999"]),
            num(&w["max"]),
            num(&x["deadline_misses"]),
            num(&x["cycles"]),
            num(&x["late_commands"]),
            num(&x["round_trip_us"]["p50"]),
            num(&x["round_trip_us"]["p99"]),
            if fifo { "yes" } else { "no" },
            num(&x["hypervisor_steal_ms"]),
        );
    }
    let _ = writeln!(
        s,
        "\nReference on the same machine in the same run, `cyclictest` (wake-up latency of a \
        SCHED_FIFO 80 thread sleeping on absolute deadlines):\n"
    );
    let _ = writeln!(
        s,
        "| command | loops | min | avg | max (µs) | hypervisor steal |\n|---|---|---|---|---|---|"
    );
    for x in lt["cyclictest"].as_array().into_iter().flatten() {
        if let Some(why) = x["skipped"].as_str() {
            let _ = writeln!(
                s,
                "| `{}` | skipped: {why} | | | | |",
                x["command"].as_str().unwrap_or("?")
            );
        } else {
            let l = &x["latency_us"];
            let _ = writeln!(
                s,
                "| `{}` | {} | {} | {} | {} | {} ms |",
                x["command"].as_str().unwrap_or("?"),
                num(&x["loops"]),
                num(&l["min"]),
                num(&l["avg"]),
                num(&l["max"]),
                num(&x["hypervisor_steal_ms"])
            );
        }
    }
    let _ = writeln!(s, "\nWake-up lateness is how late plant-sim sent each period's sensor sample after its \
        absolute deadline (it sleeps to 150 µs before the deadline, then spins); a deadline miss is a \
        sample sent a whole period or more late; a late command is one that had not arrived by the next \
        deadline (the previous command was held).");
    let _ = writeln!(s, "\n## What limits the figures\n");
    for line in r["notes"].as_array().into_iter().flatten() {
        let _ = writeln!(s, "- {}", line.as_str().unwrap_or(""));
    }
    // Measured by scripts/two-hosts, not by scripts/bench: kept as written.
    s.push('\n');
    s.push_str(TWO_HOSTS_SECTION);
    s
}

/// The two-host section of BENCHMARKS.md (`benches/two-hosts.md`, from a run of
/// `scripts/two-hosts`).
const TWO_HOSTS_SECTION: &str = include_str!("../two-hosts.md");

/// The closing notes: what limits each figure that misses its target, from the measured values.
pub fn notes(r: &Value) -> Vec<String> {
    let mut out = Vec::new();
    let med = |id: &str| {
        r["compute"]["benchmarks"]
            .as_array()
            .and_then(|a| a.iter().find(|b| b["id"] == id))
            .and_then(|b| b["median"].as_f64())
    };
    let missed = |prefix: &str| {
        r["targets"].as_array().into_iter().flatten().any(|t| {
            t["target"].as_str().is_some_and(|n| n.starts_with(prefix)) && t["met"] == false
        })
    };
    compute_notes(&mut out, &med, &missed, r);
    ipc_notes(&mut out, &missed, r);
    loop_notes(&mut out, &missed, r);
    let loads: Vec<f64> = r["load_by_step"]
        .as_array()
        .into_iter()
        .flatten()
        .filter_map(|x| x["load_1min"].as_f64())
        .chain(r["load_average_start"][0].as_f64())
        .chain(r["load_average_end"][0].as_f64())
        .collect();
    let peak = loads.iter().copied().fold(0.0f64, f64::max);
    let start = r["load_average_start"][0].as_f64().unwrap_or(0.0);
    if start > 0.5 || peak > 2.5 {
        out.push(format!(
            "The machine was not idle: the 1-min load average reached {peak:.2} during the run, of which \
             the run's own processes account for up to 2 (it was {start:.2} at the start of the \
             measurements; other builds share these 2 cores). The compute figures, the tail figures \
             (p99.9, max) and the loop timing are the most affected."
        ));
    }
    out
}

fn compute_notes(
    out: &mut Vec<String>,
    med: &dyn Fn(&str) -> Option<f64>,
    missed: &dyn Fn(&str) -> bool,
    r: &Value,
) {
    if let (Some(step), Some(ls), Some(pmm), Some(pls)) = (
        med("step/f64_min_max"),
        med("step/f64_least_squeeze"),
        med("policy/min_max"),
        med("policy/least_squeeze"),
    ) {
        if missed("controller step") {
            let none = med("policy/none").unwrap_or(f64::NAN);
            out.push(format!(
                "Controller step: {step:.0} ns with the min-max policy ({}), {ls:.0} ns with the least \
                 squeeze ({}), against the 100 ns goal. The grip policy alone takes {pmm:.0} ns (min-max) and {pls:.0} ns (least \
                 squeeze); the rest of the step ({:.0} ns and {:.0} ns) is the LQR product, the frame \
                 rotations (sin and cos of phi), the equilibrating force, the two friction angles before the \
                 internal force and the finiteness checks. The friction angles the command reports are \
                 arctangents: the policy `none`, which computes only the two angles after the internal force \
                 and the cone test, takes {none:.0} ns. The f32 step ({}) uses grasp-core's own f32 sine \
                 and cosine and a shortened atan2; the f64 step calls the standard library's.",
                if step < 100.0 { "met" } else { "missed" },
                if ls < 100.0 { "met" } else { "missed" },
                step - pmm,
                ls - pls,
                med("step/f32_min_max")
                    .zip(med("step/f32_least_squeeze"))
                    .map_or("not measured".into(), |(a, b)| format!(
                        "{a:.0} ns min-max, {b:.0} ns least squeeze"
                    )),
            ));
        } else {
            out.push(format!(
                "Controller step: {step:.0} ns (min-max) and {ls:.0} ns (least squeeze), within the 100 ns goal."
            ));
        }
        if missed("controller step f64 median (min") != missed("controller step f64 median (least")
        {
            out.push(
                "Both step figures sit close to the goal, and on this virtual machine repeated runs move \
                 by tens of ns: which side of 100 ns a figure falls on can change from run to run."
                    .to_string(),
            );
        }
    }
    if let (Some(ls), Some(cl)) = (
        med("step/f64_least_squeeze"),
        med("clarabel/least_squeeze_lp_reused_solver"),
    ) {
        let short = missed("Clarabel (reused");
        let verdict = if short { "short of" } else { "beyond" };
        let why = if short {
            format!(
                " Even a step of 100 ns would make it only {:.0}x: on a problem this small Clarabel is \
                 fast, and the 1000x goal would need it to take 100 µs.",
                cl / 100.0
            )
        } else {
            String::new()
        };
        out.push(format!(
            "Clarabel: {:.0}x the whole step with a reused solver, {verdict} the 1000x goal. An \
             interior-point solver pays a fixed price per call (equilibration, a sparse LDL factorisation \
             per iteration, {} iterations on average) that a 2-variable LP does not shrink: {:.1} µs here; \
             against the least-squeeze policy alone the ratio is {}x.{why}",
            cl / ls,
            num(&r["compute"]["clarabel_mean_iterations"]),
            cl / 1000.0,
            num(&r["compute"]["ratios"]["clarabel_reused_over_least_squeeze_policy"]),
        ));
    }
}

fn ipc_notes(out: &mut Vec<String>, missed: &dyn Fn(&str) -> bool, r: &Value) {
    let ipc = &r["ipc"];
    if let (Some(full), Some(floor)) = (
        ipc_result(ipc, "grasp-loop", "busy-poll"),
        ipc_result(ipc, "iceoryx2-raw", "busy-poll"),
    ) {
        let f = full["p50"].as_f64().unwrap_or(f64::NAN);
        let b = floor["p50"].as_f64().unwrap_or(f64::NAN);
        let notify = ipc_result(ipc, "iceoryx2-raw", "busy-poll+notify")
            .and_then(|n| n["p50"].as_f64())
            .map_or(String::new(), |n| {
                let d = n - b;
                if d <= 50.0 {
                    format!(
                        " The event notification grasp-ipc sends after each sample is not what costs: \
                         the floor measured {:.2} µs with it and {:.2} µs without.",
                        n / 1000.0,
                        b / 1000.0
                    )
                } else {
                    format!(
                        " The event notification grasp-ipc sends after each sample costs {d:.0} ns per \
                         round trip (floor with and without it)."
                    )
                }
            });
        let turn = full["peer_turnaround_ns"]["p50"].as_f64();
        let comp = full["peer_compute_ns"]["p50"].as_f64();

        let verdict = match (
            missed("full loop busy-poll p50 over"),
            missed("full loop busy-poll p99 over"),
        ) {
            (false, false) => "meets",
            (false, true) => "meets at p50 and misses at p99",
            (true, false) => "misses at p50 and meets at p99",
            (true, true) => "misses",
        };
        let detail = match (turn, comp) {
            (Some(t), Some(c)) => format!(
                " The floor's echo answers without doing anything; rt-loop spends {t:.0} ns (p50) between \
                 receiving a sample and having sent its command. {c:.0} ns of it is the screening, the \
                 controller step and the command's checks, timed by two clock reads; the other {:.0} ns \
                 is the send (the copy into shared memory and the delivery; the loan of the chunk, with \
                 iceoryx2's one allocation, was made while waiting). The plant side of the link adds its \
                 checks too.",
                t - c
            ),
            _ => String::new(),
        };
        let ahead = ipc_result(ipc, "iceoryx2-raw", "busy-poll+ahead")
            .and_then(|a| Some((a["p50"].as_f64()?, a["p99"].as_f64()?)))
            .map_or(String::new(), |(a50, a99)| {
                format!(
                    " grasp-ipc loans ahead and releases late (`+ahead`); a floor that does the same \
                     measured {:.2} µs at p50: against it the loop is {:.2}x at p50 and {}x at p99.",
                    a50 / 1000.0,
                    f / a50,
                    full["p99"]
                        .as_f64()
                        .map_or("–".into(), |x| format!("{:.2}", x / a99)),
                )
            });
        out.push(format!(
            "Full loop against the floor (goal: within {LOOP_OVER_FLOOR_GOAL}x): {verdict}, {:.2}x at p50 ({:.2} µs against {:.2} µs) \
             and {}x at p99.{detail}{ahead}{notify}",
            f / b,
            f / 1000.0,
            b / 1000.0,
            full["p99"]
                .as_f64()
                .zip(floor["p99"].as_f64())
                .map_or("–".into(), |(x, y)| format!("{:.2}", x / y)),
        ));
    }
    let stalls: Vec<String> = ipc["results"]
        .as_array()
        .into_iter()
        .flatten()
        .filter(|x| x["receiver"] == "spinning" && x["max"].as_f64().is_some_and(|m| m >= 40e6))
        .map(|x| {
            format!(
                "{} {}",
                x["transport"].as_str().unwrap_or("?"),
                x["mode"].as_str().unwrap_or("?")
            )
        })
        .collect();
    if !stalls.is_empty() {
        out.push(format!(
            "The ~50 ms maxima of {} are not the transport: while SCHED_FIFO tasks keep a core busy, the \
             kernel still lets waiting normal tasks (here other builds on the machine) run for 50 ms of every \
             second (`sched_rt_runtime_us` = {}). A busy-poll loop on a shared machine meets such a slice \
             whenever other work is runnable on its core; isolated cores avoid it.",
            stalls.join(", "),
            num(&r["machine"]["sched_rt_runtime_us"]),
        ));
    }
    if let Some(event) = ipc_result(ipc, "iceoryx2-raw", "event") {
        out.push(format!(
            "Blocking receivers: every transport pays the kernel's cross-core wake-up (futex or socket \
             wait, inter-processor interrupt, context switch), {:.1} µs at p50 for the bare iceoryx2 event \
             here, which dwarfs the transport itself; on a virtual machine the wake-up also goes through \
             the hypervisor. Busy-poll avoids it at the price of two fully used cores.",
            event["p50"].as_f64().unwrap_or(f64::NAN) / 1000.0
        ));
    }
}

fn loop_notes(out: &mut Vec<String>, missed: &dyn Fn(&str) -> bool, r: &Value) {
    let lt = &r["loop_timing"];
    let ipc = &r["ipc"];
    let cyclic_max = |rate: f64| {
        lt["cyclictest"]
            .as_array()
            .and_then(|a| a.iter().find(|c| c["rate_hz"].as_f64() == Some(rate)))
            .and_then(|c| c["latency_us"]["max"].as_f64())
    };
    if let Some(one) = loop_result(lt, 1000.0) {
        let misses = one["deadline_misses"].as_u64().unwrap_or(0);
        let max_us = one["wakeup_lateness_us"]["max"].as_f64().unwrap_or(0.0);
        if misses > 0 || missed("deadline misses") {
            let mut causes = Vec::new();
            if let Some(st) = one["hypervisor_steal_ms"].as_u64().filter(|s| *s > 0) {
                causes.push(format!(
                    "the hypervisor took {st} ms of CPU time from this virtual machine during the 1 kHz run"
                ));
            }
            if let Some(p @ ("none" | "voluntary")) = r["machine"]["preemption_model"].as_str() {
                causes.push(format!(
                    "the kernel runs preemption model `{p}`, so a SCHED_FIFO task that wakes waits until \
                     whatever runs in the kernel on its core reaches a preemption point"
                ));
            }
            let causes = if causes.is_empty() {
                String::new()
            } else {
                format!(" Here {}.", causes.join("; "))
            };
            out.push(format!(
                "Deadline misses at 1 kHz: {misses} of {}, worst wake-up {:.1} ms, while the median lateness \
                 is {} µs. cyclictest, which only sleeps and wakes at SCHED_FIFO 80, saw up to {} in its own \
                 60 s on the same machine: wake-ups here are late by milliseconds whatever runs.{causes} \
                 Deadlines are absolute, so one stall of d ms makes up to d misses in a row at 1 kHz until the \
                 loop has caught up. A bare-metal host with a preemptible (or PREEMPT_RT) kernel and isolated \
                 cores (isolcpus, nohz_full) is what removes them.",
                num(&one["cycles"]),
                max_us / 1000.0,
                num(&one["wakeup_lateness_us"]["p50"]),
                cyclic_max(1000.0).map_or("–".into(), |v| format!("{:.1} ms", v / 1000.0)),
            ));
        } else {
            out.push(format!(
                "No deadline miss at 1 kHz over {} s; worst wake-up {} µs (cyclictest: {} µs).",
                num(&one["duration_s"]),
                num(&one["wakeup_lateness_us"]["max"]),
                cyclic_max(1000.0).map_or("–".into(), |v| format!("{v:.0}")),
            ));
        }
    }
    if let Some(ten) = loop_result(lt, 10_000.0) {
        let late = ten["late_commands"].as_u64().unwrap_or(0);
        if late > 0 {
            let ev = ipc_result(ipc, "grasp-loop", "event");
            let busy = ipc_result(ipc, "grasp-loop", "busy-poll");
            out.push(format!(
                "10 kHz: {late} of {} commands came after their 100 µs period, and {} samples went out a \
                 period or more late. Both processes wait in event mode (they sleep between samples), and a \
                 blocking round trip takes {} µs at p50 and {} µs at p99 on this machine (IPC table): most of \
                 the period, so after any stall the loop catches up only slowly. Busy-poll ({} µs) would fit, \
                 at the price of two cores spinning for the whole run; under SCHED_FIFO that also runs into \
                 the kernel's reservation for normal tasks (`sched_rt_runtime_us` = {} per second), which is \
                 why the loop timing does not spin.",
                num(&ten["cycles"]),
                num(&ten["deadline_misses"]),
                ev.map_or("–".into(), |e| us(&e["p50"])),
                ev.map_or("–".into(), |e| us(&e["p99"])),
                busy.map_or("–".into(), |e| us(&e["p50"])),
                num(&r["machine"]["sched_rt_runtime_us"]),
            ));
        }
    }
}

/// The end of a bench binary: the results as JSON into `json` (or on stdout), or the error.
/// Exit codes: 0 written, 1 the file could not be written, 3 the run failed.
pub fn finish(tool: &str, result: Result<Value, BenchError>, json: Option<&Path>) -> ExitCode {
    match result {
        Ok(v) => {
            if let Some(p) = json {
                if let Err(e) = std::fs::write(p, format!("{v:#}\n")) {
                    eprintln!("{tool}: error: {}: {e}", p.display());
                    return ExitCode::from(1);
                }
                eprintln!("{tool}: wrote {}", p.display());
            } else {
                println!("{v:#}");
            }
            ExitCode::SUCCESS
        }
        Err(e) => {
            // A progress line may be open.
            eprintln!("\n{tool}: error: {e}");
            ExitCode::from(3)
        }
    }
}
