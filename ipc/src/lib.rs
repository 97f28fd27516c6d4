//! Sensor and command samples exchanged between `rt-loop` (controller) and `plant-sim` (plant
//! simulator) over iceoryx2 shared memory.
//!
//! * [`messages`]: the fixed-size `#[repr(C)]` wire format and its validation, nothing else.
//! * [`link`]: the transport, [`PlantLink`] and [`ControllerLink`], built on the messages.

pub mod link;
pub mod messages;

pub use link::{
    cleanup_dead_nodes, quiet_transport_logs, unique_run_id, ControllerLink, LinkError, PlantLink,
    Topology, TransportError, WaitMode, COMMAND_BUFFER_SIZE, HISTORY_SIZE, SENSOR_BUFFER_SIZE,
    SPIN_CHECK_EVERY, TOPOLOGY_ENV,
};
pub use messages::{
    contact_flags_mask, slipping_bit, touching_bit, CommandSample, DecodeError, Header,
    SensorSample, CONTACT1_SLIPPING, CONTACT1_TOUCHING, CONTACT2_SLIPPING, CONTACT2_TOUCHING,
    END_OF_RUN, KIND_COMMAND, KIND_SENSOR, MAGIC, MAX_FINGERS, MIN_FINGERS, PROTOCOL_VERSION,
    SAFE_HOLD_FLAG, SLIPPING_SHIFT, TOUCHING_SHIFT, VERSION_OVERRIDE_ENV,
};
