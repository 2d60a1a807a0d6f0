// Backward stage: one workgroup per lobe gathers, over the pixels its support covers (tiles by the
// exact test, one pixel per invocation per tile), the sums of cpu/backward.rs (RawGrad):
// sw_c = sum g_c G, sg = sum beta G, sm = sum beta K g, ss = sum beta K g g^T with
// g_c = dL/dI_c, beta = sum_c g_c w_c, g = Sigma_px^-1 d. No atomics: a tree reduction in
// workgroup memory, then invocation 0 writes 12 floats per lobe.

struct BackParams {
    grid: Grid,
    n_lobes: u32,
    channels: u32,
    use_mask: u32,
    pad0: u32,
}

const NSUM: u32 = 10u;

@group(0) @binding(0) var<uniform> P: BackParams;
@group(0) @binding(1) var<storage, read> lobes: array<Lobe>;
@group(0) @binding(2) var<storage, read> mask: array<u32>;
@group(0) @binding(3) var<storage, read> dl: array<f32>;
@group(0) @binding(4) var<storage, read_write> out: array<f32>;

var<workgroup> red: array<array<f32, 10>, 256>;

@compute @workgroup_size(256)
fn backward(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) num: vec3<u32>,
            @builtin(local_invocation_index) lid: u32) {
    let k = flat_group(wid, num);
    if k >= P.n_lobes {
        return;
    }
    let l = lobes[k];
    var s: array<f32, 10>;
    for (var i = 0u; i < NSUM; i++) {
        s[i] = 0.0;
    }
    let rect = tile_rect(l, P.grid);
    if rect.ok {
        for (var ty = rect.r.y; ty <= rect.r.w; ty++) {
            for (var tx = rect.r.x; tx <= rect.r.z; tx++) {
                if !ellipse_hits_tile(l, P.grid, tx, ty) {
                    continue;
                }
                let x = tx * TILE + lid % TILE;
                let y = ty * TILE + lid / TILE;
                if x >= P.grid.width || y >= P.grid.height {
                    continue;
                }
                let dy = f32(P.grid.row0 + y) + 0.5 - l.my;
                if !row_may_hit(l, dy) {
                    continue;
                }
                let p = y * P.grid.width + x;
                if P.use_mask != 0u && !mask_admits(mask[p], l.id) {
                    continue;
                }
                let pg = pixel_weight_grad(l, f32(x) + 0.5 - l.mx, dy);
                var beta = 0.0;
                for (var c = 0u; c < P.channels; c++) {
                    let gc = dl[p * P.channels + c];
                    s[c] += gc * pg.g;
                    beta += gc * l.w[c];
                }
                let bk = beta * pg.k;
                s[4] += beta * pg.g;
                s[5] += bk * pg.gx;
                s[6] += bk * pg.gy;
                s[7] += bk * pg.gx * pg.gx;
                s[8] += bk * pg.gx * pg.gy;
                s[9] += bk * pg.gy * pg.gy;
            }
        }
    }
    red[lid] = s;
    workgroupBarrier();
    for (var off = 128u; off > 0u; off = off >> 1u) {
        if lid < off {
            for (var i = 0u; i < NSUM; i++) {
                red[lid][i] += red[lid + off][i];
            }
        }
        workgroupBarrier();
    }
    if lid == 0u {
        for (var i = 0u; i < NSUM; i++) {
            out[k * 12u + i] = red[0][i];
        }
        out[k * 12u + 10u] = 0.0;
        out[k * 12u + 11u] = 0.0;
    }
}
