// Sort stage: one workgroup per tile sorts each of its (tile, sub) segments of lobe indices
// ascending (bitonic sort in workgroup memory; segments hold at most SORT_BLOCK = 2048 entries,
// one per lobe of a sub-block). The emit pass filled them in arbitrary order; after this the
// tile's list is in lobe-index order, so the gather is deterministic.

struct SortParams {
    n_tiles: u32,
    n_sub: u32,
    pad0: u32,
    pad1: u32,
}

const SORT_BLOCK: u32 = 2048u;

@group(0) @binding(0) var<uniform> P: SortParams;
@group(0) @binding(1) var<storage, read> counts: array<u32>;
@group(0) @binding(2) var<storage, read> offsets: array<u32>;
@group(0) @binding(3) var<storage, read_write> pairs: array<u32>;

var<workgroup> keys: array<u32, 2048>;
var<workgroup> seg: vec2<u32>;

@compute @workgroup_size(256)
fn sort_tiles(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) num: vec3<u32>,
              @builtin(local_invocation_index) lid: u32) {
    let t = flat_group(wid, num);
    if t >= P.n_tiles {
        return;
    }
    for (var s = 0u; s < P.n_sub; s++) {
        if lid == 0u {
            let idx = t * P.n_sub + s;
            seg = vec2<u32>(offsets[idx], counts[idx]);
        }
        let sg = workgroupUniformLoad(&seg);
        let start = sg.x;
        let n = sg.y;
        if n > 1u {
            var m = 2u;
            while m < n {
                m = m << 1u;
            }
            for (var i = lid; i < m; i += 256u) {
                var key = 0xffffffffu;
                if i < n {
                    key = pairs[start + i];
                }
                keys[i] = key;
            }
            workgroupBarrier();
            for (var k = 2u; k <= m; k = k << 1u) {
                for (var j = k >> 1u; j > 0u; j = j >> 1u) {
                    for (var i = lid; i < m; i += 256u) {
                        let o = i ^ j;
                        if o > i {
                            let a = keys[i];
                            let b = keys[o];
                            let up = (i & k) == 0u;
                            if (a > b) == up {
                                keys[i] = b;
                                keys[o] = a;
                            }
                        }
                    }
                    workgroupBarrier();
                }
            }
            for (var i = lid; i < n; i += 256u) {
                pairs[start + i] = keys[i];
            }
        }
        workgroupBarrier();
    }
}
