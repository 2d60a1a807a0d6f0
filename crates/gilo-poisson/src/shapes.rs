//! The built-in domains (see [`crate::domain::Domain::builtin`]).
//!
//! * `disk`: the unit circle as a regular 1024-gon with vertices at `φ_k = 2πk/1024`, counter-
//!   clockwise from `+x`, so `z = φ/2π` at the vertices (and within `O(1/n²)` between them). The
//!   polygon is within `1 − cos(π/1024) ≈ 4.7·10⁻⁶` of the circle, far below the WoS ε-shell.
//! * `square`: `[−1, 1]²`, counter-clockwise from the corner `(−1, −1)`.
//! * `occluder`: the square plus a closed inner obstacle (a thin wall `0.16 × 1.0` centred at
//!   `(0.15, 0)`, rotated by 20°), which is a hole of the interior.
//! * `open-curve`: the square plus an open slit `y = −0.1 + 0.3 sin(πx/1.2)`, `x ∈ [−0.6, 0.6]`.
//!   Its upper face (left of increasing x) comes first in z, then its lower face.
//! * `star`: an eight-armed star `r(φ) = 0.3 + 0.65 cos¹²(4φ)` (thin arms, like the paper's
//!   Octopus), a 2048-gon counter-clockwise from `+x`.
//! * `octopus`: the paper's timing shape, after its Octopus: a round body `r = 0.3` with eight
//!   arms `r = 0.3 + 0.62 cos⁶(4t)` that curl, each point turned by `1.1 ((r − 0.3)/0.62)²`
//!   radians about the centre. The turn depends on `r` alone, so both flanks of an arm turn alike
//!   and the outline stays simple. A 4096-gon.

use crate::domain::Curve;
use std::f64::consts::TAU;

/// Names of the built-in domains.
pub(crate) const NAMES: [&str; 6] = ["disk", "square", "occluder", "open-curve", "star", "octopus"];

/// The curves of a built-in domain, or `None` for an unknown name.
pub(crate) fn builtin(name: &str) -> Option<Vec<Curve>> {
    Some(match name {
        "disk" => vec![polar(1024, |_| 1.0)],
        "square" => vec![square()],
        "occluder" => vec![square(), wall()],
        "open-curve" => vec![square(), slit()],
        "star" => vec![polar(2048, |phi| 0.3 + 0.65 * (4.0 * phi).cos().powi(12))],
        "octopus" => vec![octopus()],
        _ => return None,
    })
}

/// A closed star-shaped polygon `r(φ_k)(cos φ_k, sin φ_k)`, `φ_k = 2πk/n`.
fn polar(n: usize, r: impl Fn(f64) -> f64) -> Curve {
    let points = (0..n)
        .map(|k| {
            let phi = TAU * k as f64 / n as f64;
            let (s, c) = phi.sin_cos();
            let rho = r(phi);
            [rho * c, rho * s]
        })
        .collect();
    Curve { points, closed: true }
}

fn octopus() -> Curve {
    let n = 4096;
    let points = (0..n)
        .map(|k| {
            let t = TAU * k as f64 / n as f64;
            let arm = (4.0 * t).cos().powi(6);
            let r = 0.3 + 0.62 * arm;
            let (s, c) = (t + 1.1 * arm * arm).sin_cos();
            [r * c, r * s]
        })
        .collect();
    Curve { points, closed: true }
}

fn square() -> Curve {
    Curve { points: vec![[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]], closed: true }
}

fn wall() -> Curve {
    let (s, c) = 20f64.to_radians().sin_cos();
    let corners = [[-0.08, -0.5], [0.08, -0.5], [0.08, 0.5], [-0.08, 0.5]];
    let points = corners.iter().map(|[x, y]| [0.15 + c * x - s * y, c * y + s * x]).collect();
    Curve { points, closed: true }
}

fn slit() -> Curve {
    let n = 33;
    let points = (0..n)
        .map(|k| {
            let x = -0.6 + 1.2 * k as f64 / (n - 1) as f64;
            [x, -0.1 + 0.3 * (std::f64::consts::PI * x / 1.2).sin()]
        })
        .collect();
    Curve { points, closed: false }
}
