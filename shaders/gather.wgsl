// Gather stage: one 16x16 workgroup per tile; each invocation owns one pixel and adds, in lobe
// index order, w * G(p) of every lobe in the tile's list (lobes staged through workgroup memory
// in batches of 128). With use_mask, a lobe adds only where mask_admits(mask, id). The image accumulates
// across lobe batches (read, add, write), so chunked renders sum in the same order.

struct GatherParams {
    grid: Grid,
    n_tiles: u32,
    n_sub: u32,
    channels: u32,
    use_mask: u32,
}

const BATCH: u32 = 128u;

@group(0) @binding(0) var<uniform> P: GatherParams;
@group(0) @binding(1) var<storage, read> lobes: array<Lobe>;
@group(0) @binding(2) var<storage, read> counts: array<u32>;
@group(0) @binding(3) var<storage, read> offsets: array<u32>;
@group(0) @binding(4) var<storage, read> pairs: array<u32>;
@group(0) @binding(5) var<storage, read> mask: array<u32>;
@group(0) @binding(6) var<storage, read_write> image: array<f32>;

var<workgroup> cache: array<Lobe, 128>;
var<workgroup> range: vec2<u32>;

@compute @workgroup_size(16, 16)
fn gather(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) num: vec3<u32>,
          @builtin(local_invocation_id) loc: vec3<u32>,
          @builtin(local_invocation_index) lid: u32) {
    let t = flat_group(wid, num);
    if t >= P.n_tiles {
        return;
    }
    if lid == 0u {
        let a = t * P.n_sub;
        let b = a + P.n_sub - 1u;
        range = vec2<u32>(offsets[a], offsets[b] + counts[b]);
    }
    let r = workgroupUniformLoad(&range);
    if r.y == r.x {
        return;
    }
    let x = (t % P.grid.tiles_x) * TILE + loc.x;
    let y = (t / P.grid.tiles_x) * TILE + loc.y;
    let inside = x < P.grid.width && y < P.grid.height;
    let p = y * P.grid.width + x;
    var acc = vec4<f32>(0.0);
    var m = 0u;
    if inside {
        for (var c = 0u; c < P.channels; c++) {
            acc[c] = image[p * P.channels + c];
        }
        if P.use_mask != 0u {
            m = mask[p];
        }
    }
    let px = f32(x) + 0.5;
    let py = f32(P.grid.row0 + y) + 0.5;
    for (var b = r.x; b < r.y; b += BATCH) {
        let nb = min(BATCH, r.y - b);
        workgroupBarrier();
        if lid < nb {
            cache[lid] = lobes[pairs[b + lid]];
        }
        workgroupBarrier();
        for (var j = 0u; j < nb; j++) {
            let l = cache[j];
            let v = pixel_weight(l, px - l.mx, py - l.my);
            let e = select(v, 0.0, P.use_mask != 0u && !mask_admits(m, l.id));
            acc = acc + l.w * e;
        }
    }
    if inside {
        for (var c = 0u; c < P.channels; c++) {
            image[p * P.channels + c] = acc[c];
        }
    }
}
