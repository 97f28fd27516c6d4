//! `grasp-pil-compare`: the host f64 controller against the PIL firmware's f32 one, from two
//! grasp-demo output folders of the same scenario (`--controller host` and `--controller mcu`,
//! lock-step). Prints the README's tables (Markdown) and writes the overlay figure.
//!
//!   grasp-pil-compare --host out/pil-host --mcu out/pil-mcu --figure-dir docs
//!
//! `scripts/pil-figures` runs both demos and this.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::Parser;
use grasp_demo::plot;
use grasp_records::{RunFigures, Summary};
use serde_json::Value;

/// Host f64 against MCU f32 on one scenario: tables and the overlay figure.
#[derive(Parser, Debug)]
#[command(version, verbatim_doc_comment)]
struct Args {
    /// grasp-demo output folder of the host run.
    #[arg(long)]
    host: PathBuf,
    /// grasp-demo output folder of the MCU run.
    #[arg(long)]
    mcu: PathBuf,
    /// Write `pil_host_vs_mcu.{png,svg}` here.
    #[arg(long)]
    figure_dir: Option<PathBuf>,
}

fn load(dir: &Path) -> Result<(Summary, Vec<grasp_records::TrajectoryRow>, Value), String> {
    let s: Summary =
        grasp_records::read_json(&dir.join("summary.json")).map_err(|e| e.to_string())?;
    let rows = grasp_records::read_trajectory(&dir.join("optimized/trajectory.csv"))
        .map_err(|e| e.to_string())?;
    let p = dir.join("optimized/pil-report.json");
    let pil = match std::fs::read_to_string(&p) {
        Ok(t) => serde_json::from_str(&t).map_err(|e| format!("{}: {e}", p.display()))?,
        Err(_) => Value::Null,
    };
    Ok((s, rows, pil))
}

fn settle(f: &RunFigures) -> String {
    f.settling_time_s
        .map_or("never".into(), |t| format!("{t:.3} s"))
}

fn run(a: &Args) -> Result<(), String> {
    let (hs, hr, _) = load(&a.host)?;
    let (ms, mr, pil) = load(&a.mcu)?;
    if hs.scenario != ms.scenario {
        return Err(format!(
            "different scenarios: {} and {}",
            hs.scenario, ms.scenario
        ));
    }
    let (h, m) = (&hs.optimized, &ms.optimized);
    let pose = |f: &RunFigures| {
        format!(
            "{:.8}, {:.8}, {:.1e}",
            f.final_state[0], f.final_state[2], f.final_state[4]
        )
    };
    let pose_diff = [0, 2, 4]
        .iter()
        .map(|&j| (h.final_state[j] - m.final_state[j]).abs())
        .fold(0.0, f64::max);
    println!(
        "| scenario '{}', lock-step | host rt-loop (f64) | PIL firmware (f32) | difference |",
        hs.scenario
    );
    println!("|---|---|---|---|");
    println!("| settling time | {} | {} | |", settle(h), settle(m));
    println!(
        "| largest friction angle | {:.4} deg | {:.4} deg | {:.1e} deg |",
        h.max_friction_angle_deg,
        m.max_friction_angle_deg,
        (h.max_friction_angle_deg - m.max_friction_angle_deg).abs()
    );
    let angles = |f: &RunFigures| {
        f.final_friction_angles_deg
            .iter()
            .map(|a| format!("{a:.4}"))
            .collect::<Vec<_>>()
            .join(" / ")
    };
    println!("| final angles | {} deg | {} deg | |", angles(h), angles(m));
    println!(
        "| k final (min) | {:.4} ({:.4}) N | {:.4} ({:.4}) N | {:.1e} N |",
        h.k_n.r#final,
        h.k_n.min,
        m.k_n.r#final,
        m.k_n.min,
        (h.k_n.r#final - m.k_n.r#final).abs()
    );
    println!(
        "| final pose x, y, phi | {} | {} | {pose_diff:.1e} (largest) |",
        pose(h),
        pose(m)
    );
    println!(
        "| contact losses / slip events | {} / {} | {} / {} | |",
        h.contact_losses, h.slip_events, m.contact_losses, m.slip_events
    );
    println!(
        "| round trip seen by plant-sim, p50 / p99 / max | {:.1} / {:.1} / {:.0} us | {:.1} / {:.1} / {:.0} us | |",
        h.latency_us.p50,
        h.latency_us.p99,
        h.latency_us.max,
        m.latency_us.p50,
        m.latency_us.p99,
        m.latency_us.max
    );
    let num = |k: &str| pil.pointer(k).and_then(Value::as_f64).unwrap_or(f64::NAN);
    println!(
        "| samples per second (lock-step) | - | {:.0} | |",
        num("/samples_per_s")
    );
    let (to, from) = (num("/sensor_frame_bytes"), num("/command_frame_bytes"));
    println!(
        "\nFrames: {to} B to the firmware, {from} B back; at 1 kHz {:.0} B/s and {:.0} B/s \
         ({:.0} kbit/s on an 8N1 UART, both directions).",
        to * 1000.0,
        from * 1000.0,
        (to + from) * 10.0
    );
    if let Some(dir) = &a.figure_dir {
        let files = plot::write_comparison(
            dir,
            "pil_host_vs_mcu",
            (&hr, "host f64"),
            (&mr, "MCU f32 (QEMU)"),
            &format!(
                "scenario '{}', lock-step · host rt-loop (solid) and PIL firmware (dashed)",
                hs.scenario
            ),
        )
        .map_err(|e| e.to_string())?;
        for f in files {
            eprintln!("wrote {}", f.display());
        }
    }
    Ok(())
}

fn main() -> ExitCode {
    let a = Args::parse();
    match run(&a) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("grasp-pil-compare: error: {e}");
            ExitCode::from(1)
        }
    }
}
