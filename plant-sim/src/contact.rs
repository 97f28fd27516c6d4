//! Coulomb point contact with friction between one fingertip and the object.
//!
//! [`apply_contact`] is a pure function: it takes the force a finger is commanded to exert on
//! the object (base frame), the inward unit contact normal (base frame, i.e. already rotated with
//! the object), the friction coefficient and an optional actuator limit, and returns the force the
//! contact actually transmits together with what happened ([`ContactFlags`]).
//!
//! Order of the effects, and why:
//!
//! 1. A non-finite command transmits nothing (it is treated as a finger that lets go), so that a
//!    NaN from a broken controller cannot poison the plant state.
//! 2. The actuator limit acts first: the finger cannot exert more than `limit` in magnitude, so a
//!    larger command is scaled down along its own direction (the direction, and hence the cone
//!    test below, is unchanged by the scaling).
//! 3. The Coulomb contact then decides what reaches the object: with `f_n = n . f` and
//!    `f_t = t . f` (`t` is `n` rotated by +90 degrees), a command with `f_n <= 0` pulls, which a
//!    point contact cannot do: the contact is lost and no force acts. A command outside the
//!    friction cone (`|f_t| > mu f_n`) slips: the normal part acts, the tangential part is
//!    clamped to `mu f_n` with the sign of `f_t` (kinetic friction equal to static friction).
//!    Inside the cone the force acts as commanded.
//!
//! Contact is re-established as soon as the command pushes again (`f_n > 0`): the finger is
//! assumed to follow the surface.

/// What happened at one contact for one evaluation of the contact model (the default, all
/// false, is an unused contact's).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ContactFlags {
    /// The finger pushes (`f_n > 0`): the contact holds. `false` means the command pulled (or
    /// was not finite) and no force was transmitted.
    pub touching: bool,
    /// The command was outside the friction cone: the tangential component was clamped.
    pub slipping: bool,
    /// The command exceeded the actuator limit and was scaled down to it.
    pub saturated: bool,
}

/// The force transmitted by one contact and the flags describing the evaluation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactOutcome {
    /// Force applied to the object at the contact point, base frame, in N.
    pub force_n: [f64; 2],
    /// What happened (lost contact, slip, saturation).
    pub flags: ContactFlags,
}

/// Rotates a planar vector by +90 degrees: `(x, y) -> (-y, x)`.
///
/// Applied to an inward contact normal this gives the contact tangent used for the sign of the
/// tangential force.
#[must_use]
pub fn tangent_of(normal: [f64; 2]) -> [f64; 2] {
    [-normal[1], normal[0]]
}

/// Applies the actuator limit and the Coulomb contact to one commanded fingertip force.
///
/// * `command_n`: commanded fingertip force on the object, base frame, N.
/// * `normal`: inward unit normal of the object surface at the contact, base frame.
/// * `mu`: Coulomb friction coefficient (`>= 0`).
/// * `limit_n`: optional limit on the magnitude of the fingertip force, N (`> 0`).
///
/// See the [module documentation](self) for the order of the effects. The function does not
/// allocate and never panics.
#[must_use]
pub fn apply_contact(
    command_n: [f64; 2],
    normal: [f64; 2],
    mu: f64,
    limit_n: Option<f64>,
) -> ContactOutcome {
    const LOST: ContactOutcome = ContactOutcome {
        force_n: [0.0, 0.0],
        flags: ContactFlags {
            touching: false,
            slipping: false,
            saturated: false,
        },
    };

    if !(command_n[0].is_finite() && command_n[1].is_finite()) {
        return LOST;
    }

    let mut f = command_n;
    let mut saturated = false;
    if let Some(limit) = limit_n {
        let magnitude = f[0].hypot(f[1]);
        if magnitude > limit {
            let scale = limit / magnitude;
            f = [f[0] * scale, f[1] * scale];
            saturated = true;
        }
    }

    let t = tangent_of(normal);
    let f_n = normal[0] * f[0] + normal[1] * f[1];
    let f_t = t[0] * f[0] + t[1] * f[1];

    if f_n <= 0.0 {
        return ContactOutcome {
            force_n: [0.0, 0.0],
            flags: ContactFlags {
                touching: false,
                slipping: false,
                saturated,
            },
        };
    }

    let max_t = mu * f_n;
    if f_t.abs() > max_t {
        let clamped_t = max_t.copysign(f_t);
        ContactOutcome {
            force_n: [
                f_n * normal[0] + clamped_t * t[0],
                f_n * normal[1] + clamped_t * t[1],
            ],
            flags: ContactFlags {
                touching: true,
                slipping: true,
                saturated,
            },
        }
    } else {
        ContactOutcome {
            force_n: f,
            flags: ContactFlags {
                touching: true,
                slipping: false,
                saturated,
            },
        }
    }
}
