//! Host side of the firmware check (`scripts/firmware` runs every command).
//!
//! ```text
//! host-ref gen --csv out/paper/trajectory.csv --stride 2 --data firmware/data
//!     embeds the recorded states (f32) and writes the host f32 reference of the same inputs
//! host-ref check-data --data firmware/data
//!     the committed reference is what the current core computes from the committed inputs
//! host-ref compare --data firmware/data --log fw.txt
//!     the firmware's records against a fresh host f32 run: digest, mismatches, max ULP per field
//! host-ref elf --elf size-ctrl.elf --base size-base.elf [--all grasp-fw.elf]
//!     flash and RAM by section, the controller's share, double-precision and panic symbols,
//!     fused multiply-adds in the code
//! host-ref trace --elf grasp-fw-count.elf --log exec.log
//!     instructions per controller step from QEMU's one-instruction-per-block exec log
//! host-ref pil-elf --elf grasp-fw-pil.elf
//!     the whole PIL image: flash, static RAM, sections, double-precision routines
//! host-ref trace --elf grasp-fw-pil.elf --log exec.log --prefix pil_
//!     as above, for the PIL image in a closed-loop run (keys prefixed)
//! host-ref tripod --log fw-tripod.txt
//!     the three-finger firmware's records (`grasp-fw-tripod`) against the same closed loop and
//!     min-max steps run on the host (`src/tripod.rs`): bit for bit, and what the loop did
//! host-ref trace --elf grasp-fw-tripod-count.elf --log exec.log --groups k3_ls_:200,k3_mm_:6,k3_mmw_:6
//!     instructions per step of the three-finger controllers in one trace, by group
//! host-ref report --results results.txt --out firmware/REPORT.md
//!     checks the budgets and writes the report; exit status 1 on any failure
//! ```
//!
//! Every measuring command prints `key=value` lines on stdout (collected by the script into the
//! results file) and human-readable notes on stderr.

#[path = "../../src/record.rs"]
#[allow(dead_code)]
mod record;
#[path = "../../src/tripod.rs"]
mod tripod;

use grasp_core::controller::Controller;
use grasp_core::gains;
use object::{Object, ObjectSection, ObjectSymbol, SectionFlags, SymbolKind};
use record::{Fnv1a64, RECORD_BYTES, STATE_BYTES, WORDS};
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Budgets of the issue.
const MAX_INSTR_PER_STEP: u64 = 1000;
const MAX_CONTROLLER_FLASH: u64 = 16 * 1024;
const MAX_STEP_STACK: u64 = 1024;
/// Budgets of the whole PIL image (issue 10).
const MAX_PIL_FLASH: u64 = 32 * 1024;
const MAX_PIL_RAM: u64 = 4 * 1024;
const MAX_PIL_STACK: u64 = 2 * 1024;
/// Budgets of the three-finger controller (issue 12), from what it measures (see REPORT.md):
/// the least-squeeze step fits a 1 kHz loop below 100 MHz; the min-max step does not fit one
/// at 100 MHz, and its budget only guards against a regression. Both were raised when every
/// finger got its least normal force (`grip.min_force_n` 0.5 N: programs with a lower bound
/// above zero take more pivots; least squeeze from max 12,537 to about 35,000 instructions,
/// min-max from 289,130 to about 395,000) and when the answer's weights were solved afresh from its basis.
const MAX_K3_INSTR_PER_STEP: u64 = 40_000;
const MAX_K3_MINMAX_INSTR_PER_STEP: u64 = 450_000;
const MAX_K3_STEP_STACK: u64 = 4 * 1024;
/// The f32 min-max, cold or warm, lies within this of the f64 one: the f32 bisection tolerance
/// (`minmax_tolerance_rad::<f32>()`, 1.5e-6 rad) and the linear programs' feasibility tolerance
/// (1e-5 of the force limit), which dominates (up to 1.7e-4 rad seen in core's warm-start test
/// of the tripod loop); the bound, 0.057 degrees, holds it with room.
const MAX_K3_THETA_ERR_RAD: f64 = 1e-3;
const MAX_K3_CONTROLLER_FLASH: u64 = 32 * 1024;
/// Cycles per executed instruction assumed when turning instruction counts into a clock rate:
/// a Cortex-M4F runs most instructions in one cycle, loads, stores, branches and divisions in
/// more, and flash wait states add some; 1.25 is a round figure for code like this one.
const CYCLES_PER_INSTR: f64 = 1.25;
/// Control rate of the loop the clock figures are for, Hz.
const LOOP_RATE_HZ: f64 = 1000.0;
/// Start of RAM in `memory.x`: sections at or above it are RAM, below it flash.
const RAM_ORIGIN: u64 = 0x2000_0000;

type Res<T> = Result<T, String>;

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let Some((cmd, rest)) = args.split_first() else {
        eprintln!(
            "usage: host-ref gen|check-data|compare|elf|trace|pil-elf|tripod|report ... (see the crate doc)"
        );
        return ExitCode::from(2);
    };
    let opts = match Opts::parse(rest) {
        Ok(o) => o,
        Err(e) => {
            eprintln!("host-ref: {e}");
            return ExitCode::from(2);
        }
    };
    let r = match cmd.as_str() {
        "gen" => gen(&opts),
        "check-data" => check_data(&opts),
        "compare" => compare(&opts),
        "elf" => elf(&opts),
        "trace" => trace(&opts),
        "pil-elf" => pil_elf(&opts),
        "tripod" => tripod_check(&opts),
        "report" => report(&opts),
        other => Err(format!("unknown command {other}")),
    };
    match r {
        Ok(true) => ExitCode::SUCCESS,
        Ok(false) => ExitCode::FAILURE,
        Err(e) => {
            eprintln!("host-ref {cmd}: {e}");
            ExitCode::FAILURE
        }
    }
}

/// `--key value` options.
struct Opts(BTreeMap<String, String>);

impl Opts {
    fn parse(args: &[String]) -> Res<Self> {
        let mut m = BTreeMap::new();
        let mut it = args.iter();
        while let Some(k) = it.next() {
            let key = k
                .strip_prefix("--")
                .ok_or_else(|| format!("expected --option, got {k}"))?;
            let v = it.next().ok_or_else(|| format!("--{key} needs a value"))?;
            m.insert(key.to_string(), v.clone());
        }
        Ok(Self(m))
    }

    fn get(&self, key: &str) -> Res<&str> {
        self.0
            .get(key)
            .map(String::as_str)
            .ok_or_else(|| format!("missing --{key}"))
    }

    fn path(&self, key: &str) -> Res<PathBuf> {
        self.get(key).map(PathBuf::from)
    }
}

fn read(p: &Path) -> Res<Vec<u8>> {
    std::fs::read(p).map_err(|e| format!("{}: {e}", p.display()))
}

fn write(p: &Path, bytes: &[u8]) -> Res<()> {
    std::fs::write(p, bytes).map_err(|e| format!("{}: {e}", p.display()))
}

fn fnv(bytes: &[u8]) -> u64 {
    let mut h = Fnv1a64::new();
    h.bytes(bytes);
    h.finish()
}

// ---------------------------------------------------------------------------------------------
// Reference data

/// The host f32 run of the inputs through the same core code: all records, little-endian.
fn host_records(inputs: &[u8]) -> Res<Vec<[u32; WORDS]>> {
    if !inputs.len().is_multiple_of(STATE_BYTES) {
        return Err(format!(
            "inputs: {} bytes, not a multiple of {STATE_BYTES}",
            inputs.len()
        ));
    }
    let ctrl = Controller::<f32>::new(&gains::PAPER).map_err(|e| e.to_string())?;
    let n = inputs.len() / STATE_BYTES;
    let mut out = Vec::with_capacity(n);
    for i in 0..n {
        let x = record::state(inputs, i).ok_or("inputs: short table")?;
        out.push(record::encode(&ctrl.step(&x)));
    }
    Ok(out)
}

fn records_bytes(recs: &[[u32; WORDS]]) -> Vec<u8> {
    recs.iter()
        .flat_map(|r| r.iter().flat_map(|w| w.to_le_bytes()))
        .collect()
}

fn expected_rs(samples: usize, stride: usize, inputs: u64, outputs: u64) -> String {
    format!(
        "// Generated by `host-ref gen` (firmware/host-ref); regenerate with `scripts/firmware --regen`.\n\
         /// Samples in `inputs.bin`: one row in {stride} of the paper scenario's closed-loop run\n\
         /// (`out/paper/trajectory.csv` of `grasp-demo scenarios/paper.toml`, true state, rounded to f32).\n\
         pub const SAMPLES: usize = {samples};\n\
         /// Rows of the recorded trajectory between two samples.\n\
         pub const STRIDE: usize = {stride};\n\
         /// FNV-1a (64-bit) of `inputs.bin`.\n\
         pub const INPUT_FNV1A64: u64 = 0x{inputs:016x};\n\
         /// FNV-1a (64-bit) of `expected.bin`: the host f32 run of the same inputs through the same\n\
         /// core code (`host-ref`), one record a sample (`src/record.rs`).\n\
         pub const OUTPUT_FNV1A64: u64 = 0x{outputs:016x};\n"
    )
}

fn gen(o: &Opts) -> Res<bool> {
    let csv = o.path("csv")?;
    let stride: usize = o
        .get("stride")?
        .parse()
        .map_err(|e| format!("--stride: {e}"))?;
    if stride == 0 {
        return Err("--stride must be at least 1".into());
    }
    let dir = o.path("data")?;
    let text = std::fs::read_to_string(&csv).map_err(|e| format!("{}: {e}", csv.display()))?;
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().ok_or("empty csv")?.split(',').collect();
    let cols = ["x_m", "vx_m_s", "y_m", "vy_m_s", "phi_rad", "omega_rad_s"];
    let mut idx = [0usize; 6];
    for (slot, name) in idx.iter_mut().zip(cols) {
        *slot = header
            .iter()
            .position(|h| *h == name)
            .ok_or_else(|| format!("{}: no column {name}", csv.display()))?;
    }
    let mut inputs = Vec::new();
    for (row, line) in lines.enumerate().filter(|(r, _)| r % stride == 0) {
        let f: Vec<&str> = line.split(',').collect();
        for &c in &idx {
            let v: f64 = f
                .get(c)
                .ok_or_else(|| format!("row {row}: short"))?
                .parse()
                .map_err(|e| format!("row {row}: {e}"))?;
            inputs.extend_from_slice(&(v as f32).to_le_bytes());
        }
    }
    let recs = host_records(&inputs)?;
    let out = records_bytes(&recs);
    write(&dir.join("inputs.bin"), &inputs)?;
    write(&dir.join("expected.bin"), &out)?;
    let rs = expected_rs(recs.len(), stride, fnv(&inputs), fnv(&out));
    write(&dir.join("expected.rs"), rs.as_bytes())?;
    eprintln!(
        "gen: {} samples (one row in {stride} of {}), {} + {} bytes",
        recs.len(),
        csv.display(),
        inputs.len(),
        out.len()
    );
    Ok(true)
}

/// Reads `NAME: TYPE = VALUE;` from the generated `expected.rs`.
fn const_of(rs: &str, name: &str) -> Option<u64> {
    let line = rs
        .lines()
        .find(|l| l.starts_with(&format!("pub const {name}:")))?;
    let v = line.split('=').nth(1)?.trim().trim_end_matches(';').trim();
    match v.strip_prefix("0x") {
        Some(h) => u64::from_str_radix(h, 16).ok(),
        None => v.parse().ok(),
    }
}

fn check_data(o: &Opts) -> Res<bool> {
    let dir = o.path("data")?;
    let inputs = read(&dir.join("inputs.bin"))?;
    let committed = read(&dir.join("expected.bin"))?;
    let rs = std::fs::read_to_string(dir.join("expected.rs")).map_err(|e| e.to_string())?;
    let fresh = records_bytes(&host_records(&inputs)?);
    let n = inputs.len() / STATE_BYTES;
    let stride = const_of(&rs, "STRIDE").unwrap_or(0) as usize;
    let want_rs = expected_rs(n, stride, fnv(&inputs), fnv(&fresh));
    let same_bin = fresh == committed;
    let same_rs = want_rs == rs;
    if !same_bin {
        let first = fresh
            .chunks(RECORD_BYTES)
            .zip(committed.chunks(RECORD_BYTES))
            .position(|(a, b)| a != b);
        eprintln!(
            "check-data: expected.bin is not what the current core computes from inputs.bin \
             ({} vs {} bytes, first differing sample {first:?}): run scripts/firmware --regen",
            fresh.len(),
            committed.len()
        );
    }
    if !same_rs {
        eprintln!(
            "check-data: expected.rs is stale (samples, digests): run scripts/firmware --regen"
        );
    }
    let ok = same_bin && same_rs;
    println!("data_consistent={ok}");
    println!("samples={n}");
    println!("host_fnv1a64=0x{:016x}", fnv(&fresh));
    Ok(ok)
}

// ---------------------------------------------------------------------------------------------
// Agreement

/// Distance in units in the last place between two f32 bit patterns (0 for equal bits; +0 and
/// -0 are one apart, NaN patterns by their bits).
fn ulps(a: u32, b: u32) -> u64 {
    let ord = |x: u32| -> i64 {
        if x >> 31 == 1 {
            -i64::from(x & 0x7fff_ffff) - 1
        } else {
            i64::from(x)
        }
    };
    ord(a).abs_diff(ord(b))
}

fn compare(o: &Opts) -> Res<bool> {
    let dir = o.path("data")?;
    let log = o.path("log")?;
    let inputs = read(&dir.join("inputs.bin"))?;
    let host = host_records(&inputs)?;
    let text = std::fs::read_to_string(&log).map_err(|e| format!("{}: {e}", log.display()))?;
    let mut fw: BTreeMap<usize, [u32; WORDS]> = BTreeMap::new();
    let mut fw_digest = None;
    for line in text.lines() {
        if let Some(rest) = line.strip_prefix("rec ") {
            let mut it = rest.split_whitespace();
            let i: usize = it
                .next()
                .and_then(|s| s.parse().ok())
                .ok_or_else(|| format!("bad line: {line}"))?;
            let mut w = [0u32; WORDS];
            for slot in w.iter_mut() {
                *slot = it
                    .next()
                    .and_then(|s| u32::from_str_radix(s, 16).ok())
                    .ok_or_else(|| format!("bad line: {line}"))?;
            }
            fw.insert(i, w);
        }
        if let Some(p) = line.find("output_fnv1a64=0x") {
            let h = line.get(p + 17..p + 33).unwrap_or("");
            fw_digest = u64::from_str_radix(h, 16).ok();
        }
    }
    let mut host_h = Fnv1a64::new();
    let mut max_ulp = [0u64; WORDS];
    let (mut bad_samples, mut bad_words, mut missing) = (0usize, 0usize, 0usize);
    for (i, h) in host.iter().enumerate() {
        host_h.record(h);
        let Some(f) = fw.get(&i) else {
            missing += 1;
            continue;
        };
        let mut bad = false;
        for (k, (a, b)) in h.iter().zip(f.iter()).enumerate() {
            if a != b {
                bad = true;
                bad_words += 1;
                if k < WORDS - 1 {
                    max_ulp[k] = max_ulp[k].max(ulps(*a, *b));
                }
                if bad_words <= 10 {
                    eprintln!(
                        "compare: sample {i} {}: host {a:08x} ({}) firmware {b:08x} ({})",
                        record::FIELDS[k],
                        f32::from_bits(*a),
                        f32::from_bits(*b)
                    );
                }
            }
        }
        bad_samples += usize::from(bad);
    }
    let host_digest = host_h.finish();
    let worst = max_ulp.iter().copied().max().unwrap_or(0);
    let ok = missing == 0
        && bad_samples == 0
        && fw.len() == host.len()
        && fw_digest == Some(host_digest);
    println!("agree_samples={}", host.len());
    println!("agree_missing={missing}");
    println!("agree_mismatched_samples={bad_samples}");
    println!("agree_mismatched_words={bad_words}");
    println!("agree_max_ulp={worst}");
    let per: Vec<String> = record::FIELDS
        .iter()
        .zip(max_ulp)
        .take(WORDS - 1)
        .filter(|(_, u)| *u > 0)
        .map(|(f, u)| format!("{f}:{u}"))
        .collect();
    println!(
        "agree_max_ulp_by_field={}",
        if per.is_empty() {
            "-".into()
        } else {
            per.join(",")
        }
    );
    println!("agree_host_fnv1a64=0x{host_digest:016x}");
    println!(
        "agree_firmware_fnv1a64={}",
        fw_digest.map_or("none".into(), |d| format!("0x{d:016x}"))
    );
    println!("agree_bit_for_bit={ok}");
    eprintln!(
        "compare: {} samples, {bad_samples} differ ({bad_words} words, max {worst} ulp), {missing} missing; \
         digest host 0x{host_digest:016x} firmware {fw_digest:x?}",
        host.len()
    );
    Ok(ok)
}

// ---------------------------------------------------------------------------------------------
// The three-finger closed loop

fn tripod_check(o: &Opts) -> Res<bool> {
    use grasp_core::policy::GripPolicy;
    use record::WORDS_3;
    use tripod::Phase;
    let log = o.path("log")?;
    let least = Controller::<f32, 3, 6>::new(&gains::TRIPOD).map_err(|e| e.to_string())?;
    let min_max = Controller::<f32, 3, 6>::with_policy(&gains::TRIPOD, GripPolicy::MinMax)
        .map_err(|e| e.to_string())?;
    /// One host step: which, its record, its result, its state.
    struct HostStep {
        phase: Phase,
        i: usize,
        words: [u32; WORDS_3],
        result: tripod::StepResult,
        state: [f32; 6],
    }
    let mut host: Vec<HostStep> = Vec::new();
    tripod::run(&least, &min_max, |phase, i, ctrl, x, warm| {
        let result = match warm {
            Some(w) => ctrl.step_warm(x, w),
            None => ctrl.step(x),
        };
        host.push(HostStep {
            phase,
            i,
            words: record::encode_k(&result),
            result,
            state: *x,
        });
        result
    });
    let text = std::fs::read_to_string(&log).map_err(|e| format!("{}: {e}", log.display()))?;
    let mut fw: BTreeMap<(String, usize), [u32; WORDS_3]> = BTreeMap::new();
    let mut fw_digest = None;
    for line in text.lines() {
        if let Some(rest) = line.strip_prefix("k3rec ") {
            let mut it = rest.split_whitespace();
            let bad = || format!("bad line: {line}");
            let tag = it.next().ok_or_else(bad)?.to_string();
            let i: usize = it.next().and_then(|s| s.parse().ok()).ok_or_else(bad)?;
            let mut w = [0u32; WORDS_3];
            for slot in w.iter_mut() {
                *slot = it
                    .next()
                    .and_then(|s| u32::from_str_radix(s, 16).ok())
                    .ok_or_else(bad)?;
            }
            fw.insert((tag, i), w);
        }
        if let Some(h) = line.strip_prefix("k3_output_fnv1a64=0x") {
            fw_digest = u64::from_str_radix(h.trim(), 16).ok();
        }
    }
    let mut h = Fnv1a64::new();
    let (mut bad_steps, mut missing) = (0usize, 0usize);
    for HostStep {
        phase, i, words, ..
    } in &host
    {
        h.record(words);
        match fw.get(&(phase.tag().to_string(), *i)) {
            None => missing += 1,
            Some(f) if f != words => {
                bad_steps += 1;
                if bad_steps <= 5 {
                    eprintln!(
                        "tripod: {} step {i} differs: host {words:08x?} firmware {f:08x?}",
                        phase.tag()
                    );
                }
            }
            Some(_) => {}
        }
    }
    let digest = h.finish();
    let ok = missing == 0 && bad_steps == 0 && fw.len() == host.len() && fw_digest == Some(digest);
    println!("k3_agree_steps={}", host.len());
    println!("k3_agree_missing={missing}");
    println!("k3_agree_mismatched_steps={bad_steps}");
    println!("k3_agree_host_fnv1a64=0x{digest:016x}");
    println!(
        "k3_agree_firmware_fnv1a64={}",
        fw_digest.map_or("none".into(), |d| format!("0x{d:016x}"))
    );
    println!("k3_agree_bit_for_bit={ok}");
    // What the loop did, from the host run (the same bits).
    for phase in [Phase::LeastSqueeze, Phase::MinMax, Phase::MinMaxWarm] {
        let p = phase.tag();
        let outs: Vec<&grasp_core::controller::ControlOutput<f32, 3, 6>> = host
            .iter()
            .filter(|s| s.phase == phase)
            .filter_map(|s| s.result.as_ref().ok())
            .collect();
        let mut sources: BTreeMap<&str, usize> = BTreeMap::new();
        let mut statuses: BTreeMap<&str, usize> = BTreeMap::new();
        for out in &outs {
            *sources.entry(out.source.name()).or_default() += 1;
            *statuses.entry(out.status.name()).or_default() += 1;
        }
        let list = |m: &BTreeMap<&str, usize>| {
            m.iter()
                .map(|(k, v)| format!("{k}:{v}"))
                .collect::<Vec<_>>()
                .join(",")
        };
        println!("k3_{p}_sources={}", list(&sources));
        println!("k3_{p}_statuses={}", list(&statuses));
        println!(
            "k3_{p}_force_limited={}",
            outs.iter().filter(|o| o.force_limited).count()
        );
        // The largest friction angle of a finger that carries force (an unused finger reads
        // 90 degrees, see grasp_core::controller::UNUSED_FRACTION).
        let theta_max = outs
            .iter()
            .flat_map(|o| o.theta_rad)
            .filter(|t| *t < std::f32::consts::FRAC_PI_2)
            .fold(0.0f32, f32::max);
        println!("k3_{p}_theta_max_deg={:.2}", theta_max.to_degrees());
        let unused = outs
            .iter()
            .flat_map(|o| o.theta_rad)
            .filter(|t| *t >= std::f32::consts::FRAC_PI_2)
            .count();
        println!("k3_{p}_unused_finger_steps={unused}");
    }
    if let Some(last) = host.iter().rev().find(|s| s.phase == Phase::LeastSqueeze) {
        println!("k3_final_y_m={:.4}", last.state[2]);
    }
    println!("k3_target_y_m={}", gains::TRIPOD.target[2]);
    println!("k3_steps={}", tripod::STEPS);
    println!("k3_minmax_steps={}", tripod::MINMAX_STEPS);
    println!("k3_minmax_from={}", tripod::MINMAX_FROM);
    // The warm start against the cold one, state by state: the largest friction angle of each
    // answer (both within the min-max tolerance above the exact optimum).
    let theta = |phase: Phase| -> Vec<Option<f32>> {
        host.iter()
            .filter(|s| s.phase == phase)
            .map(|s| {
                s.result.as_ref().ok().map(|o| {
                    o.theta_rad
                        .iter()
                        .copied()
                        .filter(|t| *t < std::f32::consts::FRAC_PI_2)
                        .fold(0.0f32, f32::max)
                })
            })
            .collect()
    };
    let (cold, warm) = (theta(Phase::MinMax), theta(Phase::MinMaxWarm));
    // The f64 min-max of the same states: how far each f32 answer lies from it.
    let mm64 = Controller::<f64, 3, 6>::with_policy(&gains::TRIPOD, GripPolicy::MinMax)
        .map_err(|e| e.to_string())?;
    let exact: Vec<Option<f64>> = host
        .iter()
        .filter(|s| s.phase == Phase::MinMax)
        .map(|s| {
            mm64.step(&s.state.map(f64::from)).ok().map(|o| {
                o.theta_rad
                    .iter()
                    .copied()
                    .filter(|t| *t < std::f64::consts::FRAC_PI_2)
                    .fold(0.0f64, f64::max)
            })
        })
        .collect();
    for (key, got) in [("mm", &cold), ("mmw", &warm)] {
        let errs: Option<Vec<f64>> = got
            .iter()
            .zip(exact.iter())
            .map(|(g, e)| g.zip(*e).map(|(g, e)| (f64::from(g) - e).abs()))
            .collect();
        let worst = errs
            .filter(|d| d.len() == tripod::MINMAX_STEPS)
            .map(|d| d.into_iter().fold(0.0f64, f64::max));
        println!(
            "k3_{key}_theta_err_f64_max_rad={}",
            worst.map_or("?".into(), |d| format!("{d:.2e}"))
        );
    }
    let diffs: Option<Vec<f32>> = cold
        .iter()
        .zip(warm.iter())
        .map(|(c, w)| c.zip(*w).map(|(c, w)| (c - w).abs()))
        .collect();
    let worst = diffs
        .filter(|d| d.len() == tripod::MINMAX_STEPS)
        .map(|d| d.into_iter().fold(0.0f32, f32::max));
    println!(
        "k3_mmw_theta_diff_max_rad={}",
        worst.map_or("?".into(), |d| format!("{d:.2e}"))
    );
    println!(
        "k3_minmax_tolerance_rad={:.2e}",
        grasp_core::forces::minmax_tolerance_rad::<f32>()
    );
    eprintln!(
        "tripod: {} steps, {bad_steps} differ, {missing} missing; digest host 0x{digest:016x} firmware {fw_digest:x?}",
        host.len()
    );
    Ok(ok)
}

// ---------------------------------------------------------------------------------------------
// ELF: sizes and symbols

struct Sizes {
    flash: u64,
    ram: u64,
    sections: Vec<(String, u64, u64)>,
}

fn sizes(file: &object::File<'_>) -> Sizes {
    let mut s = Sizes {
        flash: 0,
        ram: 0,
        sections: Vec::new(),
    };
    for sec in file.sections() {
        let alloc = matches!(sec.flags(), SectionFlags::Elf { sh_flags } if sh_flags & u64::from(object::elf::SHF_ALLOC) != 0);
        if !alloc || sec.size() == 0 {
            continue;
        }
        let name = sec.name().unwrap_or("?").to_string();
        let nobits = sec.kind() == object::SectionKind::UninitializedData;
        if sec.address() >= RAM_ORIGIN {
            s.ram += sec.size();
            // Initialised RAM data is stored in flash as well (its load image).
            if !nobits {
                s.flash += sec.size();
            }
        } else {
            s.flash += sec.size();
        }
        s.sections.push((name, sec.address(), sec.size()));
    }
    s
}

/// Double-precision floating-point support routines (soft-float: add, mul, div, compare,
/// conversions to and from double), by their AEABI and libgcc names.
fn is_double_routine(name: &str) -> bool {
    if name.starts_with("__aeabi_d") {
        return true;
    }
    let conversions = [
        "__aeabi_f2d",
        "__aeabi_i2d",
        "__aeabi_ui2d",
        "__aeabi_l2d",
        "__aeabi_ul2d",
    ];
    if conversions.contains(&name) {
        return true;
    }
    // libgcc / compiler-builtins: __adddf3, __muldf3, __extendsfdf2, __truncdfsf2, __fixdfsi ...
    name.starts_with("__") && !name.starts_with("__aeabi") && name.contains("df")
}

/// Multiply-accumulate instructions in the code of an ELF: `(fused, non_fused)`.
///
/// Fused: VFMA, VFMS, VFNMA, VFNMS (one rounding; what FMA contraction would emit). Non-fused:
/// VMLA, VMLS, VNMLA, VNMLS (the product is rounded first, exactly like a VMUL then a VADD), which
/// the compiler may use for `a * b + c` without changing the result. Thumb code is decoded from
/// each `$t` mapping symbol to the next mapping symbol, so literal pools (`$d`) are skipped.
fn mac_counts(file: &object::File<'_>) -> Res<(u64, u64)> {
    let mut marks: Vec<(u64, bool)> = file
        .symbols()
        .filter_map(|s| {
            let n = s.name().ok()?;
            let code = n == "$t" || n.starts_with("$t.");
            let data = n == "$d" || n.starts_with("$d.") || n == "$a" || n.starts_with("$a.");
            (code || data).then_some((s.address(), code))
        })
        .collect();
    marks.sort();
    let (mut fused, mut plain) = (0u64, 0u64);
    for sec in file.sections() {
        if sec.kind() != object::SectionKind::Text {
            continue;
        }
        let data = sec.data().map_err(|e| e.to_string())?;
        let (start, end) = (sec.address(), sec.address() + sec.size());
        let inside: Vec<(u64, bool)> = marks
            .iter()
            .copied()
            .filter(|(a, _)| *a >= start && *a < end)
            .collect();
        for (i, (a, code)) in inside.iter().enumerate() {
            if !code {
                continue;
            }
            let stop = inside.get(i + 1).map_or(end, |m| m.0);
            let mut pc = *a;
            let half = |at: u64| -> Option<u16> {
                let off = usize::try_from(at - start).ok()?;
                let b = data.get(off..off + 2)?;
                Some(u16::from_le_bytes([b[0], b[1]]))
            };
            while pc + 2 <= stop {
                let Some(h1) = half(pc) else { break };
                if h1 >> 11 >= 0x1d {
                    let Some(h2) = half(pc + 2) else { break };
                    if h2 & 0x0e10 == 0x0a00 {
                        match h1 & 0xffb0 {
                            0xeea0 | 0xee90 => fused += 1,
                            0xee00 | 0xee10 => plain += 1,
                            _ => {}
                        }
                    }
                    pc += 4;
                } else {
                    pc += 2;
                }
            }
        }
    }
    Ok((fused, plain))
}

fn demangle(name: &str) -> String {
    format!("{:#}", rustc_demangle::demangle(name))
}

fn load(p: &Path) -> Res<Vec<u8>> {
    read(p)
}

fn elf(o: &Opts) -> Res<bool> {
    let ctrl_bytes = load(&o.path("elf")?)?;
    let base_bytes = load(&o.path("base")?)?;
    let ctrl = object::File::parse(&*ctrl_bytes).map_err(|e| e.to_string())?;
    let base = object::File::parse(&*base_bytes).map_err(|e| e.to_string())?;
    let (sc, sb) = (sizes(&ctrl), sizes(&base));
    for (n, a, s) in &sc.sections {
        eprintln!("elf: size-ctrl {n:<16} 0x{a:08x} {s:>7} bytes");
    }
    println!("ctrl_bin_flash={}", sc.flash);
    println!("ctrl_bin_ram={}", sc.ram);
    println!("base_bin_flash={}", sb.flash);
    println!("base_bin_ram={}", sb.ram);
    println!("controller_flash={}", sc.flash.saturating_sub(sb.flash));
    println!("controller_ram_static={}", sc.ram.saturating_sub(sb.ram));
    let secs: Vec<String> = sc
        .sections
        .iter()
        .map(|(n, _, s)| format!("{n}:{s}"))
        .collect();
    println!("ctrl_bin_sections={}", secs.join(","));

    // The controller's functions by size (the flash profile).
    let mut funcs: Vec<(u64, String)> = ctrl
        .symbols()
        .filter(|s| s.kind() == SymbolKind::Text && s.size() > 0)
        .map(|s| (s.size(), demangle(s.name().unwrap_or("?"))))
        .collect();
    funcs.sort_by(|a, b| b.cmp(a));
    let top: Vec<String> = funcs
        .iter()
        .take(12)
        .map(|(s, n)| format!("{s} {n}"))
        .collect();
    println!("ctrl_top_functions={}", top.join(" | "));

    let mut all_ok = true;
    let mut files = vec![("size-ctrl", ctrl_bytes.clone())];
    if let Ok(p) = o.path("all") {
        files.push(("grasp-fw", load(&p)?));
    }
    for (label, bytes) in &files {
        let f = object::File::parse(&**bytes).map_err(|e| e.to_string())?;
        let doubles = double_routines(&f);
        let panics = f
            .symbols()
            .filter_map(|s| s.name().ok())
            .filter(|n| demangle(n).starts_with("core::panicking"))
            .count();
        let key = label.replace('-', "_");
        let (fused, plain) = mac_counts(&f)?;
        println!("{key}_fused_mac={fused}");
        println!("{key}_nonfused_mac={plain}");
        all_ok &= fused == 0;
        println!("{key}_double_routines={}", doubles.len());
        println!(
            "{key}_double_routine_names={}",
            if doubles.is_empty() {
                "-".into()
            } else {
                doubles.join(",")
            }
        );
        println!("{key}_panic_symbols={panics}");
        all_ok &= doubles.is_empty();
    }
    Ok(all_ok)
}

/// The double-precision soft-float routines an ELF file links, sorted, each once.
fn double_routines(f: &object::File<'_>) -> Vec<String> {
    let mut doubles: Vec<String> = f
        .symbols()
        .filter_map(|s| s.name().ok())
        .filter(|n| is_double_routine(n))
        .map(str::to_string)
        .collect();
    doubles.sort();
    doubles.dedup();
    doubles
}

/// The whole PIL image: flash, static RAM (`.data` + `.bss` and any other RAM section),
/// sections, double-precision routines.
fn pil_elf(o: &Opts) -> Res<bool> {
    let bytes = load(&o.path("elf")?)?;
    let f = object::File::parse(&*bytes).map_err(|e| e.to_string())?;
    let sz = sizes(&f);
    let secs: Vec<String> = sz
        .sections
        .iter()
        .map(|(n, _, s)| format!("{n}:{s}"))
        .collect();
    let doubles = double_routines(&f);
    println!("pil_flash={}", sz.flash);
    println!("pil_ram_static={}", sz.ram);
    println!("pil_sections={}", secs.join(","));
    println!("pil_double_routines={}", doubles.len());
    println!(
        "pil_double_routine_names={}",
        if doubles.is_empty() {
            "-".into()
        } else {
            doubles.join(",")
        }
    );
    eprintln!(
        "pil-elf: flash {} B, static RAM {} B ({}), {} double-precision routines",
        sz.flash,
        sz.ram,
        secs.join(", "),
        doubles.len()
    );
    Ok(doubles.is_empty())
}

// ---------------------------------------------------------------------------------------------
// Instruction counts from the QEMU exec trace

struct Funcs {
    /// (start, end, name), sorted by start; Thumb bit cleared.
    spans: Vec<(u64, u64, String)>,
}

impl Funcs {
    fn new(file: &object::File<'_>) -> Self {
        let mut spans: Vec<(u64, u64, String)> = file
            .symbols()
            .filter(|s| s.kind() == SymbolKind::Text && s.size() > 0)
            .map(|s| {
                let a = s.address() & !1;
                (a, a + s.size(), demangle(s.name().unwrap_or("?")))
            })
            .collect();
        spans.sort();
        spans.dedup_by(|a, b| a.0 == b.0);
        Self { spans }
    }

    fn find(&self, pc: u64) -> Option<usize> {
        let i = self.spans.partition_point(|s| s.0 <= pc).checked_sub(1)?;
        let s = self.spans.get(i)?;
        (pc < s.1).then_some(i)
    }

    fn entry(&self, suffix: &str) -> Res<u64> {
        let hits: Vec<&(u64, u64, String)> = self
            .spans
            .iter()
            .filter(|s| s.2 == suffix || s.2.ends_with(&format!("::{suffix}")))
            .collect();
        match hits.as_slice() {
            [one] => Ok(one.0),
            [] => Err(format!("no function {suffix} in the ELF")),
            _ => Err(format!("several functions named {suffix}")),
        }
    }
}

/// Instructions per step from the exec log. `--groups P1:N1,P2:N2,...`: the first N1 step
/// windows are reported with the key prefix P1, the next N2 with P2, and so on (several
/// controllers in one run); without it all windows under `--prefix`.
fn trace(o: &Opts) -> Res<bool> {
    let bytes = load(&o.path("elf")?)?;
    let file = object::File::parse(&*bytes).map_err(|e| e.to_string())?;
    let funcs = Funcs::new(&file);
    let begin = funcs.entry("probe::step_begin")?;
    let end = funcs.entry("probe::step_end")?;
    let step = funcs.entry("probe::step")?;
    let log = o.path("log")?;
    // Groups of step windows: `--groups P1:N1,P2:N2,...` (prefix and count, in order), or all
    // windows under `--prefix`.
    let groups_opt: Option<Vec<(String, usize)>> = match o.get("groups") {
        Ok(v) => Some(
            v.split(',')
                .map(|g| {
                    let (p, n) = g
                        .split_once(':')
                        .ok_or_else(|| format!("--groups: {g} is not PREFIX:COUNT"))?;
                    let n = n.parse().map_err(|e| format!("--groups {g}: {e}"))?;
                    Ok((p.to_string(), n))
                })
                .collect::<Res<Vec<_>>>()?,
        ),
        Err(_) => None,
    };
    let ngroups = groups_opt.as_ref().map_or(1, Vec::len);
    // The group of step window j (from 1).
    let group_of = |j: usize| -> usize {
        let Some(gs) = groups_opt.as_ref() else {
            return 0;
        };
        let mut end = 0;
        for (g, (_, n)) in gs.iter().enumerate() {
            end += n;
            if j <= end {
                return g;
            }
        }
        gs.len().saturating_sub(1)
    };
    let f = std::fs::File::open(&log).map_err(|e| format!("{}: {e}", log.display()))?;
    let mut windows: Vec<(u64, bool)> = Vec::new();
    let mut open: Option<(u64, bool)> = None;
    // Per group: instructions and calls of each function, and instructions without a symbol.
    let mut profile = vec![vec![0u64; funcs.spans.len()]; ngroups];
    let mut calls = profile.clone();
    let mut unknown = vec![0u64; ngroups];
    let mut total = 0u64;
    let mut line = String::new();
    let mut rd = BufReader::with_capacity(1 << 20, f);
    loop {
        line.clear();
        let n = rd.read_line(&mut line).map_err(|e| e.to_string())?;
        if n == 0 {
            break;
        }
        // "Trace 0: 0x7f.. [cs_base/pc/flags/cflags] symbol"
        let Some(rest) = line.strip_prefix("Trace ") else {
            continue;
        };
        let Some(pc) = rest
            .split_once('[')
            .and_then(|(_, r)| r.split('/').nth(1))
            .and_then(|h| u64::from_str_radix(h, 16).ok())
        else {
            continue;
        };
        total += 1;
        if pc == begin {
            if open.is_some() {
                return Err("step_begin twice without step_end".into());
            }
            open = Some((0, false));
        } else if pc == end {
            match open.take() {
                Some(w) => windows.push(w),
                None => return Err("step_end without step_begin".into()),
            }
        }
        if let Some((count, called)) = open.as_mut() {
            *count += 1;
            *called |= pc == step;
            // Window 0 is the baseline; step window j is windows.len() here, from 1.
            let j = windows.len();
            if j > 0 {
                let g = group_of(j);
                match funcs.find(pc) {
                    Some(i) => {
                        profile[g][i] += 1;
                        // Entering at the first instruction: a call (or a tail call).
                        if funcs.spans.get(i).is_some_and(|s| s.0 == pc) {
                            calls[g][i] += 1;
                        }
                    }
                    None => unknown[g] += 1,
                }
            }
        }
    }
    let Some(((baseline, base_called), steps)) = windows.split_first() else {
        return Err("no marker windows in the trace (was it built with the markers?)".into());
    };
    if *base_called || steps.iter().any(|(_, c)| !c) {
        return Err("a marker window does not hold exactly the step call".into());
    }
    if steps.is_empty() {
        return Err("no step windows".into());
    }
    let per: Vec<u64> = steps.iter().map(|(c, _)| c - baseline).collect();
    let groups: Vec<(&str, &[u64])> = match groups_opt.as_ref() {
        Some(gs) => {
            let total: usize = gs.iter().map(|g| g.1).sum();
            if total != per.len() || gs.iter().any(|g| g.1 == 0) {
                return Err(format!(
                    "--groups: {total} step windows in the groups, {} in the trace",
                    per.len()
                ));
            }
            let mut out = Vec::new();
            let mut at = 0;
            for (p, n) in gs {
                out.push((p.as_str(), &per[at..at + n]));
                at += n;
            }
            out
        }
        None => vec![(o.get("prefix").unwrap_or(""), &per[..])],
    };
    for (g, (p, per)) in groups.iter().enumerate() {
        let n = per.len() as u64;
        let (imax, max) = per
            .iter()
            .copied()
            .enumerate()
            .max_by_key(|(_, v)| *v)
            .unwrap_or((0, 0));
        let min = per.iter().copied().min().unwrap_or(0);
        let sum: u64 = per.iter().sum();
        println!("{p}instr_trace_lines={total}");
        println!("{p}instr_steps={n}");
        println!("{p}instr_marker_overhead={baseline}");
        println!("{p}instr_per_step_max={max}");
        println!("{p}instr_per_step_max_sample={imax}");
        println!("{p}instr_per_step_min={min}");
        println!("{p}instr_per_step_mean={:.1}", sum as f64 / n as f64);
        let mut prof: Vec<(u64, u64, &str)> = profile[g]
            .iter()
            .zip(calls[g].iter())
            .zip(funcs.spans.iter())
            .filter(|((c, _), _)| **c > 0)
            .map(|((c, k), s)| (*c, *k, s.2.as_str()))
            .collect();
        prof.sort_by(|a, b| b.cmp(a));
        let mut items = Vec::new();
        for (c, k, name) in prof.iter().take(14) {
            let mut s = String::new();
            let _ = write!(
                s,
                "{:.1} {name} ({:.2} calls)",
                *c as f64 / n as f64,
                *k as f64 / n as f64
            );
            items.push(s);
        }
        if unknown[g] > 0 {
            items.push(format!("{:.1} (no symbol)", unknown[g] as f64 / n as f64));
        }
        println!("{p}instr_profile={}", items.join(" | "));
        eprintln!(
            "trace: {}{n} steps, instructions per step min {min} mean {:.1} max {max} (step {imax}), marker overhead {baseline}",
            if p.is_empty() {
                String::new()
            } else {
                format!("{} ", p.trim_end_matches('_'))
            },
            sum as f64 / n as f64
        );
    }
    Ok(true)
}

// ---------------------------------------------------------------------------------------------
// Report

/// One budget table of REPORT.md: measure, value, budget and ok / **FAIL** per row.
fn budget_table(md: &mut String, rows: &[(String, String, String, bool)]) {
    let _ = writeln!(md, "| Measure | Value | Budget | |");
    let _ = writeln!(md, "|---|---|---|---|");
    for (m, v, b, pass) in rows {
        let _ = writeln!(
            md,
            "| {m} | {v} | {b} | {} |",
            if *pass { "ok" } else { "**FAIL**" }
        );
    }
}
fn report(o: &Opts) -> Res<bool> {
    let path = o.path("results")?;
    let out = o.path("out")?;
    let text = std::fs::read_to_string(&path).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut r: BTreeMap<String, String> = BTreeMap::new();
    for line in text.lines() {
        if let Some((k, v)) = line.split_once('=') {
            r.insert(k.trim().to_string(), v.trim().to_string());
        }
    }
    let get = |k: &str| r.get(k).map_or("?", String::as_str);
    let num = |k: &str| r.get(k).and_then(|v| v.parse::<u64>().ok());
    let yes = |k: &str| r.get(k).is_some_and(|v| v == "true");

    let mut rows: Vec<(String, String, String, bool)> = Vec::new();
    let budget = |v: Option<u64>, max: u64| v.is_some_and(|v| v <= max);
    let flash = num("controller_flash");
    rows.push((
        "Flash, controller (`new` + `step` + the libm and compiler-builtins routines they use)"
            .into(),
        format!("{} B", get("controller_flash")),
        format!("<= {MAX_CONTROLLER_FLASH} B (16 KiB)"),
        budget(flash, MAX_CONTROLLER_FLASH),
    ));
    rows.push((
        "RAM, controller (static: `.data` + `.bss`)".into(),
        format!(
            "{} B static; the `Controller<f32>` value is {} B (on the caller's stack)",
            get("controller_ram_static"),
            get("controller_bytes")
        ),
        "-".into(),
        true,
    ));
    let stack = num("stack_step_max_bytes");
    rows.push((
        "Stack, worst case of one `step` call (painted, all samples)".into(),
        format!(
            "{} B (sample {}); `Controller::new`: {} B",
            get("stack_step_max_bytes"),
            get("stack_step_max_sample"),
            get("stack_new_bytes")
        ),
        format!("<= {MAX_STEP_STACK} B (1 KiB)"),
        budget(stack, MAX_STEP_STACK),
    ));
    let instr = num("instr_per_step_max");
    rows.push((
        "Executed instructions per `step` (QEMU trace, all samples)".into(),
        format!(
            "max {} (sample {}), mean {}, min {}",
            get("instr_per_step_max"),
            get("instr_per_step_max_sample"),
            get("instr_per_step_mean"),
            get("instr_per_step_min")
        ),
        format!("<= {MAX_INSTR_PER_STEP}"),
        budget(instr, MAX_INSTR_PER_STEP),
    ));
    let dctrl = num("size_ctrl_double_routines");
    let dall = num("grasp_fw_double_routines");
    rows.push((
        "Double-precision soft-float routines linked (`__aeabi_d*`, `__aeabi_f2d`, `__*df*`)"
            .into(),
        format!(
            "controller build: {} ({}); test firmware: {}",
            get("size_ctrl_double_routines"),
            get("size_ctrl_double_routine_names"),
            get("grasp_fw_double_routines")
        ),
        "none".into(),
        dctrl == Some(0) && dall == Some(0),
    ));
    let fused = num("size_ctrl_fused_mac").zip(num("grasp_fw_fused_mac"));
    rows.push((
        "Fused multiply-adds in the code (VFMA/VFMS/VFNMA/VFNMS: FMA contraction)".into(),
        format!(
            "controller build: {}, test firmware: {} (non-fused VMLA/VMLS/VNMLA/VNMLS, which round the product like VMUL + VADD: {} and {})",
            get("size_ctrl_fused_mac"),
            get("grasp_fw_fused_mac"),
            get("size_ctrl_nonfused_mac"),
            get("grasp_fw_nonfused_mac")
        ),
        "none".into(),
        fused == Some((0, 0)),
    ));
    let agree = yes("agree_bit_for_bit");
    rows.push((
        "Agreement with the host f32 run (same inputs, same core code)".into(),
        if agree {
            format!(
                "bit for bit: {} samples x {} words, FNV-1a {}",
                get("agree_samples"),
                WORDS,
                get("agree_host_fnv1a64")
            )
        } else {
            format!(
                "{} of {} samples differ, max {} ulp ({}); digest host {} firmware {}",
                get("agree_mismatched_samples"),
                get("agree_samples"),
                get("agree_max_ulp"),
                get("agree_max_ulp_by_field"),
                get("agree_host_fnv1a64"),
                get("agree_firmware_fnv1a64")
            )
        },
        "bit for bit".into(),
        agree,
    ));
    rows.push((
        "Committed reference regenerates from the committed inputs".into(),
        get("data_consistent").into(),
        "true".into(),
        yes("data_consistent"),
    ));
    // The whole PIL image (grasp-fw-pil, paper table), in a closed-loop run.
    rows.push((
        "PIL image `grasp-fw-pil` (paper table): flash (`.vector_table` + `.text` + `.rodata` + `.data` image)".into(),
        format!("{} B ({})", get("pil_flash"), get("pil_sections")),
        format!("<= {MAX_PIL_FLASH} B (32 KiB)"),
        budget(num("pil_flash"), MAX_PIL_FLASH),
    ));
    rows.push((
        "PIL image: static RAM (`.data` + `.bss`; the receive queue, the controller, the decoder)"
            .into(),
        format!("{} B", get("pil_ram_static")),
        format!("<= {MAX_PIL_RAM} B (4 KiB)"),
        budget(num("pil_ram_static"), MAX_PIL_RAM),
    ));
    rows.push((
        "PIL image: stack high-water mark over a closed-loop run (painted at boot, read back by the stats frame)".into(),
        format!(
            "{} B ({} samples, lock-step, plant-sim through grasp-bridge)",
            get("pil_stack_bytes"),
            get("pil_instr_steps")
        ),
        format!("<= {MAX_PIL_STACK} B (2 KiB)"),
        budget(num("pil_stack_bytes"), MAX_PIL_STACK),
    ));
    rows.push((
        "PIL image: double-precision soft-float routines linked".into(),
        format!(
            "{} ({})",
            get("pil_double_routines"),
            get("pil_double_routine_names")
        ),
        "none".into(),
        num("pil_double_routines") == Some(0),
    ));
    rows.push((
        "PIL image: executed instructions per `step` inside the closed loop (QEMU trace)".into(),
        format!(
            "max {}, mean {}, min {} over {} steps; whole exchange (receive interrupts, COBS, CRC, step, transmit): {} traced instructions in all",
            get("pil_instr_per_step_max"),
            get("pil_instr_per_step_mean"),
            get("pil_instr_per_step_min"),
            get("pil_instr_steps"),
            get("pil_instr_trace_lines")
        ),
        format!("<= {MAX_INSTR_PER_STEP}"),
        budget(num("pil_instr_per_step_max"), MAX_INSTR_PER_STEP),
    ));

    // Three fingers: the tripod controller, least squeeze in the closed loop, min-max on its states.
    let mhz = |k: &str| {
        r.get(k)
            .and_then(|v| v.parse::<f64>().ok())
            .map_or("?".into(), |i| {
                format!("{:.1}", i * CYCLES_PER_INSTR * LOOP_RATE_HZ / 1e6)
            })
    };
    let ms_at_100 = |k: &str| {
        r.get(k)
            .and_then(|v| v.parse::<f64>().ok())
            .map_or("?".into(), |i| {
                format!("{:.3}", i * CYCLES_PER_INSTR / 100e6 * 1e3)
            })
    };
    let mut rows3: Vec<(String, String, String, bool)> = Vec::new();
    rows3.push((
        "Executed instructions per least-squeeze `step` (the scenario's policy; QEMU trace, every step of the closed loop)".into(),
        format!(
            "max {} (step {}), mean {}, min {} over {} steps",
            get("k3_ls_instr_per_step_max"),
            get("k3_ls_instr_per_step_max_sample"),
            get("k3_ls_instr_per_step_mean"),
            get("k3_ls_instr_per_step_min"),
            get("k3_ls_instr_steps")
        ),
        format!("<= {MAX_K3_INSTR_PER_STEP}"),
        budget(num("k3_ls_instr_per_step_max"), MAX_K3_INSTR_PER_STEP),
    ));
    rows3.push((
        "Executed instructions per min-max `step`, cold start (policy min-max, same grasp, consecutive states of the same loop)".into(),
        format!(
            "max {} (step {}), mean {}, min {} over {} steps",
            get("k3_mm_instr_per_step_max"),
            get("k3_mm_instr_per_step_max_sample"),
            get("k3_mm_instr_per_step_mean"),
            get("k3_mm_instr_per_step_min"),
            get("k3_mm_instr_steps")
        ),
        format!("<= {MAX_K3_MINMAX_INSTR_PER_STEP} (a regression guard, not a 1 kHz budget)"),
        budget(num("k3_mm_instr_per_step_max"), MAX_K3_MINMAX_INSTR_PER_STEP),
    ));
    rows3.push((
        "Executed instructions per min-max `step`, warm start (`step_warm`: the bisection brackets the previous step's angle first; the same states)".into(),
        format!(
            "max {} (step {}), mean {}, min {} over {} steps; largest friction angle within {} rad of the f64 min-max (cold start: {} rad), {} rad of the cold start's",
            get("k3_mmw_instr_per_step_max"),
            get("k3_mmw_instr_per_step_max_sample"),
            get("k3_mmw_instr_per_step_mean"),
            get("k3_mmw_instr_per_step_min"),
            get("k3_mmw_instr_steps"),
            get("k3_mmw_theta_err_f64_max_rad"),
            get("k3_mm_theta_err_f64_max_rad"),
            get("k3_mmw_theta_diff_max_rad")
        ),
        format!(
            "<= {MAX_K3_MINMAX_INSTR_PER_STEP}; angle within {MAX_K3_THETA_ERR_RAD:.0e} rad of the f64 min-max"
        ),
        budget(num("k3_mmw_instr_per_step_max"), MAX_K3_MINMAX_INSTR_PER_STEP)
            && ["k3_mm_theta_err_f64_max_rad", "k3_mmw_theta_err_f64_max_rad"]
                .iter()
                .all(|k| {
                    r.get(*k)
                        .and_then(|v| v.parse::<f64>().ok())
                        .is_some_and(|d| d <= MAX_K3_THETA_ERR_RAD)
                }),
    ));
    let k3_stack = [
        "k3_ls_stack_max_bytes",
        "k3_mm_stack_max_bytes",
        "k3_mmw_stack_max_bytes",
    ]
    .iter()
    .map(|k| num(k))
    .collect::<Option<Vec<u64>>>()
    .and_then(|v| v.into_iter().max());
    rows3.push((
        "Stack, worst case of one `step` call (painted, every step)".into(),
        format!(
            "least squeeze {} B (step {}), min-max {} B (step {}), warm {} B; `Controller::new`: {} B",
            get("k3_ls_stack_max_bytes"),
            get("k3_ls_stack_max_step"),
            get("k3_mm_stack_max_bytes"),
            get("k3_mm_stack_max_step"),
            get("k3_mmw_stack_max_bytes"),
            get("k3_stack_new_bytes")
        ),
        format!("<= {MAX_K3_STEP_STACK} B (4 KiB)"),
        budget(k3_stack, MAX_K3_STEP_STACK),
    ));
    rows3.push((
        "Flash, controller (`size-ctrl3` minus `size-base`: `new` + `step` with the force distribution)".into(),
        format!(
            "{} B; static RAM {} B; the `Controller<f32, 3, 6>` value is {} B",
            get("k3_controller_flash"),
            get("k3_controller_ram_static"),
            get("k3_controller_bytes")
        ),
        format!("<= {MAX_K3_CONTROLLER_FLASH} B (32 KiB)"),
        budget(num("k3_controller_flash"), MAX_K3_CONTROLLER_FLASH)
            && num("k3_controller_ram_static") == Some(0),
    ));
    rows3.push((
        "Double-precision routines, fused multiply-adds (controller build, tripod firmware)".into(),
        format!(
            "double: {} and {} ({}); fused: {} and {}",
            get("k3_size_ctrl_double_routines"),
            get("k3_grasp_fw_double_routines"),
            get("k3_size_ctrl_double_routine_names"),
            get("k3_size_ctrl_fused_mac"),
            get("k3_grasp_fw_fused_mac")
        ),
        "none".into(),
        num("k3_size_ctrl_double_routines") == Some(0)
            && num("k3_grasp_fw_double_routines") == Some(0)
            && num("k3_size_ctrl_fused_mac") == Some(0)
            && num("k3_grasp_fw_fused_mac") == Some(0),
    ));
    let agree3 = yes("k3_agree_bit_for_bit");
    rows3.push((
        "Agreement with the host f32 run (the same closed loop and min-max steps, same core code)"
            .into(),
        if agree3 {
            format!(
                "bit for bit: {} steps x {} words, FNV-1a {}",
                get("k3_agree_steps"),
                record::WORDS_3,
                get("k3_agree_host_fnv1a64")
            )
        } else {
            format!(
                "{} of {} steps differ, {} missing; digest host {} firmware {}",
                get("k3_agree_mismatched_steps"),
                get("k3_agree_steps"),
                get("k3_agree_missing"),
                get("k3_agree_host_fnv1a64"),
                get("k3_agree_firmware_fnv1a64")
            )
        },
        "bit for bit".into(),
        agree3,
    ));

    let ok = rows.iter().chain(rows3.iter()).all(|r| r.3)
        && yes("fw_exit_ok")
        && yes("count_exit_ok")
        && yes("pil_run_ok")
        && yes("k3_fw_exit_ok")
        && yes("k3_count_exit_ok");
    let mut md = String::new();
    let _ = writeln!(md, "# Firmware report: the controller on a Cortex-M4F\n");
    let _ = writeln!(
        md,
        "Written by `scripts/firmware` (do not edit). The paper scenario's f32 controller \
         (`grasp-core`, policy {}) runs on QEMU's `mps2-an386` (Cortex-M4F, FPU enabled by \
         cortex-m-rt: `{}`) over {} recorded states of the closed-loop run. Overall: **{}**.\n",
        get("policy"),
        get("fpu"),
        get("agree_samples"),
        if ok { "PASS" } else { "FAIL" }
    );
    budget_table(&mut md, &rows);
    let _ = writeln!(
        md,
        "\n## Three fingers (k = 3): the tripod controller\n\n\
         `Controller<f32, 3, 6>` built from the compiled table `gains::TRIPOD` \
         (scenarios/tripod.toml: three fingers lift a part against 9 N that no two of them could \
         hold, least squeeze with a 2 degree margin, 6 N per finger at most and 0.5 N at least) runs {} closed-loop steps \
         of 1 ms (`grasp-fw-tripod`; `firmware/src/tripod.rs`: the scenario's rigid body on its \
         springs under the commanded forces, 10 substeps a period) from rest towards the target \
         (y = {} m at the last step, target {} m). The min-max controller of the same grasp \
         (`GripPolicy::MinMax`) is stepped on {} consecutive states of that loop from step {} \
         on, with cold starts and with the warm start carried from step to step. \
         The host repeats the same loop in f32 (`host-ref tripod`) and compares every record.\n",
        get("k3_steps"),
        get("k3_final_y_m"),
        get("k3_target_y_m"),
        get("k3_minmax_steps"),
        get("k3_minmax_from")
    );
    budget_table(&mut md, &rows3);
    let _ = writeln!(
        md,
        "\nWhat the loop did (sources and statuses of the steps): least squeeze {} (status {}; a finger at the 6 N limit in {} \
         steps; largest friction angle of a finger that carries force {} degrees, a finger \
         left without force in {} finger-steps); min-max {} (status {}; largest angle {} \
         degrees); warm min-max {} (status {}).\n",
        get("k3_ls_sources"),
        get("k3_ls_statuses"),
        get("k3_ls_force_limited"),
        get("k3_ls_theta_max_deg"),
        get("k3_ls_unused_finger_steps"),
        get("k3_mm_sources"),
        get("k3_mm_statuses"),
        get("k3_mm_theta_max_deg"),
        get("k3_mmw_sources"),
        get("k3_mmw_statuses")
    );
    let fallbacks = get("k3_ls_sources")
        .split(',')
        .find_map(|kv| kv.strip_prefix("best_effort:"))
        .unwrap_or("0")
        .to_string();
    let _ = writeln!(
        md,
        "What the figures mean, at {CYCLES_PER_INSTR} cycles an instruction (a round figure for \
         a Cortex-M4F: most instructions take one cycle, loads, stores and branches more, flash \
         wait states add some):\n\n\
         - **Least squeeze (the scenario's policy)**: the worst step is {} ms at 100 MHz, and a \
         {LOOP_RATE_HZ} Hz loop fits from about {} MHz of clock (the controller alone; the \
         two-finger step, max {} instructions, needs {} MHz). One least-force linear program \
         a step: a few simplex pivots on a 6 x 18 tableau.\n\
         - **Min-max**: the worst step is {} ms at 100 MHz; a {LOOP_RATE_HZ} Hz loop would \
         need about {} MHz (common Cortex-M4F parts run at 64 to 180 MHz), and at 100 MHz the \
         min-max fits a loop of about {} Hz. The bisection on the friction angle solves up to \
         22 linear programs a step (the strip, the zero cone and 20 halvings in f32), which is \
         where the cost goes (profile below). For a 1 kHz loop on a Cortex-M4F the three-finger \
         policy is the least squeeze (the tripod scenario's). The least squeeze falls back to the min-max only when no force meets the margin \
         (`best_effort`: {} of the loop's steps); such a step costs the least-force program \
         plus a min-max step.\n\
         - **Warm start** (`Controller::step_warm`, `forces::distribute_warm`): the min-max \
         tries first the bracket of the previous step's angle moved on by its last change \
         (at least 0.088 degrees either side), then bisects inside it. On the same {} states: \
         mean {} instructions a step against {} cold ({} %), fewest {}, most {} (step {}; \
         step 0 is primed on the state before, with no change known yet, and a bracket that \
         misses the optimum costs up to one program more than a cold start). The largest friction angles lie within {} rad \
         of the f64 min-max (cold starts: {} rad; bisection tolerance {} rad, the rest is the \
         programs' f32 feasibility tolerance).\n\
         - **Stack**: the simplex tableau, sized for six fingers (9 x 33 f32, 1.2 KB), and \
         copies of its rows; within 4 KiB, above the two-finger step's 1 KiB budget, which the \
         two-finger controller keeps.\n",
        ms_at_100("k3_ls_instr_per_step_max"),
        mhz("k3_ls_instr_per_step_max"),
        get("instr_per_step_max"),
        mhz("instr_per_step_max"),
        ms_at_100("k3_mm_instr_per_step_max"),
        mhz("k3_mm_instr_per_step_max"),
        r.get("k3_mm_instr_per_step_max")
            .and_then(|v| v.parse::<f64>().ok())
            .map_or("?".into(), |i| format!("{:.0}", 100e6 / (i * CYCLES_PER_INSTR))),
        fallbacks,
        get("k3_minmax_steps"),
        get("k3_mmw_instr_per_step_mean"),
        get("k3_mm_instr_per_step_mean"),
        r.get("k3_mmw_instr_per_step_mean")
            .zip(r.get("k3_mm_instr_per_step_mean"))
            .and_then(|(w, c)| Some((w.parse::<f64>().ok()?, c.parse::<f64>().ok()?)))
            .map_or("?".into(), |(w, c)| format!("{:+.0}", 100.0 * (w / c - 1.0))),
        get("k3_mmw_instr_per_step_min"),
        get("k3_mmw_instr_per_step_max"),
        get("k3_mmw_instr_per_step_max_sample"),
        get("k3_mmw_theta_err_f64_max_rad"),
        get("k3_mm_theta_err_f64_max_rad"),
        get("k3_minmax_tolerance_rad"),
    );
    let _ = writeln!(md, "\n## How it is measured\n");
    let _ = writeln!(
        md,
        "- **Flash/RAM**: section sizes of two ELF files with the same runtime: `size-ctrl` \
         (builds the controller from `gains::PAPER` and steps it on opaque states) minus \
         `size-base` (runtime alone: {} B flash). Flash counts `.vector_table`, `.text`, \
         `.rodata` and the load image of `.data`. size-ctrl sections: {}.\n\
         - **Stack**: before each call the {} bytes below the stack pointer are painted; after \
         it, the lowest overwritten word gives the depth (the `step` frame and all it calls).\n\
         - **Instructions**: `qemu-system-arm {}` logs one line per executed instruction; the \
         host counts the lines between the `probe::step_begin` and `probe::step_end` markers \
         around each call, minus the markers' own {} instructions. {} trace lines.\n\
         - **Double precision**: symbol table of both ELF files.\n\
         - **Agreement**: the firmware prints one record of {} words (the f32 bit patterns of \
         all outputs, and source/status/limited) per sample; the host runs the same inputs \
         through the same core code (`firmware/host-ref`: no_std core with the Rust libm on \
         both sides) and compares every word. Basic operations and square roots are correctly \
         rounded on both, the transcendental functions are the same code, and there is no \
         fused multiply-add (row above), so the bits agree.\n",
        get("base_bin_flash"),
        get("ctrl_bin_sections"),
        get("k3_painted_bytes"),
        get("qemu_trace_flags"),
        get("instr_marker_overhead"),
        get("instr_trace_lines"),
        WORDS
    );
    let _ = writeln!(
        md,
        "- **PIL image**: `grasp-fw-pil` built for the paper scenario's table, sizes from its \
         section headers (`host-ref pil-elf`). A closed-loop lock-step run of {} samples \
         (QEMU with the same trace flags, UART0 on a Unix socket, `grasp-bridge`, `plant-sim`) \
         gives the instructions per step between the same markers, and the stack: the image \
         paints the free stack at boot and reports the deepest word overwritten in its stats \
         frame, which the bridge asks for at the end of the run (`firmware_stack_bytes` in its \
         pil-report). The high-water mark covers the whole run: start-up (`Controller::new`) and \
         every received byte, frame and step, with the receive interrupt on top.\n",
        get("pil_instr_steps")
    );
    let _ = writeln!(md, "## Profile by function (instructions per step, self)\n");
    for item in get("instr_profile").split(" | ") {
        let _ = writeln!(md, "- {item}");
    }
    for (title, key) in [
        ("three fingers, least squeeze", "k3_ls_instr_profile"),
        ("three fingers, min-max, cold start", "k3_mm_instr_profile"),
        ("three fingers, min-max, warm start", "k3_mmw_instr_profile"),
    ] {
        let _ = writeln!(
            md,
            "\n## Profile by function, {title} (instructions per step, self)\n"
        );
        for item in get(key).split(" | ") {
            let _ = writeln!(md, "- {item}");
        }
    }
    let _ = writeln!(
        md,
        "\n## Largest functions of the controller build (bytes)\n"
    );
    for item in get("ctrl_top_functions").split(" | ") {
        let _ = writeln!(md, "- {item}");
    }
    let _ = writeln!(md, "\nTool versions: {}; {}.", get("rustc"), get("qemu"));
    write(&out, md.as_bytes())?;
    for (m, v, b, pass) in &rows {
        eprintln!(
            "report: {} {m}: {v} (budget {b})",
            if *pass { "ok  " } else { "FAIL" }
        );
    }
    for (m, v, b, pass) in &rows3 {
        eprintln!(
            "report: {} k = 3: {m}: {v} (budget {b})",
            if *pass { "ok  " } else { "FAIL" }
        );
    }
    if !yes("fw_exit_ok")
        || !yes("count_exit_ok")
        || !yes("pil_run_ok")
        || !yes("k3_fw_exit_ok")
        || !yes("k3_count_exit_ok")
    {
        eprintln!("report: FAIL a firmware run did not exit with success");
    }
    eprintln!(
        "report: wrote {} ({})",
        out.display(),
        if ok { "PASS" } else { "FAIL" }
    );
    Ok(ok)
}
