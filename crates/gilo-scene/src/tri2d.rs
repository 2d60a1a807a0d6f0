//! 2D triangle geometry shared by the UV rasteriser, the atlas check and the screen rasteriser:
//! signed area, bounds, and point coverage with a fill rule that gives a point on an edge
//! shared by two triangles to exactly one of them.

/// Twice the signed area of a 2D triangle: `(b − a) × (c − a)`.
pub(crate) fn signed_doubled_area(c: &[[f64; 2]; 3]) -> f64 {
    (c[1][0] - c[0][0]) * (c[2][1] - c[0][1]) - (c[1][1] - c[0][1]) * (c[2][0] - c[0][0])
}

/// The bounding box `(min, max)` of a 2D triangle.
pub(crate) fn bounds(c: &[[f64; 2]; 3]) -> ([f64; 2], [f64; 2]) {
    let lo = [0, 1].map(|k| c.iter().map(|p| p[k]).fold(f64::INFINITY, f64::min));
    let hi = [0, 1].map(|k| c.iter().map(|p| p[k]).fold(f64::NEG_INFINITY, f64::max));
    (lo, hi)
}

/// The barycentric weights `(b0, b1, b2)` of `p` in triangle `c` (either orientation) when `p`
/// is inside, `p = Σ b_k c_k`, `Σ b_k = 1`; `None` outside or for a zero-area triangle. A point
/// exactly on an edge belongs to the triangle when the edge, taken in the triangle's positive
/// orientation, points up (`dy > 0`) or is horizontal pointing left; the reverse edge of the
/// neighbour is then not owned, and both compute the same edge function (on the edge's
/// canonical, lexicographic orientation), so exactly one of them takes the point.
pub(crate) fn covering_weights(c: &[[f64; 2]; 3], p: [f64; 2]) -> Option<[f64; 3]> {
    let doubled = signed_doubled_area(c);
    if doubled == 0.0 || !doubled.is_finite() {
        return None;
    }
    let order = if doubled > 0.0 { [0, 1, 2] } else { [0, 2, 1] };
    let q = order.map(|k| c[k]);
    // Edge k lies opposite corner k; its function is the doubled area of (edge, p).
    let e = [0, 1, 2].map(|k| edge_function(q[(k + 1) % 3], q[(k + 2) % 3], p));
    let owned = |k: usize| {
        let (a, b) = (q[(k + 1) % 3], q[(k + 2) % 3]);
        let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
        dy > 0.0 || (dy == 0.0 && dx < 0.0)
    };
    if !(0..3).all(|k| e[k] > 0.0 || (e[k] == 0.0 && owned(k))) {
        return None;
    }
    let sum = e[0] + e[1] + e[2];
    let mut w = [0.0; 3];
    for k in 0..3 {
        w[order[k]] = e[k] / sum;
    }
    Some(w)
}

/// Twice the signed area of `(a, b, p)`, computed on the edge's lexicographically ordered ends
/// and negated for the other direction, so that `a → b` and `b → a` give exact negatives.
fn edge_function(a: [f64; 2], b: [f64; 2], p: [f64; 2]) -> f64 {
    let (s, e, sign) = if (a[0], a[1]) <= (b[0], b[1]) { (a, b, 1.0) } else { (b, a, -1.0) };
    sign * ((e[0] - s[0]) * (p[1] - s[1]) - (e[1] - s[1]) * (p[0] - s[0]))
}

/// The pixel or texel indices `first ..= last` whose centres `k + ½` lie in `[lo, hi]`, clamped
/// to `0..n` (empty when `last < first`).
pub(crate) fn centre_range(lo: f64, hi: f64, n: u32) -> (i64, i64) {
    let first = (lo - 0.5).ceil().max(0.0) as i64;
    let last = (hi - 0.5).floor().min(n as f64 - 1.0) as i64;
    (first, last)
}
