//! Wire format and validation of the samples.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use grasp_core::controller::Controller;
use grasp_core::gains::{PAPER, TRIPOD};
use grasp_ipc::{
    contact_flags_mask, slipping_bit, touching_bit, CommandSample, DecodeError, Header,
    SensorSample, CONTACT1_SLIPPING, CONTACT1_TOUCHING, CONTACT2_SLIPPING, CONTACT2_TOUCHING,
    END_OF_RUN, KIND_COMMAND, KIND_SENSOR, MAGIC, MAX_FINGERS, PROTOCOL_VERSION,
};

fn sensor() -> SensorSample {
    SensorSample::new(
        7,
        1_000,
        [0.1, 0.0, 0.2, 0.0, 0.3, 0.0],
        CONTACT1_TOUCHING,
        2,
    )
}

fn command() -> CommandSample {
    let mut c = CommandSample::new(7, 2);
    c.forces_n[..4].copy_from_slice(&[1.0, 2.0, -1.0, 2.0]);
    c.equilibrating_n[..4].copy_from_slice(&[0.5, 2.0, -0.5, 2.0]);
    c.k_n = 0.5;
    c.theta_before_rad[..2].copy_from_slice(&[0.1, 0.1]);
    c.theta_rad[..2].copy_from_slice(&[0.05, 0.05]);
    c
}

#[test]
fn magic_is_grsp_little_endian() {
    assert_eq!(MAGIC.to_le_bytes(), *b"GRSP");
    assert_eq!(PROTOCOL_VERSION, 2);
}

#[test]
fn layout_is_fixed() {
    assert_eq!(core::mem::size_of::<Header>(), 8);
    assert_eq!(core::mem::size_of::<SensorSample>(), 80);
    assert_eq!(core::mem::size_of::<CommandSample>(), 328);
    assert_eq!(MAX_FINGERS, grasp_core::forces::MAX_FINGERS);
    assert_eq!(MAX_FINGERS, 6);
}

#[test]
fn flag_bits_are_those_of_the_spec() {
    // Bit i: contact i + 1 touching; bit 8 + i: slipped; bit 16: end of run.
    assert_eq!(
        (
            CONTACT1_TOUCHING,
            CONTACT2_TOUCHING,
            CONTACT1_SLIPPING,
            CONTACT2_SLIPPING
        ),
        (0x1, 0x2, 0x100, 0x200)
    );
    assert_eq!(END_OF_RUN, 0x1_0000);
    assert_eq!(touching_bit(5), 0x20);
    assert_eq!(slipping_bit(5), 0x2000);
    assert_eq!(contact_flags_mask(2), 0x1_0303);
    assert_eq!(contact_flags_mask(6), 0x1_3f3f);
    let s = SensorSample::new(0, 0, [0.0; 6], touching_bit(2) | slipping_bit(0), 3);
    assert_eq!(
        (0..4)
            .map(|i| (s.touching(i), s.slipping(i)))
            .collect::<Vec<_>>(),
        [(false, true), (false, false), (true, false), (false, false)]
    );
}

#[test]
fn constructors_fill_the_header() {
    let s = sensor();
    assert_eq!(s.header, Header::new(KIND_SENSOR));
    assert_eq!(s.header.magic, MAGIC);
    assert_eq!(s.header.version, PROTOCOL_VERSION);
    assert_eq!(s.seq, 7);
    assert!(!s.is_end_of_run());
    assert!(SensorSample::new(0, 0, [0.0; 6], END_OF_RUN, 2).is_end_of_run());

    let c = CommandSample::new(9, 2);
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
fn a_version_1_peer_is_rejected_with_a_clear_message() {
    let mut s = sensor();
    s.header.version = 1;
    let err = s.validate().unwrap_err();
    assert_eq!(
        err,
        DecodeError::VersionMismatch {
            expected: 2,
            found: 1
        }
    );
    assert_eq!(
        err.to_string(),
        "protocol version mismatch: this build speaks 2, peer sent 1"
    );

    let mut c = command();
    c.header.version = 1;
    assert_eq!(
        c.validate(),
        Err(DecodeError::VersionMismatch {
            expected: 2,
            found: 1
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
fn counts_outside_2_to_6_are_rejected_naming_the_field() {
    for n in [0u8, 1, 7, 255] {
        let mut s = sensor();
        s.n_contacts = n;
        let err = s.validate().unwrap_err();
        assert_eq!(
            err,
            DecodeError::BadCount {
                field: "n_contacts",
                found: n
            }
        );
        assert_eq!(
            err.to_string(),
            format!("bad count in field n_contacts: {n} (expected 2 to 6)")
        );
        let mut c = command();
        c.n_fingers = n;
        assert_eq!(
            c.validate(),
            Err(DecodeError::BadCount {
                field: "n_fingers",
                found: n
            })
        );
    }
    for n in 2u8..=6 {
        let mut s = sensor();
        s.n_contacts = n;
        assert_eq!(s.validate(), Ok(()));
        let mut c = command();
        c.n_fingers = n;
        assert_eq!(c.validate(), Ok(()));
    }
}

#[test]
fn a_count_other_than_the_receivers_is_a_mismatch_naming_both() {
    let s = SensorSample::new(0, 0, [0.0; 6], 0, 2);
    assert_eq!(s.check_count(2), Ok(()));
    let err = s.check_count(3).unwrap_err();
    assert_eq!(
        err,
        DecodeError::CountMismatch {
            field: "n_contacts",
            expected: 3,
            found: 2
        }
    );
    assert_eq!(
        err.to_string(),
        "finger count mismatch: this side's scenario has 3 contacts, peer sent n_contacts = 2"
    );
    let c = CommandSample::new(0, 3);
    assert_eq!(c.check_count(3), Ok(()));
    assert_eq!(
        c.check_count(2),
        Err(DecodeError::CountMismatch {
            field: "n_fingers",
            expected: 2,
            found: 3
        })
    );
}

/// Expected field, expected index, number of fingers, and how to spoil a valid command.
type UnusedCase = (&'static str, usize, u8, fn(&mut CommandSample));

#[test]
fn non_zero_unused_entries_and_padding_are_rejected() {
    let cases: [UnusedCase; 8] = [
        ("forces_n", 4, 2, |c| c.forces_n[4] = 1.0),
        ("forces_n", 11, 5, |c| c.forces_n[11] = -1e-300),
        // NaN in an unused slot is not zero: unused, not non-finite.
        ("equilibrating_n", 6, 3, |c| c.equilibrating_n[6] = f64::NAN),
        ("theta_before_rad", 2, 2, |c| c.theta_before_rad[2] = 0.1),
        ("theta_rad", 5, 5, |c| c.theta_rad[5] = 0.1),
        ("_pad", 0, 2, |c| c._pad[0] = 1),
        ("_pad", 6, 6, |c| c._pad[6] = 0x80),
        ("theta_rad", 3, 3, |c| c.theta_rad[3] = f64::INFINITY),
    ];
    for (field, index, n, spoil) in cases {
        let mut c = command();
        c.n_fingers = n;
        assert_eq!(c.validate(), Ok(()), "{field} with {n} fingers");
        spoil(&mut c);
        assert_eq!(
            c.validate(),
            Err(DecodeError::UnusedNotZero { field, index }),
            "{field}[{index}] with {n} fingers"
        );
    }
    let err = DecodeError::UnusedNotZero {
        field: "forces_n",
        index: 4,
    };
    assert_eq!(
        err.to_string(),
        "non-zero value in unused field forces_n[4]"
    );
    // -0.0 is zero.
    let mut c = command();
    c.forces_n[4] = -0.0;
    assert_eq!(c.validate(), Ok(()));
    // A non-finite value in use is non-finite, as in version 1.
    let mut c = command();
    c.n_fingers = 3;
    c.forces_n[5] = f64::NAN;
    assert_eq!(
        c.validate(),
        Err(DecodeError::NonFinite {
            field: "forces_n",
            index: 5
        })
    );
}

#[test]
fn flags_of_absent_contacts_undefined_flags_and_padding_are_rejected() {
    let with = |flags: u32, n: u8| SensorSample::new(0, 0, [0.0; 6], flags, n).validate();
    assert_eq!(with(contact_flags_mask(2), 2), Ok(()));
    assert_eq!(with(contact_flags_mask(6), 6), Ok(()));
    let unused = |index| {
        Err(DecodeError::UnusedNotZero {
            field: "contact_flags",
            index,
        })
    };
    assert_eq!(with(touching_bit(2), 2), unused(2));
    assert_eq!(with(slipping_bit(3), 3), unused(11));
    assert_eq!(with(1 << 6, 6), unused(6));
    assert_eq!(with(1 << 17, 6), unused(17));
    assert_eq!(with(1 << 31, 2), unused(31));
    let mut s = sensor();
    s._pad[2] = 1;
    assert_eq!(
        s.validate(),
        Err(DecodeError::UnusedNotZero {
            field: "_pad",
            index: 2
        })
    );
}

#[test]
fn a_command_from_a_controller_output_carries_its_fingers_and_zeros_the_rest() {
    let two = Controller::new(&PAPER).unwrap();
    let out = two.step(&[0.3, 0.0, 0.44, 0.0, 0.01, 0.0]).unwrap();
    let c = CommandSample::from_output(5, &out);
    assert_eq!((c.seq, c.n_fingers), (5, 2));
    assert_eq!(c.forces(), &out.forces_n);
    assert_eq!(c.equilibrating(), &out.equilibrating_n);
    assert_eq!(&c.theta_rad[..2], &out.theta_rad);
    assert!(c.forces_n[4..].iter().all(|f| *f == 0.0));
    assert!(c.theta_before_rad[2..].iter().all(|f| *f == 0.0));
    assert_eq!(c.validate(), Ok(()));

    let three = Controller::new(&TRIPOD).unwrap();
    let out = three.step(&TRIPOD.target).unwrap();
    let c = CommandSample::from_output(6, &out);
    assert_eq!(c.n_fingers, 3);
    assert_eq!(c.forces(), &out.forces_n);
    assert_eq!(&c.theta_before_rad[..3], &out.theta_before_rad);
    assert!(c.forces_n[6..].iter().all(|f| *f == 0.0));
    assert_eq!(c.validate(), Ok(()));
    assert_eq!(c.check_count(3), Ok(()));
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
