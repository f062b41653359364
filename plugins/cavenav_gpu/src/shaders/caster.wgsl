// The sensor kernel: one workgroup per agent casts its LiDAR rays and camera columns, then
// writes the camera image, row-major height x width x RGB bytes packed four to a word.
// A line-by-line port of cavenav_sensors::ray::cast_ray_dir and CameraRenderer::render, on the
// CPU renderer's own tables.
// (Appended to common.wgsl.)

// One map: where its cells start in `cells` and its size.
struct MapInfo {
    word_offset: u32,
    width: u32,
    height: u32,
    _pad: u32,
}

// One agent: position in cells, heading unit vector (computed on the host with the CPU's
// `direction_deg`), its map, and whether the heading is finite.
struct Agent {
    px: f32,
    py: f32,
    hx: f32,
    hy: f32,
    map: u32,
    heading_ok: u32,
    _pad0: u32,
    _pad1: u32,
}

// LiDAR offset unit vectors (2 words each), camera offset unit vectors (2 words each), the
// background grey of each row, the shade's 255 steps, each column's half height when its ray
// hits nothing, and each column's half-height steps (ceil(height / 2) each), at the word offsets
// in `params`.
@group(0) @binding(1) var<storage, read> tables: array<u32>;
@group(0) @binding(2) var<storage, read> maps: array<MapInfo>;
// Every map's cells, 2 bits each (0 free, 1 wall, 2 goal), 16 to a word, row-major.
@group(0) @binding(3) var<storage, read> cells: array<u32>;
@group(0) @binding(4) var<storage, read> agents: array<Agent>;
// Per agent and ray: the range's bits, with bit 31 set when the ray hit the goal.
@group(0) @binding(5) var<storage, read_write> lidar_out: array<u32>;
// Per agent: `cam_words` words of image bytes.
@group(0) @binding(6) var<storage, read_write> camera_out: array<u32>;

const FREE: u32 = 0u;
const WALL: u32 = 1u;
const GOAL: u32 = 2u;
const MISS: u32 = 3u;

const WORKGROUP: u32 = 64u;
// Most camera columns (the per-column slice table lives in workgroup memory).
const MAX_COLUMNS: u32 = 1024u;

// Per camera column of this workgroup's agent: twice the slice's half height (bits 0-15), its
// shade (bits 16-23, 0 where the ray hit nothing) and whether it is the goal (bit 24).
var<workgroup> columns: array<u32, MAX_COLUMNS>;

struct Ray {
    distance: f32,
    kind: u32,
}

fn cell_at(m: MapInfo, x: i32, y: i32) -> u32 {
    if (x < 0 || y < 0 || u32(x) >= m.width || u32(y) >= m.height) {
        return WALL;
    }
    let i = u32(y) * m.width + u32(x);
    return (cells[m.word_offset + (i >> 4u)] >> ((i & 15u) * 2u)) & 3u;
}

// True when `v` is finite and lies in [0, n) (-0 included), judged on its bits.
fn in_range(v: f32, n: u32) -> bool {
    let bits = bitcast<u32>(v);
    if ((bits & 0x7f800000u) == 0x7f800000u || bits > 0x80000000u) {
        return false;
    }
    return abs(v) < f32(n);
}

// `(v.x by.x - v.y by.y, v.y by.x + v.x by.y)`, each product rounded on its own.
fn rotate(vx: f32, vy: f32, bx: f32, by: f32) -> vec2<f32> {
    return vec2<f32>(opaque(vx * bx) - opaque(vy * by), opaque(vy * bx) + opaque(vx * by));
}

// DDA state along one axis, as in the CPU's `Axis`: `t` is the ray parameter at the next
// boundary, `after` the boundary after it and `t_after` its parameter; F32_MAX when the axis
// never steps.
struct Axis {
    origin: f32,
    inv: f32,
    step: i32,
    t: f32,
    after: f32,
    t_after: f32,
}

// `|boundary - origin| * (1 / |d|)`; the difference is rounded before the product (no
// distributing the product over it).
fn axis_time(a: Axis, boundary: f32) -> f32 {
    return abs(opaque(boundary - a.origin)) * a.inv;
}

fn new_axis(origin: f32, d: f32, cell: i32) -> Axis {
    var a: Axis;
    a.origin = origin;
    if (is_zero(d)) {
        a.step = 0;
        a.inv = F32_MAX;
        a.t = F32_MAX;
        a.after = 0.0;
        a.t_after = F32_MAX;
        return a;
    }
    var next = cell;
    if (bitcast<u32>(d) >= 0x80000000u) {
        a.step = -1;
    } else {
        a.step = 1;
        next = cell + 1;
    }
    a.inv = div_rn(1.0, abs(d));
    let n = f32(next);
    a.after = n + f32(a.step);
    a.t = axis_time(a, n);
    a.t_after = axis_time(a, a.after);
    return a;
}

fn advance(a: ptr<function, Axis>) {
    if ((*a).step == 0) {
        return;
    }
    (*a).t = (*a).t_after;
    (*a).after = (*a).after + f32((*a).step);
    (*a).t_after = axis_time(*a, (*a).after);
}

// The distance to the first wall or goal cell along the unit vector (dx, dy) from (ox, oy), and
// its kind (MISS, at max_range, when none is within range). `dir_ok` is false for a heading
// that was not finite.
fn cast_ray(m: MapInfo, ox: f32, oy: f32, dx: f32, dy: f32, dir_ok: bool, max_range: f32) -> Ray {
    if (!in_range(ox, m.width) || !in_range(oy, m.height)) {
        return Ray(0.0, WALL);
    }
    var cx = i32(u32(abs(ox)));
    var cy = i32(u32(abs(oy)));
    let here = cell_at(m, cx, cy);
    if (here != FREE) {
        return Ray(0.0, here);
    }
    if (!dir_ok || (is_zero(dx) && is_zero(dy))) {
        return Ray(max_range, MISS);
    }
    var x = new_axis(ox, dx, cx);
    var y = new_axis(oy, dy, cy);
    // Each step enters a new row or column, so the ray leaves the grid (outside is wall)
    // within width + height steps; the bound only guards against the impossible.
    let bound = m.width + m.height + 4u;
    for (var i = 0u; i < bound; i = i + 1u) {
        if (x.t == y.t) {
            // Exactly through a corner: stopped if any of the three cells ahead blocks.
            let t = x.t;
            if (t > max_range) {
                return Ray(max_range, MISS);
            }
            let k1 = cell_at(m, cx + x.step, cy);
            let k2 = cell_at(m, cx, cy + y.step);
            let k3 = cell_at(m, cx + x.step, cy + y.step);
            if (k1 == GOAL || k2 == GOAL || k3 == GOAL) {
                return Ray(t, GOAL);
            }
            if (k1 != FREE || k2 != FREE || k3 != FREE) {
                return Ray(t, WALL);
            }
            cx = cx + x.step;
            cy = cy + y.step;
            advance(&x);
            advance(&y);
            continue;
        }
        let along_x = x.t < y.t;
        var t = y.t;
        if (along_x) {
            t = x.t;
        }
        if (t > max_range) {
            return Ray(max_range, MISS);
        }
        if (along_x) {
            cx = cx + x.step;
        } else {
            cy = cy + y.step;
        }
        let kind = cell_at(m, cx, cy);
        if (kind != FREE) {
            return Ray(t, kind);
        }
        if (along_x) {
            advance(&x);
        } else {
            advance(&y);
        }
    }
    return Ray(max_range, MISS);
}

// How many of the `n` falling steps at word `base` of `tables` are at or beyond `d` (the CPU's
// `partition_point`): the shade or half height at distance `d`.
fn steps_reached(base: u32, n: u32, d: f32) -> u32 {
    var lo = 0u;
    var hi = n;
    while (lo < hi) {
        let mid = (lo + hi) / 2u;
        if (d <= table_f32(base + mid)) {
            lo = mid + 1u;
        } else {
            hi = mid;
        }
    }
    return lo;
}

fn table_f32(i: u32) -> f32 {
    return bitcast<f32>(tables[i]);
}

@compute @workgroup_size(64)
fn cast_sensors(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let local = wid.y * params.groups_x + wid.x;
    if (local >= params.agent_count) {
        return;
    }
    let agent = agents[params.agent_base + local];
    let m = maps[agent.map];
    let dir_ok = agent.heading_ok != 0u;
    let rays = params.lidar_rays;
    let width = params.cam_width;
    let height = params.cam_height;

    // Phase 1: LiDAR rays (written out at once) and camera columns (into `columns`).
    for (var i = lid; i < rays + width; i = i + WORKGROUP) {
        if (i < rays) {
            let o = params.lidar_table + 2u * i;
            let d = rotate(agent.hx, agent.hy, table_f32(o), table_f32(o + 1u));
            let r = cast_ray(m, agent.px, agent.py, d.x, d.y, dir_ok, params.lidar_max_range);
            var word = bitcast<u32>(r.distance);
            if (r.kind == GOAL) {
                word = word | 0x80000000u;
            }
            lidar_out[local * rays + i] = word;
        } else {
            let c = i - rays;
            let o = params.cam_table + 2u * c;
            let d = rotate(agent.hx, agent.hy, table_f32(o), table_f32(o + 1u));
            let r = cast_ray(m, agent.px, agent.py, d.x, d.y, dir_ok, params.cam_max_range);
            // A miss draws its black slice; a hit counts the steps at or beyond its distance.
            var info = 2u * tables[params.miss_table + c];
            if (r.kind != MISS) {
                let full = height - height / 2u;
                let half = steps_reached(params.half_table + c * full, full, r.distance);
                info = (2u * half) | (steps_reached(params.shade_table, 255u, r.distance) << 16u);
                if (r.kind == GOAL) {
                    info = info | (1u << 24u);
                }
            }
            columns[c] = info;
        }
    }
    workgroupBarrier();
    if (width == 0u) {
        return;
    }

    // Phase 2: the image. Row r shows column c's slice where |2 r + 1 - 2 (height / 2)| <
    // 2 * half; elsewhere the row's background grey.
    if (width % 4u == 0u) {
        write_pixel_quads(local, width, height, lid);
    } else {
        write_bytes(local, width, height, lid);
    }
}

// The (red, green-and-blue) values of column `c` in a row with slice key `key` and background
// `bg`.
fn pixel(c: u32, key: u32, bg: u32) -> vec2<u32> {
    let info = columns[c];
    if (key < (info & 0xffffu)) {
        let shade = (info >> 16u) & 0xffu;
        return vec2<u32>(shade, select(shade, 0u, (info & (1u << 24u)) != 0u));
    }
    return vec2<u32>(bg, bg);
}

// Rows of a width divisible by 4: four pixels make three whole words. With an even height the
// rows mirror about the centre (same key, same background), so each quad is written twice.
fn write_pixel_quads(local: u32, width: u32, height: u32, lid: u32) {
    let quads_per_row = width / 4u;
    let words_per_row = quads_per_row * 3u;
    let mirrored = height % 2u == 0u;
    var rows = height;
    if (mirrored) {
        rows = height / 2u;
    }
    let centre2 = i32(2u * (height / 2u));
    let base = local * params.cam_words;
    for (var q = lid; q < rows * quads_per_row; q = q + WORKGROUP) {
        let row = q / quads_per_row;
        let c = 4u * (q - row * quads_per_row);
        let key = u32(abs(2 * i32(row) + 1 - centre2));
        let bg = tables[params.bg_table + row];
        let p0 = pixel(c, key, bg);
        let p1 = pixel(c + 1u, key, bg);
        let p2 = pixel(c + 2u, key, bg);
        let p3 = pixel(c + 3u, key, bg);
        let w0 = p0.x | (p0.y << 8u) | (p0.y << 16u) | (p1.x << 24u);
        let w1 = p1.y | (p1.y << 8u) | (p2.x << 16u) | (p2.y << 24u);
        let w2 = p2.y | (p3.x << 8u) | (p3.y << 16u) | (p3.y << 24u);
        let at = base + row * words_per_row + 3u * (c / 4u);
        camera_out[at] = w0;
        camera_out[at + 1u] = w1;
        camera_out[at + 2u] = w2;
        if (mirrored) {
            let mirror = base + (height - 1u - row) * words_per_row + 3u * (c / 4u);
            camera_out[mirror] = w0;
            camera_out[mirror + 1u] = w1;
            camera_out[mirror + 2u] = w2;
        }
    }
}

// Any width: four bytes per word, words straddling rows. A word's first byte is located with
// two divisions, the next three by counting on.
fn write_bytes(local: u32, width: u32, height: u32, lid: u32) {
    let row_bytes = width * 3u;
    let image_bytes = row_bytes * height;
    let centre2 = i32(2u * (height / 2u));
    let base = local * params.cam_words;
    for (var w = lid; w < params.cam_words; w = w + WORKGROUP) {
        let b0 = 4u * w;
        var row = b0 / row_bytes;
        var col = (b0 - row * row_bytes) / 3u;
        var channel = b0 - row * row_bytes - col * 3u;
        var word = 0u;
        for (var k = 0u; k < 4u; k = k + 1u) {
            if (b0 + k >= image_bytes) {
                break;
            }
            let key = u32(abs(2 * i32(row) + 1 - centre2));
            let p = pixel(col, key, tables[params.bg_table + row]);
            word = word | (select(p.y, p.x, channel == 0u) << (8u * k));
            channel = channel + 1u;
            if (channel == 3u) {
                channel = 0u;
                col = col + 1u;
                if (col == width) {
                    col = 0u;
                    row = row + 1u;
                }
            }
        }
        camera_out[base + w] = word;
    }
}
