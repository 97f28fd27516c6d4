//! The least squeeze ([`GripPolicy::LeastSqueeze`], the default policy) against a brute-force
//! search over k, on random grasps built so that every case kind occurs: the admissible set
//! bounded, half-infinite (cut only by the force limit), empty within the force limit (the
//! best-effort fallback), a margin that leaves no cone (or almost none), no k at which both
//! fingers push, and a set open at its end nearest to zero because a fingertip force vanishes
//! there (also the best-effort fallback: there is no least squeeze). The reference evaluates the fingertip forces from the raw vectors on a dense k
//! grid, without the solver's lines, interval or arctangent shortcut.
//!
//! Admissible means: both friction angles at most `alpha = atan(mu) - margin`, both normal
//! components positive, `|k| <= max force`.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::indexing_slicing)]

use std::f64::consts::{FRAC_PI_2, PI};

use grasp_core::minmax::lines_from_geometry;
use grasp_core::policy::{GripDecision, GripLimits, GripPolicy, GripStatus, KSource};
use proptest::prelude::*;

type V = [f64; 2];

/// How a case was built (what the generator aimed at; the checks do not depend on it).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    Bounded,
    HalfInfinite,
    EmptyWithinLimit,
    NoCone,
    Infeasible,
    VanishingEnd,
    Generic,
}

#[derive(Debug, Clone, Copy)]
struct Case {
    kind: Kind,
    r: [V; 2],
    n: [V; 2],
    f: [V; 2],
    mu: f64,
    margin_rad: f64,
    max_force_n: f64,
}

impl Case {
    fn alpha(&self) -> f64 {
        self.mu.atan() - self.margin_rad
    }

    fn decide(&self) -> GripDecision<f64> {
        let lines = lines_from_geometry(self.r, self.n, self.f).unwrap();
        let limits = GripLimits::new(self.mu, self.margin_rad, self.max_force_n).unwrap();
        GripPolicy::LeastSqueeze.decide(&lines, &limits)
    }

    fn decide_f32(&self) -> GripDecision<f32> {
        let c = |v: [V; 2]| v.map(|x| x.map(|y| y as f32));
        let lines = lines_from_geometry(c(self.r), c(self.n), c(self.f)).unwrap();
        let limits = GripLimits::new(
            self.mu as f32,
            self.margin_rad as f32,
            self.max_force_n as f32,
        )
        .unwrap();
        GripPolicy::LeastSqueeze.decide(&lines, &limits)
    }

    /// The unit internal-force directions of the two fingers, `u` and `-u`.
    fn dirs(&self) -> [V; 2] {
        let d = [self.r[0][0] - self.r[1][0], self.r[0][1] - self.r[1][1]];
        let l = d[0].hypot(d[1]);
        let u = [d[0] / l, d[1] / l];
        [u, [-u[0], -u[1]]]
    }

    /// Each finger's (normal component, friction angle, |P|) at k, from the raw vectors.
    fn at(&self, k: f64) -> [(f64, f64, f64); 2] {
        let dirs = self.dirs();
        std::array::from_fn(|i| {
            let p = [self.f[i][0] + k * dirs[i][0], self.f[i][1] + k * dirs[i][1]];
            let nl = self.n[i][0].hypot(self.n[i][1]);
            let (nx, ny) = (self.n[i][0] / nl, self.n[i][1] / nl);
            let normal = nx * p[0] + ny * p[1];
            let cross = nx * p[1] - ny * p[0];
            (normal, cross.abs().atan2(normal), p[0].hypot(p[1]))
        })
    }

    /// The larger friction angle at k if both fingers push there.
    fn worst_if_pushing(&self, k: f64) -> Option<f64> {
        let [a, b] = self.at(k);
        (a.0 > 0.0 && b.0 > 0.0).then_some(a.1.max(b.1))
    }

    /// Admissible at k with `slack` added to the margin angle (negative: with room to spare).
    fn admissible(&self, k: f64, slack: f64) -> bool {
        k.abs() <= self.max_force_n
            && self
                .worst_if_pushing(k)
                .is_some_and(|t| t <= self.alpha() + slack)
    }

    /// The k at which finger i's force vanishes, if the line `f_i + k dir_i` passes through 0.
    fn vanishing_point(&self, i: usize) -> Option<f64> {
        let (f, d) = (self.f[i], self.dirs()[i]);
        let scale = f[0].abs().max(f[1].abs()).max(1.0);
        ((f[0] * d[1] - f[1] * d[0]).abs() <= 1e-12 * scale).then(|| -(f[0] * d[0] + f[1] * d[1]))
    }

    /// The admissible set without the force limit is unbounded in the direction `s` (+-1)
    /// exactly when `s` times each finger's internal direction lies inside its margin cone.
    fn unbounded_towards(&self, s: f64) -> bool {
        let dirs = self.dirs();
        (0..2).all(|i| {
            let nl = self.n[i][0].hypot(self.n[i][1]);
            let (nx, ny) = (self.n[i][0] / nl, self.n[i][1] / nl);
            let (dx, dy) = (s * dirs[i][0], s * dirs[i][1]);
            (nx * dy - ny * dx).abs().atan2(nx * dx + ny * dy) < self.alpha()
        })
    }
}

/// The k grid: +-10^(e/200) for e in [-1200, 1200] (1e-6 to 1e6 N, 1.2% apart), 8001 evenly
/// spaced points over [-max, max] (max/4000 apart), 0 and +-max.
fn grid(max: f64) -> Vec<f64> {
    let mut g = vec![0.0, max, -max];
    for e in -1200..=1200 {
        let m = 10f64.powf(f64::from(e) / 200.0);
        g.push(m);
        g.push(-m);
    }
    for i in -4000..=4000 {
        g.push(max * f64::from(i) / 4000.0);
    }
    g
}

fn unit(a: f64) -> V {
    [a.cos(), a.sin()]
}

/// Friction, margin and force limit of the ordinary kinds: a margin cone of at least half the
/// friction cone.
fn limits() -> impl Strategy<Value = (f64, f64, f64)> {
    (0.2f64..1.5, 0.0f64..1.0, 2.0f64..50.0).prop_map(|(mu, m, max)| {
        let cone = mu.atan();
        let margin = 0.5f64.to_radians() + m * (0.5 * cone - 0.5f64.to_radians());
        (mu, margin, max)
    })
}

/// Contact points on a line at angle `t` (finger 1 at +h u, finger 2 at -h u from a centre).
fn contacts(t: f64, h: f64, cx: f64, cy: f64) -> [V; 2] {
    let u = unit(t);
    [
        [cx + h * u[0], cy + h * u[1]],
        [cx - h * u[0], cy - h * u[1]],
    ]
}

/// The fingertip force of magnitude `m` at angle `phi` from the normal of angle `nu`.
fn force_at(nu: f64, phi: f64, m: f64) -> V {
    let v = unit(nu + phi);
    [m * v[0], m * v[1]]
}

/// Equilibrating forces such that at `k0` finger i's force is `p[i]`: `f_i = p_i - k0 dir_i`.
fn forces_through(t: f64, k0: f64, p: [V; 2]) -> [V; 2] {
    let u = unit(t);
    [
        [p[0][0] - k0 * u[0], p[0][1] - k0 * u[1]],
        [p[1][0] + k0 * u[0], p[1][1] + k0 * u[1]],
    ]
}

fn geometry() -> impl Strategy<Value = (f64, f64, f64, f64)> {
    (-3.2f64..3.2, 0.01f64..0.1, -0.1f64..0.1, -0.1f64..0.1)
}

/// Bounded: finger 1's margin cone holds neither u nor -u, so its admissible set is bounded;
/// both forces lie inside their margin cones (by at least a tenth of it) at a k0 within 0.8 of
/// the force limit.
fn bounded() -> impl Strategy<Value = Case> {
    (
        geometry(),
        limits(),
        (0.0f64..1.0, any::<bool>(), -PI..PI),
        (
            -0.8f64..0.8,
            -0.9f64..0.9,
            -0.9f64..0.9,
            0.2f64..5.0,
            0.2f64..5.0,
        ),
    )
        .prop_map(
            |((t, h, cx, cy), (mu, margin, max), (b, flip, nu2), (k0, p1, p2, m1, m2))| {
                let alpha = mu.atan() - margin;
                // Angle between n1 and u in [alpha + 0.1, pi - alpha - 0.1], either side.
                let beta = (alpha + 0.1) + b * (PI - 2.0 * alpha - 0.2);
                let nu1 = t + if flip { beta } else { -beta };
                let k0 = k0 * max;
                let p = [force_at(nu1, p1 * alpha, m1), force_at(nu2, p2 * alpha, m2)];
                Case {
                    kind: Kind::Bounded,
                    r: contacts(t, h, cx, cy),
                    n: [unit(nu1), unit(nu2)],
                    f: forces_through(t, k0, p),
                    mu,
                    margin_rad: margin,
                    max_force_n: max,
                }
            },
        )
}

/// Normals within 0.8 of the margin cone of `s u` (finger 1) and `-s u` (finger 2): the
/// admissible set runs on to k -> s infinity, the usual squeeze of opposed faces when s = -1.
fn half_infinite_normals(t: f64, s: bool, e1: f64, e2: f64, alpha: f64) -> (f64, f64) {
    let along = if s { t } else { t + PI };
    (along + 0.8 * alpha * e1, along + PI + 0.8 * alpha * e2)
}

/// Half-infinite: both fingers' margin cones hold the direction of growing k; both forces
/// inside at a k0 within 0.8 of the force limit.
fn half_infinite() -> impl Strategy<Value = Case> {
    (
        geometry(),
        limits(),
        (any::<bool>(), -1.0f64..1.0, -1.0f64..1.0),
        (
            -0.8f64..0.8,
            -0.9f64..0.9,
            -0.9f64..0.9,
            0.2f64..5.0,
            0.2f64..5.0,
        ),
    )
        .prop_map(
            |((t, h, cx, cy), (mu, margin, max), (s, e1, e2), (k0, p1, p2, m1, m2))| {
                let alpha = mu.atan() - margin;
                let (nu1, nu2) = half_infinite_normals(t, s, e1, e2, alpha);
                let k0 = k0 * max;
                let p = [force_at(nu1, p1 * alpha, m1), force_at(nu2, p2 * alpha, m2)];
                Case {
                    kind: Kind::HalfInfinite,
                    r: contacts(t, h, cx, cy),
                    n: [unit(nu1), unit(nu2)],
                    f: forces_through(t, k0, p),
                    mu,
                    margin_rad: margin,
                    max_force_n: max,
                }
            },
        )
}

/// Empty within the force limit: half-infinite geometry, but at k0, 0.01 to 3 N beyond the
/// limit, finger 1's force lies outside its margin cone (by 1e-3 to 0.5 rad, mostly little, so
/// inside or outside the friction cone); finger 2's inside. Finger 1's admissible set is a
/// half-line that starts beyond k0, past the limit.
fn empty_within_limit() -> impl Strategy<Value = Case> {
    (
        geometry(),
        limits(),
        (any::<bool>(), -1.0f64..1.0, -1.0f64..1.0),
        (
            0.01f64..3.0,
            any::<bool>(),
            0.0f64..1.0,
            -0.9f64..0.9,
            0.2f64..5.0,
            0.2f64..5.0,
        ),
    )
        .prop_map(
            |((t, h, cx, cy), (mu, margin, max), (s, e1, e2), (k0, side, out, p2, m1, m2))| {
                let alpha = mu.atan() - margin;
                let (nu1, nu2) = half_infinite_normals(t, s, e1, e2, alpha);
                let k0 = (max + k0) * if s { 1.0 } else { -1.0 };
                let off = alpha + 1e-3 + 0.5 * out * out * out;
                let p = [
                    force_at(nu1, if side { off } else { -off }, m1),
                    force_at(nu2, p2 * alpha, m2),
                ];
                Case {
                    kind: Kind::EmptyWithinLimit,
                    r: contacts(t, h, cx, cy),
                    n: [unit(nu1), unit(nu2)],
                    f: forces_through(t, k0, p),
                    mu,
                    margin_rad: margin,
                    max_force_n: max,
                }
            },
        )
}

/// A margin close to the friction-cone angle: from 2e-3 rad short of it (a sliver of a cone)
/// to 0.03 rad past it (no cone), on any of the grasps above.
fn no_cone() -> impl Strategy<Value = Case> {
    (
        prop_oneof![bounded(), half_infinite(), generic()],
        -2e-3f64..0.03,
    )
        .prop_map(|(c, d)| Case {
            kind: Kind::NoCone,
            margin_rad: c.mu.atan() + d,
            ..c
        })
}

/// A vanished force at the end of the admissible set nearest to zero: half-infinite geometry,
/// finger 1 has no equilibrating force (f1 = 0, so P1 = k u vanishes at k = 0), finger 2's force
/// inside its margin cone at k = 0, or zero too (a zero wrench). Every k in the direction of
/// growing k meets the margin, k = 0 does not push: the set is open at 0.
fn vanishing_end() -> impl Strategy<Value = Case> {
    (
        geometry(),
        limits(),
        (any::<bool>(), -1.0f64..1.0, -1.0f64..1.0),
        (-0.9f64..0.9, 0.2f64..5.0, any::<bool>()),
    )
        .prop_map(
            |((t, h, cx, cy), (mu, margin, max), (s, e1, e2), (p2, m2, zero_wrench))| {
                let alpha = mu.atan() - margin;
                let (nu1, nu2) = half_infinite_normals(t, s, e1, e2, alpha);
                let f2 = if zero_wrench {
                    [0.0, 0.0]
                } else {
                    force_at(nu2, p2 * alpha, m2)
                };
                Case {
                    kind: Kind::VanishingEnd,
                    r: contacts(t, h, cx, cy),
                    n: [unit(nu1), unit(nu2)],
                    f: [[0.0, 0.0], f2],
                    mu,
                    margin_rad: margin,
                    max_force_n: max,
                }
            },
        )
}

/// No k makes both fingers push: the normal components `c_i + k d_i` are positive on two
/// disjoint half-lines, or both normals are perpendicular to the contact line and finger 1
/// pulls.
fn infeasible() -> impl Strategy<Value = Case> {
    (
        geometry(),
        limits(),
        (0.05f64..1.0, 0.05f64..1.0, any::<bool>(), any::<bool>()),
        (any::<bool>(), any::<bool>()),
        (-2.0f64..2.0, 0.0f64..5.0, -5.0f64..5.0, -5.0f64..5.0),
    )
        .prop_map(
            |(
                (t, h, cx, cy),
                (mu, margin, max),
                (d1, d2, s1, perpendicular),
                (up1, up2),
                (b1, gap, t1, t2),
            )| {
                let u = unit(t);
                let tangent = |n: V| [-n[1], n[0]];
                let (n1, n2, c1, c2) = if perpendicular {
                    // d1 = d2 = 0: finger 1's normal component is c1 <= 0 for every k.
                    let p = tangent(u);
                    let n2 = if s1 { p } else { [-p[0], -p[1]] };
                    (p, n2, -gap, b1.abs())
                } else {
                    // n1.u = d1 and -n2.u = -sign d1 * d2: opposite signs.
                    let sign = if s1 { 1.0 } else { -1.0 };
                    let (d1, d2) = (sign * d1, -sign * d2);
                    let n_for = |d: f64, dir: V, up: bool| {
                        let w = (1.0 - d * d).sqrt() * if up { 1.0 } else { -1.0 };
                        let p = tangent(dir);
                        [d * dir[0] + w * p[0], d * dir[1] + w * p[1]]
                    };
                    let n1 = n_for(d1, u, up1);
                    let n2 = n_for(d2, [-u[0], -u[1]], up2);
                    // Finger 1 pushes beyond b1 (towards sign d1), finger 2 beyond b2 the other
                    // way, and b2 lies `gap` behind b1: no k in both.
                    let b1 = b1 * max;
                    let b2 = b1 - sign * gap;
                    (n1, n2, -b1 * d1, -b2 * d2)
                };
                let f = |n: V, c: f64, t: f64| {
                    let tt = tangent(n);
                    [c * n[0] + t * tt[0], c * n[1] + t * tt[1]]
                };
                Case {
                    kind: Kind::Infeasible,
                    r: contacts(t, h, cx, cy),
                    n: [n1, n2],
                    f: [f(n1, c1, t1), f(n2, c2, t2)],
                    mu,
                    margin_rad: margin,
                    max_force_n: max,
                }
            },
        )
}

/// Unstructured: contact points in a 0.4 m square, normals uniform in angle, forces in
/// [-5, 5] N.
fn generic() -> impl Strategy<Value = Case> {
    let pos = -0.2f64..0.2;
    let force = -5.0f64..5.0;
    (
        [pos.clone(), pos.clone(), pos.clone(), pos],
        (-3.2f64..3.2, -3.2f64..3.2),
        [force.clone(), force.clone(), force.clone(), force],
        limits(),
    )
        .prop_map(|(p, (a1, a2), q, (mu, margin, max))| Case {
            kind: Kind::Generic,
            r: [[p[0], p[1]], [p[2], p[3]]],
            n: [unit(a1), unit(a2)],
            f: [[q[0], q[1]], [q[2], q[3]]],
            mu,
            margin_rad: margin,
            max_force_n: max,
        })
}

fn case() -> impl Strategy<Value = Case> {
    prop_oneof![
        bounded(),
        half_infinite(),
        empty_within_limit(),
        no_cone(),
        infeasible(),
        vanishing_end(),
        generic(),
    ]
}

fn distinct_contacts(c: &Case) -> bool {
    (c.r[0][0] - c.r[1][0]).hypot(c.r[0][1] - c.r[1][1]) > 1e-3
}

/// Angle tolerance of the reference: the solver and the reference round differently.
const TOL: f64 = 1e-9;

fn check(c: &Case) -> Result<(), TestCaseError> {
    let d = c.decide();
    let (k, max) = (d.k_n, c.max_force_n);
    let here = c.at(k);
    let scale =
        c.f.iter()
            .flatten()
            .fold(k.abs(), |m, v| m.max(v.abs()))
            .max(1.0);
    prop_assert!(k.abs() <= max, "k = {k} beyond the limit {max}");
    // The reported angles are those at k (unless a force nearly vanishes: no direction).
    for (i, (_, angle, len)) in here.iter().enumerate() {
        if *len > 1e-6 * scale {
            prop_assert!(
                (d.theta_rad[i] - angle).abs() < TOL,
                "theta{} = {} but {angle} at k = {k}",
                i + 1,
                d.theta_rad[i]
            );
        }
    }
    // The status says what the command does against the friction cone (without the margin).
    let cone = c.mu.atan();
    let pushing = here.iter().all(|h| h.0 > 0.0);
    let near_edge = here
        .iter()
        .any(|h| (h.1 - cone).abs() < TOL || h.0.abs() < 1e-9 * scale);
    if !near_edge {
        let want = if !pushing {
            GripStatus::Pulling
        } else if here.iter().all(|h| h.1 <= cone) {
            GripStatus::Held
        } else {
            GripStatus::SlipRisk
        };
        prop_assert_eq!(d.status, want, "status at k = {}", k);
    }
    let g = grid(max);
    match d.source {
        KSource::LeastSqueeze => {
            prop_assert!(pushing, "k = {k}: a finger does not push");
            prop_assert!(!d.force_limited);
            let worst = here[0].1.max(here[1].1);
            prop_assert!(
                worst <= c.alpha() + TOL,
                "k = {k}: angle {worst} above the margin angle {}",
                c.alpha()
            );
            prop_assert_eq!(d.status, GripStatus::Held);
            // No grid point with room to spare is nearer to zero.
            for &x in &g {
                if c.admissible(x, -TOL) {
                    prop_assert!(
                        k.abs() <= x.abs() * (1.0 + 1e-12),
                        "k = {k}, but {x} is admissible"
                    );
                }
            }
        }
        KSource::BestEffort => {
            // Nothing within the limit meets the margin, or the admissible set is open at its
            // end nearest to zero, where a force vanishes: no least squeeze.
            let admissible: Vec<f64> = g
                .iter()
                .copied()
                .filter(|&x| c.admissible(x, -TOL))
                .collect();
            if let Some(&near) = admissible.iter().min_by(|a, b| a.abs().total_cmp(&b.abs())) {
                let open_end = (0..2).filter_map(|i| c.vanishing_point(i)).find(|&v| {
                    let step = (max / 4000.0).max(0.012 * v.abs());
                    admissible
                        .iter()
                        .all(|&x| x.abs() > v.abs() && (v == 0.0 || x.signum() == v.signum()))
                        && near.abs() <= v.abs() + 2.0 * step
                });
                prop_assert!(
                    open_end.is_some(),
                    "best effort, but k = {near} is admissible (alpha {})",
                    c.alpha()
                );
            }
            // ... and k is the best min-max within the limit, except where that infimum lies at
            // a vanished force and is not attained (see the grasp_core::minmax doc): then the
            // grid's best point lies next to the vanishing point.
            let best = g
                .iter()
                .filter(|x| x.abs() <= max)
                .filter_map(|&x| c.worst_if_pushing(x).map(|w| (x, w)))
                .min_by(|a, b| a.1.total_cmp(&b.1));
            match (c.worst_if_pushing(k), best.map(|b| b.1)) {
                (Some(w), Some(b)) if w > b + TOL => {
                    let at = best.map_or(0.0, |b| b.0);
                    let next_to_vanishing = (0..2).filter_map(|i| c.vanishing_point(i)).any(|v| {
                        let step = (max / 4000.0).max(0.012 * v.abs()).max(1e-6);
                        (at - v).abs() <= 2.0 * step
                    });
                    prop_assert!(next_to_vanishing, "k = {k}: {w}, grid {b} at {at}");
                }
                (Some(_), Some(_)) => {}
                (Some(_), None) => {} // a pushing window narrower than the grid
                (None, Some(b)) => {
                    prop_assert!(false, "k = {k} does not push, the grid has {b}")
                }
                (None, None) => prop_assert_eq!(d.status, GripStatus::Pulling),
            }
        }
        KSource::Infeasible => {
            prop_assert_eq!(k, 0.0);
            prop_assert_eq!(d.status, GripStatus::Pulling);
            // The grid over the limit and its logarithmic part up to 1e6 N, and evenly up to
            // 1e6 N: no k anywhere makes both fingers push.
            let far = grid(1e6);
            let pushes = g
                .iter()
                .chain(far.iter())
                .copied()
                .find(|&x| c.worst_if_pushing(x).is_some());
            prop_assert!(pushes.is_none(), "infeasible, but {pushes:?} pushes");
        }
        other => prop_assert!(false, "least squeeze reported {other:?}"),
    }
    Ok(())
}

/// How far the f32 rounding of the inputs alone turns finger i's force at a fixed k, to first
/// order, radians: each input moves by the unit roundoff `2^-24` of its size, so
/// `P = f + k dir` moves by about `2^-24 (|f| + |k| (1 + (|r1| + |r2|) / |r1 - r2|))` (the
/// direction is the difference of the two rounded points, normalised) and turns by that over
/// `|P|`. Large only where the force is small against its parts: a steep angle.
fn rounding_turn(c: &Case, i: usize, k: f64) -> f64 {
    let len = |v: V| v[0].hypot(v[1]);
    let d = [c.r[0][0] - c.r[1][0], c.r[0][1] - c.r[1][1]];
    let amplification = 1.0 + (len(c.r[0]) + len(c.r[1])) / len(d);
    let moved = 2f64.powi(-24) * (len(c.f[i]) + k.abs() * amplification);
    moved / c.at(k)[i].2
}

/// The f32 decision agrees with the f64 one. The least squeeze stops where an angle reaches
/// the margin angle; which of k and the angle is well defined there depends on the slope of
/// the angle in k:
///
/// * steep (a narrow pushing interval, hundreds of rad per N, as in the min-max test): the f32
///   rounding of the inputs moves the angle at the answer far more than the answer itself, so
///   the squeeze must agree (relative 1e-4) and the f32 angle must be the true (f64) angle at
///   the f32 squeeze, to 1e-3 rad plus what the rounding of the inputs turns the force at that
///   squeeze ([`rounding_turn`]: where a force is small the angle at a fixed k is itself
///   ill-conditioned);
/// * flat (a force that moves almost along its cone edge as k changes): the squeeze is
///   ill-conditioned, a rounding moves it far, while the angle there stays the margin angle:
///   the (f64) angle at the f32 squeeze must agree to 1e-3 rad.
///
/// The fallback (a min-max within the limit) is compared the same way. The kind of answer may
/// differ only at a tie: least squeeze against best effort when the margin is met or missed by
/// less than 1e-3 rad, infeasible against the rest when the other answer barely pushes (an
/// angle within 1e-3 rad of 90 degrees).
fn agree(c: &Case) -> Result<(), TestCaseError> {
    let (d64, d32) = (c.decide(), c.decide_f32());
    let (k64, k32) = (d64.k_n, f64::from(d32.k_n));
    let w64 = c.worst_if_pushing(k64);
    let w32 = c.worst_if_pushing(k32);
    let worst_angle = |k: f64| {
        let [a, b] = c.at(k);
        a.1.max(b.1)
    };
    let info = format!("f64 {d64:?}, f32 {d32:?}");
    if d64.source == d32.source {
        match d64.source {
            KSource::LeastSqueeze | KSource::BestEffort => {
                let k_agree = (k32 - k64).abs() <= 1e-4 * k64.abs().max(1.0);
                let angle_agree = match (w64, w32) {
                    (Some(a), Some(b)) => (a - b).abs() < 1e-3,
                    (None, None) => (worst_angle(k64) - worst_angle(k32)).abs() < 1e-3,
                    _ => false,
                };
                prop_assert!(
                    k_agree || angle_agree,
                    "neither k nor angle agree: {}",
                    info
                );
                for i in 0..2 {
                    let true_angle = c.at(k32)[i].1;
                    let tol = 1e-3 + rounding_turn(c, i, k32);
                    prop_assert!(
                        (f64::from(d32.theta_rad[i]) - true_angle).abs() < tol,
                        "the f32 angle is not the angle at its k ({true_angle}, within {tol}): {}",
                        info
                    );
                }
                let w = worst_angle(k64);
                if (w - c.mu.atan()).abs() > 2e-3 && (w - FRAC_PI_2).abs() > 2e-3 {
                    prop_assert_eq!(d64.status, d32.status, "{}", info);
                }
            }
            KSource::Infeasible => {
                prop_assert!(k64 == 0.0 && k32 == 0.0, "{}", info);
            }
            other => prop_assert!(false, "least squeeze reported {other:?}"),
        }
        return Ok(());
    }
    let alpha = c.alpha();
    match (d64.source, d32.source) {
        (KSource::LeastSqueeze, KSource::BestEffort)
        | (KSource::BestEffort, KSource::LeastSqueeze) => {
            for w in [w64, w32] {
                prop_assert!(
                    w.is_some_and(|w| w <= alpha + 1e-3),
                    "not a tie at the margin angle {alpha}: {}",
                    info
                );
            }
        }
        (KSource::Infeasible, _) => prop_assert!(worst_angle(k32) >= FRAC_PI_2 - 1e-3, "{}", info),
        (_, KSource::Infeasible) => prop_assert!(worst_angle(k64) >= FRAC_PI_2 - 1e-3, "{}", info),
        _ => prop_assert!(false, "different answers: {}", info),
    }
    Ok(())
}

/// Steep: found in a deterministic sample of 200000 cases (7 such): at k = -13.75 N finger 2's
/// force is 9.2e-4 N (its equilibrating force nearly along the contact line), so its angle turns
/// by about 1000 rad per N. The f32 squeeze is within 1e-7 (relative) of the f64 one, the f64
/// angle there 1.1e-3 rad above the f64 answer's, and the f32 angle 1.6e-3 rad below the f64
/// angle at the same squeeze: the rounding of the inputs turns that small force by up to
/// 4.5e-3 rad.
#[test]
fn f32_on_a_steep_grasp_is_as_good_as_its_squeeze() {
    let c = Case {
        kind: Kind::Bounded,
        r: [
            [0.09610562784217347, 0.0038570927469023485],
            [0.09681274802722709, -0.06488362617040776],
        ],
        n: [
            [-0.995205330551121, -0.09780771974969059],
            [-0.4887198388532472, 0.872440782581406],
        ],
        f: [
            [-3.869356365311388, 13.621320005636557],
            [0.14056785442042996, -13.749248663967084],
        ],
        mu: 1.1921731296534157,
        margin_rad: 0.1469854525729704,
        max_force_n: 44.97585950515455,
    };
    check(&c).unwrap();
    let (d64, d32) = (c.decide(), c.decide_f32());
    assert_eq!(
        (d64.source, d32.source),
        (KSource::LeastSqueeze, KSource::LeastSqueeze)
    );
    let (k64, k32) = (d64.k_n, f64::from(d32.k_n));
    assert!((k32 - k64).abs() < 1e-6 * k64.abs(), "{k64} {k32}");
    let (w64, w32) = (
        c.worst_if_pushing(k64).unwrap(),
        c.worst_if_pushing(k32).unwrap(),
    );
    assert!(
        (w64 - w32).abs() > 1e-3,
        "no longer steep: test the case again"
    );
    let at = c.at(k32)[1].1;
    assert!((f64::from(d32.theta_rad[1]) - at).abs() > 1e-3);
    assert!(rounding_turn(&c, 1, k32) > 4e-3);
    agree(&c).unwrap();
}

/// Flat: a squeeze of 1e4 N, far out where finger 1's angle creeps down to its limit, 1e-4 rad
/// below the margin angle (about 1e-8 rad per N). The f32 rounding of the inputs and of the
/// margin moves the angle by about 1e-7 rad, and so the squeeze by some 10 N; the angle at the
/// f32 squeeze is still the margin angle.
#[test]
fn f32_on_a_flat_grasp_is_as_good_as_its_angle() {
    let (mu, margin): (f64, f64) = (0.5, 2f64.to_radians());
    let alpha = mu.atan() - margin;
    let delta = 1e-4;
    let c = Case {
        kind: Kind::HalfInfinite,
        r: [[0.0, 0.05], [0.0, -0.05]],
        n: [unit(-FRAC_PI_2 + alpha - delta), [0.0, 1.0]],
        f: [[-1.0, 0.0], [1.0, 0.0]],
        mu,
        margin_rad: margin,
        max_force_n: 3e4,
    };
    check(&c).unwrap();
    let (d64, d32) = (c.decide(), c.decide_f32());
    assert_eq!(
        (d64.source, d32.source),
        (KSource::LeastSqueeze, KSource::LeastSqueeze)
    );
    let (k64, k32) = (d64.k_n, f64::from(d32.k_n));
    // Where finger 1's angle, alpha - delta + atan(1/|k|), reaches alpha.
    assert!((k64 + 1.0 / delta.tan()).abs() < 1e-6 * k64.abs(), "{k64}");
    assert!(
        (k32 - k64).abs() > 1e-4 * k64.abs(),
        "no longer flat: test the case again ({k64} {k32})"
    );
    let w32 = c.worst_if_pushing(k32).unwrap();
    assert!((w32 - alpha).abs() < 1e-6, "{w32} {alpha}");
    agree(&c).unwrap();
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(3000))]
    #[test]
    fn least_squeeze_matches_brute_force(c in case()) {
        prop_assume!(distinct_contacts(&c));
        check(&c)?;
    }

    #[test]
    fn f32_least_squeeze_agrees_with_f64(c in case()) {
        prop_assume!(distinct_contacts(&c));
        agree(&c)?;
    }
}

/// What the solver met: used to show that the generator produces every case kind many times.
#[derive(Debug, Default)]
struct Seen {
    /// Least squeeze, the admissible set (before the force limit) bounded.
    bounded: usize,
    /// Least squeeze, the admissible set running on to infinity before the force limit.
    half_infinite: usize,
    /// Least squeeze with k = 0 (no squeeze needed), of the two above.
    zero_squeeze: usize,
    /// Best effort although the margin leaves a cone: nothing within the limit meets it.
    empty_within_limit: usize,
    /// ... of which the command leaves a friction cone (slip risk).
    empty_slip_risk: usize,
    /// ... of which the command is inside the friction cones, only the margin is lost.
    empty_held: usize,
    /// ... of which no k within the limit makes both fingers push.
    empty_pulling: usize,
    /// ... of which k sits at the force limit.
    empty_force_limited: usize,
    /// The margin leaves no cone (margin >= atan(mu)).
    no_cone: usize,
    /// The margin leaves a cone of less than 1e-3 rad.
    sliver_of_a_cone: usize,
    /// No k makes both fingers push.
    infeasible: usize,
    /// Best effort: the admissible set is open at a vanished force nearest to zero.
    vanishing_end: usize,
}

#[test]
fn generator_covers_every_case_kind() {
    use proptest::strategy::ValueTree;
    use proptest::test_runner::TestRunner;
    let mut runner = TestRunner::deterministic();
    let strat = case();
    let mut seen = Seen::default();
    let mut by_kind = std::collections::BTreeMap::<String, usize>::new();
    for _ in 0..4000 {
        let c = strat.new_tree(&mut runner).unwrap().current();
        if !distinct_contacts(&c) {
            continue;
        }
        *by_kind.entry(format!("{:?}", c.kind)).or_default() += 1;
        let d = c.decide();
        let alpha = c.alpha();
        if alpha <= 0.0 {
            seen.no_cone += 1;
        } else if alpha < 1e-3 {
            seen.sliver_of_a_cone += 1;
        }
        match d.source {
            KSource::LeastSqueeze => {
                if c.unbounded_towards(1.0) || c.unbounded_towards(-1.0) {
                    seen.half_infinite += 1;
                } else {
                    seen.bounded += 1;
                }
                if d.k_n == 0.0 {
                    seen.zero_squeeze += 1;
                }
            }
            KSource::BestEffort if alpha > 0.0 && c.kind == Kind::VanishingEnd => {
                seen.vanishing_end += 1;
            }
            KSource::BestEffort if alpha > 0.0 => {
                seen.empty_within_limit += 1;
                match d.status {
                    GripStatus::SlipRisk => seen.empty_slip_risk += 1,
                    GripStatus::Held => seen.empty_held += 1,
                    GripStatus::Pulling => seen.empty_pulling += 1,
                }
                if d.force_limited {
                    seen.empty_force_limited += 1;
                }
            }
            KSource::Infeasible => seen.infeasible += 1,
            _ => {}
        }
    }
    println!("{seen:#?}\nby generator: {by_kind:?}");
    for (name, n) in [
        ("bounded", seen.bounded),
        ("half_infinite", seen.half_infinite),
        ("zero_squeeze", seen.zero_squeeze),
        ("empty_within_limit", seen.empty_within_limit),
        ("empty_slip_risk", seen.empty_slip_risk),
        ("empty_held", seen.empty_held),
        ("empty_force_limited", seen.empty_force_limited),
        ("no_cone", seen.no_cone),
        ("infeasible", seen.infeasible),
        ("vanishing_end", seen.vanishing_end),
    ] {
        assert!(n > 100, "{name}: {n} ({seen:?})");
    }
    assert!(seen.sliver_of_a_cone > 10, "{seen:?}");
    assert!(seen.empty_pulling > 10, "{seen:?}");
}

/// The constructions do what their names say (the brute force checks the rest).
#[test]
fn each_construction_gives_its_kind() {
    use proptest::strategy::ValueTree;
    use proptest::test_runner::TestRunner;
    let mut runner = TestRunner::deterministic();
    for _ in 0..500 {
        let b = bounded().new_tree(&mut runner).unwrap().current();
        assert!(!b.unbounded_towards(1.0) && !b.unbounded_towards(-1.0));
        assert_eq!(b.decide().source, KSource::LeastSqueeze, "{b:?}");
        let h = half_infinite().new_tree(&mut runner).unwrap().current();
        assert!(h.unbounded_towards(1.0) || h.unbounded_towards(-1.0));
        assert_eq!(h.decide().source, KSource::LeastSqueeze, "{h:?}");
        let e = empty_within_limit()
            .new_tree(&mut runner)
            .unwrap()
            .current();
        assert_eq!(e.decide().source, KSource::BestEffort, "{e:?}");
        let i = infeasible().new_tree(&mut runner).unwrap().current();
        assert_eq!(i.decide().source, KSource::Infeasible, "{i:?}");
        let v = vanishing_end().new_tree(&mut runner).unwrap().current();
        assert_eq!(v.vanishing_point(0), Some(0.0));
        assert_eq!(v.decide().source, KSource::BestEffort, "{v:?}");
        let n = no_cone().new_tree(&mut runner).unwrap().current();
        if n.alpha() <= 0.0 {
            let s = n.decide().source;
            assert!(
                matches!(s, KSource::BestEffort | KSource::Infeasible),
                "{n:?}"
            );
        }
    }
}

/// The force-limit example of the unit tests, through the reference: 15 N of tangential force
/// at mu = 0.5 needs 30 N of squeeze, the limit is 20 N.
#[test]
fn over_the_force_limit_is_best_effort_at_the_limit() {
    let c = Case {
        kind: Kind::EmptyWithinLimit,
        r: [[0.0, 0.05], [0.0, -0.05]],
        n: [[0.0, -1.0], [0.0, 1.0]],
        f: [[15.0, 0.0], [15.0, 0.0]],
        mu: 0.5,
        margin_rad: 2f64.to_radians(),
        max_force_n: 20.0,
    };
    let d = c.decide();
    assert_eq!(d.source, KSource::BestEffort);
    assert_eq!(d.status, GripStatus::SlipRisk);
    assert_eq!(d.k_n, -20.0);
    check(&c).unwrap();
    // P1 = (15, -20) against n1 = (0, -1): 15 N tangential, 20 N normal.
    assert!((d.theta_rad[0] - (15f64 / 20.0).atan()).abs() < 1e-12);
}
