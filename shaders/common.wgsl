// gilo-raster common definitions: the per-lobe and per-pixel functions of
// crates/gilo-raster/src/{exp,lobe,tiles}.rs, written with the same operations in the same order
// so the GPU and CPU paths agree to rounding. Prepended to every stage file.

// A lobe in pixel coordinates (64 bytes; RasterLobe in lobe.rs). Value at offset d = p - mu:
// w * exp(ln_norm - q/2) * s(q), q = |U d|^2, s = smoothstep taper ending at q_cut.
struct Lobe {
    mx: f32,
    my: f32,
    u11: f32,
    u21: f32,
    u22: f32,
    ln_norm: f32,
    q_cut: f32,
    inv_band: f32,
    id: u32,
    ext_x: f32,
    ext_y: f32,
    pad: f32,
    w: vec4<f32>,
}

const TILE: u32 = 16u;
const LOG2E: f32 = 1.442695040888963407359924681001892137;
const P0: f32 = 1.0000001;
const P1: f32 = 0.69314697;
const P2: f32 = 0.2402212;
const P3: f32 = 0.055507135;
const P4: f32 = 0.009675549;
const P5: f32 = 0.0013276405;

// exp(x) = 2^n * p(f), t = clamp(x log2 e, -126, 64), n = round(t), f = t - n (exp.rs).
fn exp_approx(x: f32) -> f32 {
    let t = min(max(x * LOG2E, -126.0), 64.0);
    let n = round(t);
    let f = t - n;
    let p = P0 + f * (P1 + f * (P2 + f * (P3 + f * (P4 + f * P5))));
    let scale = bitcast<f32>(u32(i32(n) + 127) << 23u);
    return p * scale;
}

// q = |U d|^2 (lobe.rs: mahalanobis).
fn mahalanobis(l: Lobe, dx: f32, dy: f32) -> f32 {
    let u1 = l.u11 * dx;
    let u2 = l.u21 * dx + l.u22 * dy;
    return u1 * u1 + u2 * u2;
}

struct Terms {
    u1: f32,
    u2: f32,
    e: f32,
    t: f32,
}

// u = U d, e = exp(ln_norm - q/2), t = clamp((q_cut - q) inv_band, 0, 1) (lobe.rs: pixel_terms).
fn pixel_terms(l: Lobe, dx: f32, dy: f32) -> Terms {
    let u1 = l.u11 * dx;
    let u2 = l.u21 * dx + l.u22 * dy;
    let q = u1 * u1 + u2 * u2;
    let e = exp_approx(l.ln_norm - 0.5 * q);
    let t = min(max((l.q_cut - q) * l.inv_band, 0.0), 1.0);
    return Terms(u1, u2, e, t);
}

// G = e * t^2 (3 - 2t) (lobe.rs: pixel_weight).
fn pixel_weight(l: Lobe, dx: f32, dy: f32) -> f32 {
    let p = pixel_terms(l, dx, dy);
    return p.e * (p.t * p.t * (3.0 - 2.0 * p.t));
}

struct PixelGrad {
    g: f32,
    k: f32,
    gx: f32,
    gy: f32,
}

// G, K = dG/dq = e (ds/dq - s/2), and Sigma_px^-1 d = U^T u (lobe.rs: pixel_weight_grad).
fn pixel_weight_grad(l: Lobe, dx: f32, dy: f32) -> PixelGrad {
    let p = pixel_terms(l, dx, dy);
    let s = p.t * p.t * (3.0 - 2.0 * p.t);
    let ds = -6.0 * p.t * (1.0 - p.t) * l.inv_band;
    return PixelGrad(p.e * s, p.e * (ds - 0.5 * s), l.u11 * p.u1 + l.u21 * p.u2, l.u22 * p.u2);
}

// Pixel indices i with centre i + 1/2 in [c - e, c + e], clipped to first..first + n; z = 1 when
// non-empty (tiles.rs: pixel_span).
fn pixel_span(c: f32, e: f32, first: u32, n: u32) -> vec3<u32> {
    let lo = max(ceil(c - e - 0.5), f32(first));
    let hi = min(floor(c + e - 0.5), f32(first + n) - 1.0);
    if lo > hi {
        return vec3<u32>(0u, 0u, 0u);
    }
    return vec3<u32>(u32(lo), u32(hi), 1u);
}

// The tile grid of a band: `height` rows starting at frame row `row0` (tiles.rs: TileGrid).
struct Grid {
    width: u32,
    height: u32,
    row0: u32,
    tiles_x: u32,
}

// Inclusive tile rectangle (tx0, ty0, tx1, ty1) in band tiles; valid when ok (tiles.rs: tile_rect).
struct TileRect {
    r: vec4<u32>,
    ok: bool,
}

fn tile_rect(l: Lobe, g: Grid) -> TileRect {
    let sx = pixel_span(l.mx, l.ext_x, 0u, g.width);
    let sy = pixel_span(l.my, l.ext_y, g.row0, g.height);
    let j0 = sy.x - select(0u, g.row0, sy.z == 1u);
    let j1 = sy.y - select(0u, g.row0, sy.z == 1u);
    return TileRect(vec4<u32>(sx.x / TILE, j0 / TILE, sx.y / TILE, j1 / TILE), sx.z == 1u && sy.z == 1u);
}

// Exact ellipse-tile test: min of q over the tile's in-image pixel-centre rectangle <= q_cut
// (tiles.rs: ellipse_hits_tile).
fn ellipse_hits_tile(l: Lobe, g: Grid, tx: u32, ty: u32) -> bool {
    let xa = f32(tx * TILE) + 0.5 - l.mx;
    let xb = f32(min((tx + 1u) * TILE, g.width) - 1u) + 0.5 - l.mx;
    let ya = f32(g.row0 + ty * TILE) + 0.5 - l.my;
    let yb = f32(g.row0 + min((ty + 1u) * TILE, g.height) - 1u) + 0.5 - l.my;
    if xa <= 0.0 && xb >= 0.0 && ya <= 0.0 && yb >= 0.0 {
        return true;
    }
    let sy = -l.u21 / l.u22;
    let sx = -(l.u21 * l.u22) / (l.u11 * l.u11 + l.u21 * l.u21);
    let qa = mahalanobis(l, xa, min(max(sy * xa, ya), yb));
    let qb = mahalanobis(l, xb, min(max(sy * xb, ya), yb));
    let qc = mahalanobis(l, min(max(sx * ya, xa), xb), ya);
    let qd = mahalanobis(l, min(max(sx * yb, xa), xb), yb);
    return min(min(qa, qb), min(qc, qd)) <= l.q_cut;
}

// Rows with |dy| > ext_y cannot meet the support (tiles.rs: row_may_hit).
fn row_may_hit(l: Lobe, dy: f32) -> bool {
    return abs(dy) <= l.ext_y;
}

// Workgroup index of a 2D dispatch (x fastest), used to go past 65,535 groups per dimension.
fn flat_group(wid: vec3<u32>, num: vec3<u32>) -> u32 {
    return wid.y * num.x + wid.x;
}

// Whether a lobe of id `id` adds at a pixel of mask value `m` (options.rs, mask_admits): an id
// with the top bit set adds where it shares another bit with m, any other id where it equals m.
fn mask_admits(m: u32, id: u32) -> bool {
    if (id & 0x80000000u) != 0u {
        return (m & id & 0x7fffffffu) != 0u;
    }
    return m == id;
}
