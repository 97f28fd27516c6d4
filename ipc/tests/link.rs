//! Link tests between two threads of this process (each thread opens its own link: ports of
//! `ipc::Service` are not `Send`). Every test uses its own run id.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::thread;
use std::time::{Duration, Instant};

use grasp_ipc::{
    cleanup_dead_nodes, unique_run_id, CommandSample, ControllerLink, DecodeError, LinkError,
    PlantLink, SensorSample, WaitMode, CONTACT1_TOUCHING, END_OF_RUN, PROTOCOL_VERSION,
};

const PEER_WAIT: Duration = Duration::from_secs(20);
const RECV_WAIT: Duration = Duration::from_secs(10);

fn state_for(seq: u64) -> [f64; 6] {
    let x = seq as f64;
    [x, 0.5 * x, -x, 1.0, 0.01 * x, -0.5]
}

fn answer(s: &SensorSample) -> CommandSample {
    let mut c = CommandSample::new(s.seq, 2);
    c.forces_n[..4].copy_from_slice(&[2.0 * s.state[0], 1.0, -2.0 * s.state[0], 1.0]);
    c.equilibrating_n[..4].copy_from_slice(&[0.0, 1.0, 0.0, 1.0]);
    c.k_n = s.state[1];
    c.compute_ns = 1234;
    c.grip_status = 1;
    c
}

fn summarize(label: &str, mut rtts: Vec<Duration>) {
    rtts.sort();
    if rtts.is_empty() {
        return;
    }
    let pick = |q: f64| rtts[((rtts.len() - 1) as f64 * q) as usize];
    eprintln!(
        "[{label}] round trip over {} samples: min {:?}, median {:?}, p99 {:?}, max {:?}",
        rtts.len(),
        rtts[0],
        pick(0.5),
        pick(0.99),
        rtts[rtts.len() - 1]
    );
}

/// Plant in a thread, controller in the test thread; returns the plant's round-trip times.
fn round_trip(plant_mode: WaitMode, controller_mode: WaitMode, n: u64) -> Vec<Duration> {
    let run = unique_run_id();
    let plant_run = run.clone();
    let plant = thread::spawn(move || -> Result<Vec<Duration>, LinkError> {
        let mut link = PlantLink::open(&plant_run, plant_mode)?;
        assert_eq!(link.run_id(), plant_run);
        assert_eq!(link.wait_mode(), plant_mode);
        link.wait_for_peer(PEER_WAIT)?;
        assert!(link.peer_connected());
        assert!(link.peer_alive());
        let mut rtts = Vec::with_capacity(n as usize);
        for seq in 0..n {
            let t0 = Instant::now();
            link.send(SensorSample::new(
                seq,
                seq * 1_000_000,
                state_for(seq),
                CONTACT1_TOUCHING,
                2,
            ))?;
            let cmd = link
                .recv_timeout(RECV_WAIT)?
                .expect("command before timeout");
            rtts.push(t0.elapsed());
            assert_eq!(cmd.seq, seq);
            assert_eq!(cmd.forces_n[0], 2.0 * seq as f64);
            assert_eq!(cmd.k_n, 0.5 * seq as f64);
            assert_eq!(cmd.compute_ns, 1234);
        }
        link.send(SensorSample::new(n, n * 1_000_000, [0.0; 6], END_OF_RUN, 2))?;
        // The controller drops its link after the end-of-run sample.
        match link.recv_timeout(RECV_WAIT) {
            Err(LinkError::PeerGone) => {}
            other => panic!("expected PeerGone after the controller left, got {other:?}"),
        }
        assert!(!link.peer_connected());
        assert!(!link.peer_alive());
        Ok(rtts)
    });

    let mut link = ControllerLink::open(&run, controller_mode).unwrap();
    link.wait_for_peer(PEER_WAIT).unwrap();
    let mut expected = 0;
    loop {
        let s = link
            .recv_timeout(RECV_WAIT)
            .unwrap()
            .expect("sensor sample before timeout");
        assert_eq!(s.seq, expected);
        expected += 1;
        if s.is_end_of_run() {
            break;
        }
        assert_eq!(s.state, state_for(s.seq));
        assert_eq!(s.header.version, PROTOCOL_VERSION);
        link.send(answer(&s)).unwrap();
    }
    assert_eq!(expected, n + 1);
    drop(link);
    plant.join().expect("plant thread").unwrap()
}

#[test]
fn round_trip_busy_poll() {
    let rtts = round_trip(WaitMode::BusyPoll, WaitMode::BusyPoll, 2000);
    summarize("busy-poll", rtts);
}

#[test]
fn round_trip_event() {
    let rtts = round_trip(WaitMode::Event, WaitMode::Event, 2000);
    summarize("event", rtts);
}

#[test]
fn round_trip_mixed_wait_modes() {
    round_trip(WaitMode::BusyPoll, WaitMode::Event, 200);
    round_trip(WaitMode::Event, WaitMode::BusyPoll, 200);
}

/// Samples sent before the peer connected are delivered from the history.
#[test]
fn early_samples_are_not_lost() {
    for mode in [WaitMode::BusyPoll, WaitMode::Event] {
        let run = unique_run_id();
        let mut plant = PlantLink::open(&run, mode).unwrap();
        plant
            .send(SensorSample::new(0, 0, state_for(0), 0, 2))
            .unwrap();
        plant
            .send(SensorSample::new(1, 1, state_for(1), 0, 2))
            .unwrap();

        let controller_run = run.clone();
        let controller = thread::spawn(move || {
            let mut link = ControllerLink::open(&controller_run, mode).unwrap();
            let mut seqs = Vec::new();
            while seqs.len() < 2 {
                let s = link
                    .recv_timeout(RECV_WAIT)
                    .unwrap()
                    .expect("history sample");
                seqs.push(s.seq);
            }
            link.send(CommandSample::new(1, 2)).unwrap();
            // Stay until the plant has read the command.
            while link.peer_connected() {
                thread::sleep(Duration::from_millis(1));
            }
            seqs
        });

        // The plant does not call wait_for_peer: recv_timeout itself pushes the history to
        // the late subscriber.
        let t0 = Instant::now();
        let cmd = plant.recv_timeout(RECV_WAIT).unwrap().expect("command");
        assert_eq!(cmd.seq, 1);
        // An event-mode controller must be woken when the history reaches it, not sit out
        // its whole timeout.
        assert!(
            t0.elapsed() < RECV_WAIT / 2,
            "mode {mode:?}: {:?}",
            t0.elapsed()
        );
        drop(plant);
        assert_eq!(controller.join().unwrap(), vec![0, 1], "mode {mode:?}");
    }
}

/// Invalid samples sent through the link are rejected by the receiver (typed error, no
/// panic), and the link keeps working afterwards.
#[test]
fn invalid_samples_are_rejected_through_the_link() {
    let run = unique_run_id();
    let mut plant = PlantLink::open(&run, WaitMode::BusyPoll).unwrap();
    let controller_run = run.clone();
    let controller = thread::spawn(move || {
        let mut link = ControllerLink::open(&controller_run, WaitMode::Event).unwrap();
        link.expect_count(2);
        link.wait_for_peer(PEER_WAIT).unwrap();
        let mut results = Vec::new();
        // Two batches: the sensor buffer holds four samples.
        for batch in [3, 2] {
            for _ in 0..batch {
                results.push(link.recv_timeout(RECV_WAIT));
            }
            link.send(CommandSample::new(99, 2)).unwrap();
        }
        while link.peer_connected() {
            thread::sleep(Duration::from_millis(1));
        }
        results
    });
    plant.wait_for_peer(PEER_WAIT).unwrap();

    let mut nan = SensorSample::new(0, 0, state_for(0), 0, 2);
    nan.state[2] = f64::NAN;
    let mut other_version = SensorSample::new(1, 0, state_for(1), 0, 2);
    other_version.header.version = 1;
    let mut bad_magic = SensorSample::new(2, 0, state_for(2), 0, 2);
    bad_magic.header.magic = 0x1234_5678;
    let three_contacts = SensorSample::new(3, 0, state_for(3), 0, 3);
    let good = SensorSample::new(4, 0, state_for(4), 0, 2);
    for batch in [
        &[nan, other_version, bad_magic][..],
        &[three_contacts, good],
    ] {
        for s in batch {
            plant.send(*s).unwrap();
        }
        let cmd = plant.recv_timeout(RECV_WAIT).unwrap().expect("command");
        assert_eq!(cmd.seq, 99);
    }
    drop(plant);

    let results = controller.join().unwrap();
    assert_eq!(
        results[0],
        Err(LinkError::Decode(DecodeError::NonFinite {
            field: "state",
            index: 2
        }))
    );
    let mismatch = results[1].clone().unwrap_err();
    assert_eq!(
        mismatch,
        LinkError::Decode(DecodeError::VersionMismatch {
            expected: 2,
            found: 1
        })
    );
    assert!(mismatch
        .to_string()
        .contains("protocol version mismatch: this build speaks 2, peer sent 1"));
    assert_eq!(
        results[2],
        Err(LinkError::Decode(DecodeError::BadMagic {
            found: 0x1234_5678
        }))
    );
    assert_eq!(
        results[3],
        Err(LinkError::Decode(DecodeError::CountMismatch {
            field: "n_contacts",
            expected: 2,
            found: 3
        }))
    );
    assert_eq!(results[4].clone().unwrap().unwrap(), good);
}

/// Two runs with different ids never see each other's samples.
#[test]
fn different_run_ids_do_not_cross() {
    let run_a = unique_run_id();
    let run_b = unique_run_id();
    assert_ne!(run_a, run_b);
    let mut plant_a = PlantLink::open(&run_a, WaitMode::BusyPoll).unwrap();
    let mut controller_b = ControllerLink::open(&run_b, WaitMode::Event).unwrap();
    plant_a
        .send(SensorSample::new(0, 0, state_for(0), 0, 2))
        .unwrap();
    assert!(!plant_a.peer_connected());
    assert!(!controller_b.peer_connected());
    assert_eq!(
        controller_b.recv_timeout(Duration::from_millis(100)),
        Ok(None)
    );
    assert_eq!(plant_a.try_recv(), Ok(None));
    match controller_b.wait_for_peer(Duration::from_millis(50)) {
        Err(LinkError::PeerTimeout { waited }) => assert_eq!(waited, Duration::from_millis(50)),
        other => panic!("expected PeerTimeout, got {other:?}"),
    }
}

/// A third process (here: node) cannot join a running pair.
#[test]
fn a_second_controller_for_the_same_run_is_refused() {
    let run = unique_run_id();
    let _plant = PlantLink::open(&run, WaitMode::BusyPoll).unwrap();
    let _controller = ControllerLink::open(&run, WaitMode::BusyPoll).unwrap();
    match ControllerLink::open(&run, WaitMode::BusyPoll) {
        Err(e @ LinkError::Setup { .. }) => eprintln!("refused as expected: {e}"),
        other => panic!("expected a setup error, got {other:?}"),
    }
}

#[test]
fn busy_poll_timeout_is_honoured() {
    let run = unique_run_id();
    let mut controller = ControllerLink::open(&run, WaitMode::BusyPoll).unwrap();
    let t0 = Instant::now();
    assert_eq!(controller.recv_timeout(Duration::from_millis(20)), Ok(None));
    let waited = t0.elapsed();
    assert!(waited >= Duration::from_millis(20), "{waited:?}");
    assert!(waited < Duration::from_secs(2), "{waited:?}");
}

#[test]
fn event_timeout_is_honoured() {
    let run = unique_run_id();
    let mut plant = PlantLink::open(&run, WaitMode::Event).unwrap();
    let t0 = Instant::now();
    assert_eq!(plant.recv_timeout(Duration::from_millis(30)), Ok(None));
    let waited = t0.elapsed();
    assert!(waited >= Duration::from_millis(30), "{waited:?}");
    assert!(waited < Duration::from_secs(2), "{waited:?}");
}

#[test]
fn invalid_run_ids_are_refused() {
    let too_long = "x".repeat(65);
    for bad in ["", "a/b", "run id", "ünï", too_long.as_str()] {
        match PlantLink::open(bad, WaitMode::BusyPoll) {
            Err(LinkError::InvalidRunId { run_id }) => assert_eq!(run_id, bad),
            other => panic!("expected InvalidRunId for {bad:?}, got {other:?}"),
        }
    }
}

#[test]
fn cleanup_dead_nodes_does_not_fail() {
    let first = cleanup_dead_nodes();
    let second = cleanup_dead_nodes();
    eprintln!("cleaned {first} then {second} dead nodes");
}

#[test]
fn outgoing_version_defaults_to_protocol_version() {
    // The override test hook is exercised in tests/cross_process.rs (env set in a child only).
    let link = ControllerLink::open(&unique_run_id(), WaitMode::BusyPoll).unwrap();
    assert_eq!(link.outgoing_version(), PROTOCOL_VERSION);
}

/// A plant that stalls for 64 periods right after a sample finds the answer first, though the
/// controller has sent a heartbeat every period since (the command buffer); a controller that
/// stalls finds only the newest sensor samples (the sensor buffer), oldest first.
#[test]
fn a_stalled_reader_keeps_the_answer_and_the_newest_sensor_samples() {
    use grasp_ipc::SENSOR_BUFFER_SIZE;
    use std::sync::mpsc::channel;
    const STALL_PERIODS: usize = 64;
    let run = unique_run_id();
    let mut plant = PlantLink::open(&run, WaitMode::BusyPoll).unwrap();
    let controller_run = run.clone();
    let (ready_tx, ready_rx) = channel();
    let (go_tx, go_rx) = channel::<()>();
    let (seqs_tx, seqs_rx) = channel();
    let controller = thread::spawn(move || {
        let mut link = ControllerLink::open(&controller_run, WaitMode::BusyPoll).unwrap();
        link.wait_for_peer(PEER_WAIT).unwrap();
        let s = link.recv_timeout(RECV_WAIT).unwrap().expect("sample 0");
        link.send(answer(&s)).unwrap();
        for _ in 1..STALL_PERIODS {
            let mut hb = CommandSample::new(s.seq, 2);
            hb.flags = 1;
            link.send(hb).unwrap();
        }
        ready_tx.send(()).unwrap();
        // Stalled while the plant sends more than the sensor buffer holds.
        go_rx.recv().unwrap();
        let mut seqs = Vec::new();
        while let Some(s) = link.try_recv().unwrap() {
            seqs.push(s.seq);
        }
        seqs_tx.send(seqs).unwrap();
        while link.peer_connected() {
            thread::sleep(Duration::from_millis(1));
        }
    });
    plant.wait_for_peer(PEER_WAIT).unwrap();
    plant
        .send(SensorSample::new(0, 1, state_for(0), 0, 2))
        .unwrap();
    ready_rx.recv().unwrap();
    let first = plant.try_recv().unwrap().expect("the answer");
    assert_eq!(
        (first.seq, first.flags),
        (0, 0),
        "the answer was overwritten"
    );
    let mut heartbeats = 0;
    while let Some(c) = plant.try_recv().unwrap() {
        assert_eq!((c.seq, c.flags), (0, 1));
        heartbeats += 1;
    }
    assert_eq!(heartbeats, STALL_PERIODS - 1);
    let n = SENSOR_BUFFER_SIZE as u64 + 3;
    for seq in 1..=n {
        plant
            .send(SensorSample::new(seq, seq + 1, state_for(seq), 0, 2))
            .unwrap();
    }
    go_tx.send(()).unwrap();
    let seqs = seqs_rx.recv_timeout(RECV_WAIT).unwrap();
    drop(plant);
    controller.join().unwrap();
    let want: Vec<u64> = (n + 1 - SENSOR_BUFFER_SIZE as u64..=n).collect();
    assert_eq!(seqs, want);
}
