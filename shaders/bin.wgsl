// Binning stage, two passes over lobes through one function, bin_lobe: `count` adds 1 to
// counts[tile * n_sub + sub] for every tile the lobe's support hits (exact ellipse-tile test);
// `emit` writes the lobe index at offsets[..] + an atomic cursor. sub = lobe / SORT_BLOCK keeps
// every (tile, sub) segment short enough for sort.wgsl, and concatenating a tile's segments in
// sub order gives its lobes in index order once each segment is sorted.

struct BinParams {
    grid: Grid,
    n_lobes: u32,
    n_sub: u32,
    sub_shift: u32,
    pad0: u32,
}

@group(0) @binding(0) var<uniform> P: BinParams;
@group(0) @binding(1) var<storage, read> lobes: array<Lobe>;
@group(0) @binding(2) var<storage, read_write> counts: array<atomic<u32>>;
@group(0) @binding(3) var<storage, read> offsets: array<u32>;
@group(0) @binding(4) var<storage, read_write> cursor: array<atomic<u32>>;
@group(0) @binding(5) var<storage, read_write> pairs: array<u32>;

fn bin_lobe(k: u32, emit: bool) {
    let l = lobes[k];
    let rect = tile_rect(l, P.grid);
    if !rect.ok {
        return;
    }
    let sub = k >> P.sub_shift;
    for (var ty = rect.r.y; ty <= rect.r.w; ty++) {
        for (var tx = rect.r.x; tx <= rect.r.z; tx++) {
            if ellipse_hits_tile(l, P.grid, tx, ty) {
                let s = (ty * P.grid.tiles_x + tx) * P.n_sub + sub;
                if emit {
                    let slot = offsets[s] + atomicAdd(&cursor[s], 1u);
                    pairs[slot] = k;
                } else {
                    atomicAdd(&counts[s], 1u);
                }
            }
        }
    }
}

@compute @workgroup_size(256)
fn count(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) num: vec3<u32>,
         @builtin(local_invocation_index) lid: u32) {
    let k = flat_group(wid, num) * 256u + lid;
    if k < P.n_lobes {
        bin_lobe(k, false);
    }
}

@compute @workgroup_size(256)
fn emit(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) num: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let k = flat_group(wid, num) * 256u + lid;
    if k < P.n_lobes {
        bin_lobe(k, true);
    }
}
