#version 460
// Stage 9, `shadows` (paper §4.1, fig. 6; DESIGN.md, soft shadows): the factor each camera
// pixel is multiplied by. Its world point p comes from the accumulated depth; per light in
// front of the surface, 1 + k rays to the light and to its circle (shadows.glsl); o_n is the
// share that hits an object with no real surface (the accumulated depth, as a height field)
// between p and the hit (shadows.glsl, real occluders), and factor = 1 - (1 - floor) sum w_n o_n / sum w_n over the lights
// in front (exact integer sums: shadows.glsl).
//
// - Missing depth: factor 1 (nothing to shade).
// - Missing normal (next to missing depth, the image border): every light counts as in front
//   (the paper's rule, which has no n.l test).
// - With FLAG_CULL the pixel casts only the lights its tile keeps (shadows_tiles.comp), and of
//   those the ones its subgroup keeps for its own points, and per object only where one of the
//   light's rays can meet it; a tile that keeps none writes 1 and exits. Without it, every ray
//   of every light (brute force). The bytes are the same (shadows_tiles.comp says why).
// - The denominator loops over every light, but only where some ray was blocked: elsewhere the
//   factor is 1 whatever it is.
//
// An 8x8 workgroup lies inside one 16x16 tile, so the tile's mask is the same for all its
// invocations, and the light loop the same for a subgroup's.
//
// Where the time goes (synthetic room, 40-frame path, last frames; counted with an instrumented
// copy of this kernel): at 164 lights ~205 of the 1200 tiles keep a light (~50 lights each), a
// subgroup keeps ~13 of those, and on ~7 some lane's rays can meet an object; at 10 lights 64
// tiles keep ~8 each, a subgroup ~1.2. Without the march (shadows.glsl) the kernel takes ~0.7
// of its time; without the denominator's loop, the same within the noise (the kernel run 20
// times a frame, the process's CPU time compared, machine loaded 4 to 7 on 2 cores). The tiles'
// lights as lists (count, indices) instead of bit masks, the subgroup re-culling 8 list entries
// at a time, measured the same within the noise culled and 1.2 to 1.6 times slower brute force:
// not kept.
// A light as 2 texels with its fixed-point weight in the first (2 gathers a kept light, 1 a
// light of the denominator, in place of 4 and 2 from a light record of 3 texels and a weight
// buffer): 0.97 of the time on a quiet machine (5 alternated rounds, 164 lights: median 66.5
// -> 64.5 ms; 0.91 measured under load). Where the time goes now (2026-12-24, quiet, 164
// lights, 63-64 ms; copies of this kernel with parts taken out): the tiles kernel and the
// dispatch 4-5 ms, the per-pixel set-up (depth, normal, world point, subgroup bounds, masks)
// ~7.5, the subgroup's re-cull ~12, the light loop with one ray and no march ~13, the 12
// extra rays ~9, the march ~12, the denominator under 3. Not kept, measured the same day: the
// denominator's lights read one per lane and shared by subgroupShuffle (76.6 against 72.0 ms,
// loaded); chunks of 4 march samples skipped when the ends' depths lie under a per-tile bound
// of d + march_bias(d) (the tile's least depth), read from 2x2 tiles (no faster: a chunk's
// test costs about what its samples do, and near the surface, where most samples are, the
// bound rarely holds); 8x8 block masks from a third kernel in place of the subgroup's re-cull
// (64-75 against 61-67 ms, quiet: a block keeps more lights than a row of 8); the re-cull
// spread over the set bits only (60-66 against 61-67 ms: within the noise).
#extension GL_GOOGLE_include_directive : require
#extension GL_KHR_shader_subgroup_basic : require
#extension GL_KHR_shader_subgroup_arithmetic : require
#include "scene.glsl"
#include "camera.glsl"
#include "packing.glsl"

layout(local_size_x = 8, local_size_y = 8) in;

layout(set = 0, binding = 0, r32f) uniform readonly imageBuffer depth;
// Packed camera-frame normals (packing.glsl), 0 = none: the maps stage's format.
layout(set = 0, binding = 1, r32ui) uniform readonly uimageBuffer normal;
layout(set = 0, binding = 2, rgba32f) uniform readonly imageBuffer object_texels;
// Each light's position and q_n (its weight in fixed point), then its disc and rays.
layout(set = 0, binding = 3, rgba32f) uniform readonly imageBuffer light_texels;
// shadows_tiles.comp's masks.
layout(set = 0, binding = 4, r32ui) uniform readonly uimageBuffer masks;
layout(std430, set = 0, binding = 5) writeonly buffer Factor { float factor[]; };
// (num, den) per pixel, with FLAG_SUMS.
layout(std430, set = 0, binding = 6) writeonly buffer Sums { uvec2 sums[]; };

#include "shadows.glsl"

void write(uint i, float f, uint num, uint den) {
    factor[i] = f;
    if ((pc.flags & FLAG_SUMS) != 0u) {
        sums[i] = uvec2(num, den);
    }
}

void main() {
    uvec2 px = gl_GlobalInvocationID.xy;
    bool inside = px.x < pc.width && px.y < pc.height;
    uint i = px.y * pc.width + px.x;
    bool cull = (pc.flags & FLAG_CULL) != 0u;
    uint base = ((px.y / TILE) * pc.tiles_x + px.x / TILE) * pc.words;
    // The same for the whole workgroup (one tile).
    bool any = !cull && pc.lights > 0u;
    if (cull) {
        for (uint w = 0u; w < pc.words; ++w) {
            any = any || imageLoad(masks, int(base + w)).x != 0u;
        }
    }
    if (!any) {
        if (inside) {
            write(i, 1.0, 0u, 0u);
        }
        return;
    }
    float z = inside ? imageLoad(depth, int(i)).x : 0.0;
    bool valid = z > 0.0;
    // The camera-frame point (the march's origin) and the world point (world_point's).
    vec3 pcam = back_project(pc.intrinsics, vec2(px), z);
    vec3 p = valid ? (pc.t_wc * vec4(pcam, 1.0)).xyz : vec3(0.0);
    uint packed = valid ? imageLoad(normal, int(i)).x : 0u;
    bool has_normal = packed != 0u;
    vec3 n = has_normal ? mat3(pc.t_wc) * unpack_normal(packed) : vec3(0.0);
    // With FLAG_CULL, the subgroup culls the tile's lights again for its own points (centre sc,
    // radius sr: the same test and the same proof as shadows_tiles.comp's), its lanes testing
    // the lights of a mask word side by side (every lane takes part, valid or not, so that every
    // bit is tested), and shares the result (subgroupOr): the light loop below then runs for the
    // lights that can shadow one of its pixels.
    vec3 lo = subgroupMin(valid ? p : vec3(3.0e38));
    vec3 hi = subgroupMax(valid ? p : vec3(-3.0e38));
    bool some = lo.x <= hi.x;
    vec3 sc = 0.5 * (lo + hi);
    float sr = 0.5 * length(hi - lo) * 1.000001;

    uint num = 0u;
    for (uint w = 0u; w < pc.words; ++w) {
        uint bits;
        if (cull) {
            bits = imageLoad(masks, int(base + w)).x;
            uint keep = 0u;
            for (uint b = gl_SubgroupInvocationID; b < 32u; b += gl_SubgroupSize) {
                if (some && (bits & (1u << b)) != 0u) {
                    ShadowLight l = load_light(32u * w + b);
                    if (cone_near_objects(sc, l.position, sr, l.rho)) {
                        keep |= 1u << b;
                    }
                }
            }
            bits = subgroupOr(keep);
        } else {
            uint left = pc.lights - 32u * w;
            bits = left >= 32u ? 0xffffffffu : (1u << left) - 1u;
        }
        if (!valid) {
            bits = 0u;
        }
        while (bits != 0u) {
            uint b = uint(findLSB(bits));
            bits &= bits - 1u;
            uint ln = 32u * w + b;
            ShadowLight l = load_light(ln);
            if (!in_front(has_normal, n, p, l.position)) {
                continue;
            }
            uint hits = light_hits(p, pcam, px, l);
            num += hits * (pc.ray_lcm / (1u + l.rays)) * l.q;
        }
    }
    uint den = 0u;
    float f = 1.0;
    if (valid && (num > 0u || (pc.flags & FLAG_SUMS) != 0u)) {
        for (uint ln = 0u; ln < pc.lights; ++ln) {
            vec4 l = light_position(ln);
            if (in_front(has_normal, n, p, l.xyz)) {
                den += uint(l.w);
            }
        }
    }
    if (num > 0u) {
        f = 1.0 - (1.0 - pc.floor_factor) * (float(num) / (float(den) * float(pc.ray_lcm)));
    }
    if (inside) {
        write(i, f, num, den);
    }
}
