// Exclusive prefix sum, in place, over `n` u32 values in blocks of 256: `scan_blocks` scans each
// block (Hillis-Steele) and writes its total to sums[block]; the host scans `sums` the same way
// (recursively) and `add_sums` adds each block's scanned total back.

struct ScanParams {
    n: u32,
    pad0: u32,
    pad1: u32,
    pad2: u32,
}

@group(0) @binding(0) var<uniform> S: ScanParams;
@group(0) @binding(1) var<storage, read_write> data: array<u32>;
@group(0) @binding(2) var<storage, read_write> sums: array<u32>;

var<workgroup> tmp: array<u32, 256>;

@compute @workgroup_size(256)
fn scan_blocks(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) num: vec3<u32>,
               @builtin(local_invocation_index) lid: u32) {
    let b = flat_group(wid, num);
    let i = b * 256u + lid;
    var v = 0u;
    if i < S.n {
        v = data[i];
    }
    tmp[lid] = v;
    workgroupBarrier();
    for (var off = 1u; off < 256u; off = off << 1u) {
        var a = 0u;
        if lid >= off {
            a = tmp[lid - off];
        }
        workgroupBarrier();
        tmp[lid] = tmp[lid] + a;
        workgroupBarrier();
    }
    if i < S.n {
        data[i] = tmp[lid] - v;
    }
    if lid == 255u {
        sums[b] = tmp[255];
    }
}

@compute @workgroup_size(256)
fn add_sums(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) num: vec3<u32>,
            @builtin(local_invocation_index) lid: u32) {
    let b = flat_group(wid, num);
    let i = b * 256u + lid;
    if i < S.n {
        data[i] = data[i] + sums[b];
    }
}
