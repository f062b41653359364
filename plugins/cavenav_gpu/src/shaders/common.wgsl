// Shared by every kernel of cavenav_gpu: the pass parameters and the exact arithmetic helpers.
//
// Bit-identity with the CPU caster (cavenav_sensors) rests on three rules:
// 1. Only operations that Vulkan, Metal and D3D round correctly are used on floats: add,
//    subtract, multiply, compare, abs, and conversions of small integers. Division is not
//    among them (2.5 ULP allowed), so it is done in integers (`div_rn`).
// 2. No product may be fused with a following add (an FMA rounds once, the CPU twice): every
//    product that feeds an add goes through `opaque`, which the compiler cannot see through.
// 3. No infinity or NaN is ever produced on purpose (WGSL lets compilers assume there are
//    none): "never" is a large finite sentinel, and invalid inputs are flagged by the host.

// Per-pass parameters (one uniform block, 16 words).
struct Params {
    // Agents in this pass.
    agent_count: u32,
    // Index of this pass's first agent in the agent buffer.
    agent_base: u32,
    // Workgroups per row of the dispatch grid (agents = groups_x * row + column).
    groups_x: u32,
    // Always 0, but only the GPU knows that at run time: see `opaque`.
    zero: u32,
    // LiDAR rays per agent; 0 skips the LiDAR in this pass.
    lidar_rays: u32,
    // Camera columns; 0 skips the camera in this pass.
    cam_width: u32,
    // Camera rows.
    cam_height: u32,
    // u32 words per agent image (height * width * 3 bytes, rounded up to whole words).
    cam_words: u32,
    // Max ranges in cells.
    lidar_max_range: f32,
    cam_max_range: f32,
    // Word offsets into `tables`: LiDAR offsets, camera offsets, background rows, the shade's
    // steps, the misses' half heights, each column's half-height steps.
    lidar_table: u32,
    cam_table: u32,
    bg_table: u32,
    shade_table: u32,
    miss_table: u32,
    half_table: u32,
}

@group(0) @binding(0) var<uniform> params: Params;

// Largest finite f32: stands for "never" (a boundary an axis never crosses) and for quotients
// beyond the range.
const F32_MAX: f32 = 3.40282347e38;

// `x`, unchanged, through a door the optimiser cannot open: it must round `x` to f32 before
// using it, so `opaque(a * b) + c` is a multiply and an add, never a fused multiply-add.
fn opaque(x: f32) -> f32 {
    return bitcast<f32>(bitcast<u32>(x) | params.zero);
}

// True when the bits of `x` are +0 or -0.
fn is_zero(x: f32) -> bool {
    return (bitcast<u32>(x) & 0x7fffffffu) == 0u;
}

// Correctly rounded `a / b` (IEEE round to nearest, ties to even) for finite `a >= 0` and
// `b > 0`, done in integers so that every GPU returns the CPU's bits. Subnormal operands read
// as zero; a quotient beyond f32::MAX reads as F32_MAX and one below the normal range as 0.
fn div_rn(a: f32, b: f32) -> f32 {
    let ab = bitcast<u32>(a) & 0x7fffffffu;
    let bb = bitcast<u32>(b) & 0x7fffffffu;
    let ea = i32(ab >> 23u);
    let eb = i32(bb >> 23u);
    if (ea == 0) {
        return 0.0;
    }
    if (eb == 0) {
        return F32_MAX;
    }
    var ma = (ab & 0x7fffffu) | 0x800000u;
    let mb = (bb & 0x7fffffu) | 0x800000u;
    var e = ea - eb + 127;
    if (ma < mb) {
        ma = ma << 1u;
        e = e - 1;
    }
    // Restoring division, one quotient bit per step (branch-free: vectorises on software
    // adapters): 25 bits, the leading 1, 23 fraction bits and a round bit; the final remainder
    // is the sticky bit. (Four steps of base 256 with the exact u32 `/` give the same bits but
    // ran 15% slower on llvmpipe.)
    var q = 0u;
    var r = ma;
    for (var i = 0u; i < 25u; i = i + 1u) {
        let ge = r >= mb;
        r = select(r, r - mb, ge) << 1u;
        q = (q << 1u) | select(0u, 1u, ge);
    }
    let round_bit = q & 1u;
    q = q >> 1u;
    if (round_bit == 1u && (r != 0u || (q & 1u) == 1u)) {
        q = q + 1u;
    }
    if (q == 0x1000000u) {
        q = 0x800000u;
        e = e + 1;
    }
    if (e >= 255) {
        return F32_MAX;
    }
    if (e <= 0) {
        return 0.0;
    }
    return bitcast<f32>((u32(e) << 23u) | (q & 0x7fffffu));
}
