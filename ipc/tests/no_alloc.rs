//! Counts heap allocations on the steady-state sample path (`send`, `try_recv`,
//! `recv_timeout`) in both wait modes with a counting global allocator. This binary holds only
//! this test so that nothing else allocates while counting.
//!
//! grasp-ipc itself allocates nothing per sample, and neither does receiving or waiting.
//! iceoryx2 0.10 however allocates one small object in every `Publisher::loan_uninit` (the
//! reference-counted state of the loaned chunk, `ChunkMutSharedState`, 48 bytes); there is no
//! loan-free send in 0.10. The test pins that down: one allocation per sent sample, so any new
//! allocation on the path fails it. A link loans the chunk of its next send ahead, while it
//! waits for a sample (or in the send when it did not wait), so the counting window may hold
//! one loan more or less per side than it holds sends: 2 at most, against the 2000 a new
//! per-sample allocation would add.

// A global allocator needs `unsafe impl GlobalAlloc`; it only forwards to `System`.
#![allow(unsafe_code)]
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Barrier;
use std::thread;
use std::time::Duration;

use grasp_ipc::{
    unique_run_id, CommandSample, ControllerLink, PlantLink, SensorSample, WaitMode, END_OF_RUN,
};

struct Counting;

static COUNTING: AtomicBool = AtomicBool::new(false);
static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

// SAFETY: forwards every call unchanged to the system allocator; only counts.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if COUNTING.load(Ordering::Relaxed) {
            ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        }
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if COUNTING.load(Ordering::Relaxed) {
            ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        }
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

const WARM_UP: u64 = 200;
const COUNTED: u64 = 2000;
const WAIT: Duration = Duration::from_secs(20);

fn run(mode: WaitMode) -> usize {
    let run = unique_run_id();
    let plant_run = run.clone();
    // Both sides are warmed up and connected before counting starts, and both have finished
    // their counted iterations before it stops.
    let start = std::sync::Arc::new(Barrier::new(2));
    let stop = std::sync::Arc::new(Barrier::new(2));
    let stopped = std::sync::Arc::new(Barrier::new(2));
    let (plant_start, plant_stop, plant_stopped) = (start.clone(), stop.clone(), stopped.clone());

    let plant = thread::spawn(move || {
        let mut link = PlantLink::open(&plant_run, mode).unwrap();
        link.wait_for_peer(WAIT).unwrap();
        let mut state = [0.0; 6];
        for seq in 0..WARM_UP + COUNTED {
            if seq == WARM_UP {
                plant_start.wait();
                COUNTING.store(true, Ordering::SeqCst);
            }
            state[0] = seq as f64;
            link.send(SensorSample::new(seq, seq, state, 0, 2)).unwrap();
            let cmd = link.recv_timeout(WAIT).unwrap().unwrap();
            assert_eq!(cmd.seq, seq);
        }
        plant_stop.wait();
        // Counting is off once the controller passes `stopped`.
        plant_stopped.wait();
        link.send(SensorSample::new(0, 0, state, END_OF_RUN, 2))
            .unwrap();
        // Keep the link until the controller has seen the end of the run.
        while link.peer_connected() {
            thread::sleep(Duration::from_millis(1));
        }
    });

    let mut link = ControllerLink::open(&run, mode).unwrap();
    link.wait_for_peer(WAIT).unwrap();
    for seq in 0..WARM_UP + COUNTED {
        if seq == WARM_UP {
            start.wait();
        }
        let s = link.recv_timeout(WAIT).unwrap().unwrap();
        assert_eq!(s.seq, seq);
        let mut c = CommandSample::new(s.seq, 2);
        c.forces_n[0] = s.state[0];
        link.send(c).unwrap();
    }
    stop.wait();
    COUNTING.store(false, Ordering::SeqCst);
    let counted = ALLOCATIONS.swap(0, Ordering::SeqCst);
    stopped.wait();
    let end = link.recv_timeout(WAIT).unwrap().unwrap();
    assert!(end.is_end_of_run());
    drop(link);
    plant.join().unwrap();
    counted
}

#[test]
fn sample_path_allocates_only_inside_the_iceoryx2_loan() {
    for mode in [WaitMode::BusyPoll, WaitMode::Event] {
        let allocations = run(mode);
        eprintln!("{mode:?}: {allocations} allocations in {COUNTED} round trips");
        // One per `send` on each side (the iceoryx2 loan), nothing else; each side's loan for
        // its first or next send may fall on either side of the window's edges.
        let sends = 2 * COUNTED;
        assert!(
            (sends - 2..=sends + 2).contains(&(allocations as u64)),
            "{mode:?}: {allocations} allocations for {sends} sends"
        );
    }
}
