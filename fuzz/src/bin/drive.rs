//! `drive`: the fuzz checks of `grasp_fuzz` on a stable toolchain, without libFuzzer.
//!
//! A seeded, coverage-less random driver: each input is random bytes, a mutation of a seed or
//! corpus file (`fuzz/seeds/<target>/*`, `fuzz/corpus/<target>/*`: byte flips, inserts,
//! deletes, splices, repeated chunks), or a string of "interesting number" selectors. A panic is caught, the input is written to
//! `fuzz/artifacts/<target>/crash-<seed>-<n>` and the driver exits with status 1; replay it
//! with `drive --replay FILE TARGET`.
//!
//!   drive [--seconds S] [--seed N] [TARGET...]     (default: 10 s per target, all targets)
//!   drive --replay FILE TARGET

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

type Check = fn(&[u8]);

const TARGETS: [(&str, Check); 6] = [
    ("minmax", grasp_fuzz::minmax),
    ("controller_step", grasp_fuzz::controller_step),
    ("scenario_parse", grasp_fuzz::scenario_parse),
    ("decode", grasp_fuzz::decode),
    ("supervisor", grasp_fuzz::supervisor),
    ("pil_decode", grasp_fuzz::pil_decode),
];

struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

/// The committed seeds and regressions (`fuzz/seeds/<target>`, `fuzz/regressions/<target>`)
/// and whatever libFuzzer left in
/// `fuzz/corpus/<target>`.
fn corpus(dir: &Path, target: &str) -> Vec<Vec<u8>> {
    let mut v = Vec::new();
    for sub in ["seeds", "regressions", "corpus"] {
        if let Ok(rd) = std::fs::read_dir(dir.join(sub).join(target)) {
            for e in rd.flatten() {
                if let Ok(b) = std::fs::read(e.path()) {
                    v.push(b);
                }
            }
        }
    }
    v
}

fn mutate(rng: &mut Rng, base: &[u8]) -> Vec<u8> {
    let mut v = base.to_vec();
    for _ in 0..=rng.below(8) {
        let len = v.len();
        match rng.below(6) {
            0 if len > 0 => {
                let i = rng.below(len);
                v[i] ^= 1 << rng.below(8);
            }
            1 => {
                let i = rng.below(len + 1);
                v.insert(i, rng.next() as u8);
            }
            2 if len > 0 => {
                let i = rng.below(len);
                let n = rng.below(16).min(len - i);
                v.drain(i..i + n);
            }
            3 if len > 0 => {
                let i = rng.below(len);
                v[i] = b"0123456789.-+eE[]=\"\n, naifNAI"[rng.below(29)];
            }
            4 if len > 0 => {
                let a = rng.below(len);
                let n = rng.below(32).min(len - a);
                let chunk: Vec<u8> = v[a..a + n].to_vec();
                let at = rng.below(v.len() + 1);
                v.splice(at..at, chunk);
            }
            _ => {}
        }
    }
    v
}

fn input(rng: &mut Rng, seeds: &[Vec<u8>]) -> Vec<u8> {
    match rng.below(4) {
        0 if !seeds.is_empty() => {
            let s = &seeds[rng.below(seeds.len())];
            mutate(rng, s)
        }
        1 => {
            // Selector bytes that pick special values and small numbers.
            let n = rng.below(400);
            (0..n)
                .map(|_| {
                    let b = rng.next() as u8;
                    if rng.below(2) == 0 {
                        b & !3
                    } else {
                        b
                    }
                })
                .collect()
        }
        _ => {
            let n = rng.below(512);
            (0..n).map(|_| rng.next() as u8).collect()
        }
    }
}

fn fuzz_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).to_path_buf()
}

fn run(target: &str, check: Check, seconds: f64, seed: u64) -> Result<u64, String> {
    let dir = fuzz_dir();
    let seeds = corpus(&dir, target);
    let mut rng = Rng(seed ^ target.len() as u64 ^ 0x5EED);
    let until = Instant::now() + Duration::from_secs_f64(seconds);
    let mut n = 0u64;
    for s in &seeds {
        check(s);
    }
    while Instant::now() < until {
        for _ in 0..64 {
            let data = input(&mut rng, &seeds);
            if std::panic::catch_unwind(|| check(&data)).is_err() {
                let out = dir.join("artifacts").join(target);
                let _ = std::fs::create_dir_all(&out);
                let p = out.join(format!("crash-{seed}-{n}"));
                let _ = std::fs::write(&p, &data);
                return Err(format!(
                    "{target}: check failed after {n} inputs; input saved to {} (replay: drive --replay {} {target})",
                    p.display(),
                    p.display()
                ));
            }
            n += 1;
        }
    }
    Ok(n)
}

fn main() -> std::process::ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut seconds = 10.0;
    let mut seed = 1u64;
    let mut names = Vec::new();
    let mut i = 0;
    while i < args.len() {
        match args[i].as_str() {
            "--seconds" => {
                i += 1;
                seconds = args.get(i).and_then(|s| s.parse().ok()).unwrap_or(seconds);
            }
            "--seed" => {
                i += 1;
                seed = args.get(i).and_then(|s| s.parse().ok()).unwrap_or(seed);
            }
            "--replay" => {
                let (Some(file), Some(t)) = (args.get(i + 1), args.get(i + 2)) else {
                    eprintln!("usage: drive --replay FILE TARGET");
                    return std::process::ExitCode::from(2);
                };
                let data = std::fs::read(file).unwrap_or_default();
                match TARGETS.iter().find(|(n, _)| n == t) {
                    Some((_, check)) => check(&data),
                    None => {
                        eprintln!("unknown target {t}");
                        return std::process::ExitCode::from(2);
                    }
                }
                eprintln!("{t}: {file} passes");
                return std::process::ExitCode::SUCCESS;
            }
            "-h" | "--help" => {
                eprintln!("usage: drive [--seconds S] [--seed N] [TARGET...] | drive --replay FILE TARGET");
                eprintln!(
                    "targets: {}",
                    TARGETS.iter().map(|t| t.0).collect::<Vec<_>>().join(", ")
                );
                return std::process::ExitCode::SUCCESS;
            }
            t => names.push(t.to_string()),
        }
        i += 1;
    }
    // A failing check prints its panic; keep it, the driver then reports where the input is.
    for (name, check) in TARGETS {
        if !names.is_empty() && !names.iter().any(|n| n == name) {
            continue;
        }
        let t0 = Instant::now();
        match run(name, check, seconds, seed) {
            Ok(n) => eprintln!(
                "drive: {name}: {n} inputs in {:.1} s ({:.0}/s), no failure",
                t0.elapsed().as_secs_f64(),
                n as f64 / t0.elapsed().as_secs_f64().max(1e-9)
            ),
            Err(e) => {
                eprintln!("drive: {e}");
                return std::process::ExitCode::FAILURE;
            }
        }
    }
    std::process::ExitCode::SUCCESS
}
