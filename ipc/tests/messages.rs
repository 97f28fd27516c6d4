//! Wire format and validation of the samples.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use grasp_ipc::{
    CommandSample, DecodeError, Header, SensorSample, CONTACT1_TOUCHING, END_OF_RUN, KIND_COMMAND,
    KIND_SENSOR, MAGIC, PROTOCOL_VERSION,
};

fn sensor() -> SensorSample {
    SensorSample::new(7, 1_000, [0.1, 0.0, 0.2, 0.0, 0.3, 0.0], CONTACT1_TOUCHING)
}

fn command() -> CommandSample {
    let mut c = CommandSample::new(7);
    c.forces_n = [1.0, 2.0, -1.0, 2.0];
    c.equilibrating_n = [0.5, 2.0, -0.5, 2.0];
    c.k_n = 0.5;
    c.theta_before_rad = [0.1, 0.1];
    c.theta_rad = [0.05, 0.05];
    c
}

#[test]
fn magic_is_grsp_little_endian() {
    assert_eq!(MAGIC.to_le_bytes(), *b"GRSP");
    assert_eq!(PROTOCOL_VERSION, 1);
}

#[test]
fn layout_is_fixed() {
    assert_eq!(core::mem::size_of::<Header>(), 8);
    assert_eq!(core::mem::size_of::<SensorSample>(), 80);
    assert_eq!(core::mem::size_of::<CommandSample>(), 128);
}

#[test]
fn constructors_fill_the_header() {
    let s = sensor();
    assert_eq!(s.header, Header::new(KIND_SENSOR));
    assert_eq!(s.header.magic, MAGIC);
    assert_eq!(s.header.version, PROTOCOL_VERSION);
    assert_eq!(s.seq, 7);
    assert!(!s.is_end_of_run());
    assert!(SensorSample::new(0, 0, [0.0; 6], END_OF_RUN).is_end_of_run());

    let c = CommandSample::new(9);
    assert_eq!(c.header, Header::new(KIND_COMMAND));
    assert_eq!(c.seq, 9);
    assert_eq!(c.validate(), Ok(()));
}

#[test]
fn valid_samples_pass() {
    assert_eq!(sensor().validate(), Ok(()));
    assert_eq!(command().validate(), Ok(()));
}

#[test]
fn bad_magic_is_rejected() {
    let mut s = sensor();
    s.header.magic = 0xdead_beef;
    assert_eq!(
        s.validate(),
        Err(DecodeError::BadMagic { found: 0xdead_beef })
    );
    let mut c = command();
    c.header.magic = 0;
    assert_eq!(c.validate(), Err(DecodeError::BadMagic { found: 0 }));
}

#[test]
fn version_mismatch_is_rejected_with_a_clear_message() {
    let mut s = sensor();
    s.header.version = 2;
    let err = s.validate().unwrap_err();
    assert_eq!(
        err,
        DecodeError::VersionMismatch {
            expected: 1,
            found: 2
        }
    );
    assert_eq!(
        err.to_string(),
        "protocol version mismatch: this build speaks 1, peer sent 2"
    );

    let mut c = command();
    c.header.version = 0;
    assert_eq!(
        c.validate(),
        Err(DecodeError::VersionMismatch {
            expected: 1,
            found: 0
        })
    );
}

#[test]
fn wrong_kind_is_rejected() {
    let mut s = sensor();
    s.header.kind = KIND_COMMAND;
    assert_eq!(
        s.validate(),
        Err(DecodeError::WrongKind {
            expected: KIND_SENSOR,
            found: KIND_COMMAND
        })
    );
    let mut c = command();
    c.header.kind = 77;
    let err = c.validate().unwrap_err();
    assert_eq!(
        err,
        DecodeError::WrongKind {
            expected: KIND_COMMAND,
            found: 77
        }
    );
    assert!(err.to_string().contains("expected 2 (command), found 77"));
}

#[test]
fn non_finite_sensor_values_are_rejected() {
    for (index, bad) in [(0, f64::NAN), (3, f64::INFINITY), (5, f64::NEG_INFINITY)] {
        let mut s = sensor();
        s.state[index] = bad;
        let err = s.validate().unwrap_err();
        assert_eq!(
            err,
            DecodeError::NonFinite {
                field: "state",
                index
            }
        );
        assert_eq!(
            err.to_string(),
            format!("non-finite value in field state[{index}]")
        );
    }
}

/// Expected field, expected index, and how to spoil a valid command.
type Case = (&'static str, usize, fn(&mut CommandSample));

#[test]
fn non_finite_command_values_are_rejected() {
    let cases: [Case; 5] = [
        ("forces_n", 2, |c| c.forces_n[2] = f64::NAN),
        ("equilibrating_n", 3, |c| {
            c.equilibrating_n[3] = f64::INFINITY
        }),
        ("k_n", 0, |c| c.k_n = f64::NAN),
        ("theta_before_rad", 1, |c| {
            c.theta_before_rad[1] = f64::NEG_INFINITY
        }),
        ("theta_rad", 0, |c| c.theta_rad[0] = f64::NAN),
    ];
    for (field, index, spoil) in cases {
        let mut c = command();
        spoil(&mut c);
        assert_eq!(c.validate(), Err(DecodeError::NonFinite { field, index }));
    }
}

#[test]
fn header_errors_take_precedence_over_content() {
    let mut s = sensor();
    s.state[0] = f64::NAN;
    s.header.version = 3;
    assert!(matches!(
        s.validate(),
        Err(DecodeError::VersionMismatch { found: 3, .. })
    ));
}
