// Frame dump: copies camera images from the caster's output words into an RGBA texture atlas
// (agent j of the batch at rows j * height .. (j + 1) * height), alpha 255.

struct FrameParams {
    width: u32,
    height: u32,
    // u32 words per agent image in `images`.
    cam_words: u32,
    // Index, in `images`, of the atlas's first agent.
    first: u32,
    // Agents in the atlas.
    count: u32,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
}

@group(0) @binding(0) var<uniform> fp: FrameParams;
@group(0) @binding(1) var<storage, read> images: array<u32>;
@group(0) @binding(2) var atlas: texture_storage_2d<rgba8uint, write>;

fn image_byte(word_base: u32, b: u32) -> u32 {
    return (images[word_base + (b >> 2u)] >> (8u * (b & 3u))) & 0xffu;
}

@compute @workgroup_size(8, 8)
fn expand_frames(@builtin(global_invocation_id) g: vec3<u32>) {
    if (g.x >= fp.width || g.y >= fp.height * fp.count) {
        return;
    }
    let j = g.y / fp.height;
    let row = g.y - j * fp.height;
    let word_base = (fp.first + j) * fp.cam_words;
    let b = (row * fp.width + g.x) * 3u;
    let rgb = vec4<u32>(image_byte(word_base, b), image_byte(word_base, b + 1u), image_byte(word_base, b + 2u), 255u);
    textureStore(atlas, vec2<i32>(i32(g.x), i32(g.y)), rgb);
}
