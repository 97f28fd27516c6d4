//! rt-loop's loop (`control::serve`) with a three-finger controller, against a scripted plant in
//! a thread of this process (its own `PlantLink`): the commands carry three fingers, bit for bit
//! the controller's step of the scripted state; a plant with another number of contacts is
//! refused like one of another protocol version.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::Path;
use std::sync::atomic::AtomicBool;
use std::thread;
use std::time::Duration;

use grasp_config::{Scenario, TimingMode};
use grasp_core::controller::Controller;
use grasp_core::gains::TRIPOD;
use grasp_ipc::{
    touching_bit, unique_run_id, DecodeError, PlantLink, SensorSample, WaitMode, END_OF_RUN,
};
use grasp_records::EndReason;
use rt_loop::control::{self, LoopConfig, LoopError};
use rt_loop::supervisor::SupervisorConfig;

const WAIT: Duration = Duration::from_secs(20);

fn tripod() -> Scenario {
    Scenario::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/tripod.toml")).unwrap()
}

fn config(run_id: &str) -> LoopConfig {
    LoopConfig {
        run_id: run_id.to_owned(),
        wait: WaitMode::Event,
        peer_timeout: WAIT,
        cpu: None,
        fifo: None,
        supervisor: SupervisorConfig::from_scenario(&tripod(), TimingMode::Lockstep),
        exit_on_plant_loss: true,
        plant_loss_timeout: None,
    }
}

/// The scripted state of period `seq`: the part below its target, rising towards it.
fn state(seq: u64) -> [f64; 6] {
    let mut s = TRIPOD.target;
    let w = (-0.05 * seq as f64).exp();
    s[0] += 0.004 * w;
    s[2] -= 0.01 * w;
    s[3] = 0.02 * w;
    s[4] += 0.01 * w;
    s
}

#[test]
fn the_loop_runs_a_three_finger_controller_against_a_scripted_plant() {
    const PERIODS: u64 = 40;
    let run = unique_run_id();
    let plant_run = run.clone();
    let plant = thread::spawn(move || {
        let mut link = PlantLink::open(&plant_run, WaitMode::Event).unwrap();
        link.expect_count(3);
        link.wait_for_peer(WAIT).unwrap();
        let reference = Controller::new(&TRIPOD).unwrap();
        let touching = touching_bit(0) | touching_bit(1) | touching_bit(2);
        let mut held = 0;
        for seq in 0..PERIODS {
            let x = state(seq);
            link.send(SensorSample::new(
                seq,
                1_000 + seq * 1_000_000,
                x,
                touching,
                3,
            ))
            .unwrap();
            let c = link.recv_timeout(WAIT).unwrap().expect("a command");
            assert_eq!((c.seq, c.n_fingers, c.flags), (seq, 3, 0));
            let want = reference.step(&x).unwrap();
            assert_eq!(c.forces(), &want.forces_n, "period {seq}");
            assert_eq!(c.equilibrating(), &want.equilibrating_n);
            assert_eq!(&c.theta_rad[..3], &want.theta_rad);
            assert_eq!(c.grip_status, want.status as u8);
            held += u64::from(c.grip_status == 0);
            // Every finger carries load, upwards in sum (the part hangs on its springs).
            assert!(c.forces().iter().all(|f| f.is_finite()));
            let lift: f64 = c.forces().iter().skip(1).step_by(2).sum();
            assert!(lift > 0.0, "period {seq}: {:?}", c.forces());
        }
        link.send(SensorSample::new(
            PERIODS,
            1_000 + PERIODS * 1_000_000,
            state(PERIODS),
            END_OF_RUN,
            3,
        ))
        .unwrap();
        held
    });
    let ctrl = Controller::new(&TRIPOD).unwrap();
    let rep = control::serve(&ctrl, &config(&run), &AtomicBool::new(false)).unwrap();
    let held = plant.join().unwrap();
    assert_eq!(rep.end, EndReason::EndOfRun);
    assert_eq!(rep.cycles, PERIODS);
    assert_eq!(rep.rejected_samples(), 0);
    assert_eq!(rep.status.held, held);
    assert_eq!(held, PERIODS, "the tripod holds its part near the target");
}

#[test]
fn a_plant_with_another_number_of_contacts_is_refused_naming_both_counts() {
    let run = unique_run_id();
    let plant_run = run.clone();
    let plant = thread::spawn(move || {
        let mut link = PlantLink::open(&plant_run, WaitMode::Event).unwrap();
        link.wait_for_peer(WAIT).unwrap();
        // A two-contact plant for the three-finger controller.
        link.send(SensorSample::new(0, 1_000, state(0), 0, 2))
            .unwrap();
        // No command comes: the controller ends its loop and leaves.
        while link.peer_connected() {
            thread::sleep(Duration::from_millis(1));
        }
        link.try_recv().unwrap()
    });
    let ctrl = Controller::new(&TRIPOD).unwrap();
    let err = control::serve(&ctrl, &config(&run), &AtomicBool::new(false)).unwrap_err();
    let answer = plant.join().unwrap();
    assert!(answer.is_none(), "{answer:?}");
    match &err {
        LoopError::ProtocolMismatch(e) => assert_eq!(
            *e,
            DecodeError::CountMismatch {
                field: "n_contacts",
                expected: 3,
                found: 2
            }
        ),
        other => panic!("expected a protocol refusal, got {other:?}"),
    }
    assert_eq!(
        err.to_string(),
        "refusing the plant's samples: finger count mismatch: this side's scenario has 3 \
         contacts, peer sent n_contacts = 2"
    );
}
