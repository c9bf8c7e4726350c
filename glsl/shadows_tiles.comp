#version 460
// Stage 9, `shadows`: the lights each 16x16 tile keeps (the culling). One workgroup per tile:
// the bounds of the tile's world points (valid depth only), then one bit per light in the
// tile's mask, set when some object's bounding sphere comes within max(tile radius, the light's
// disc radius) of the segment from the tile's centre to the light. A tile without a valid point
// keeps none. shadows.comp writes a factor of 1 over a tile that keeps none.
//
// Why culling changes no bit. Let the tile's points lie within R of c (the centre and half
// diagonal of their bounding box) and let a ray go from one of them, p (|p - c| <= R), to a
// point q of light n's circle (|q - L| = rho) or to L itself. Its point at parameter s in [0, 1],
// (1 - s) p + s q, is (1 - s)(p - c) + s (q - L) away from the point (1 - s) c + s L of the
// segment c -> L: at most (1 - s) R + s rho <= max(R, rho). A ray that hits an object meets it
// inside its bounding sphere (centre C, radius B), so the segment c -> L passes within
// B + max(R, rho) of C. A light the test rejects therefore has no ray that hits, o_n = 0 at
// every pixel of the tile, and the sums are exact integers (shadows.glsl), in which a term of 0
// left out changes nothing; its weight still counts in the denominator, which loops over every
// light. The f32 slack of `segment_near_object` covers the rounding of the rays' own tests and
// of the points, which the two kernels compute with the same formula.
//
// lavapipe (DESIGN.md): barriers are expensive and subgroup operations cheap, so the bounds are
// reduced with subgroupMin/Max and one barrier, every invocation then combining the subgroups'
// bounds itself (the same values in the same order: the same result everywhere), and each
// mask word is one invocation's.
#extension GL_GOOGLE_include_directive : require
#extension GL_KHR_shader_subgroup_basic : require
#extension GL_KHR_shader_subgroup_arithmetic : require
#include "scene.glsl"
#include "camera.glsl"
#include "packing.glsl"

layout(local_size_x = 8, local_size_y = 8) in;

layout(set = 0, binding = 0, r32f) uniform readonly imageBuffer depth;
layout(std430, set = 0, binding = 1) readonly buffer Objects { SceneObject objects[]; };
layout(std430, set = 0, binding = 2) readonly buffer Lights { SceneLight lights[]; };
// Per tile (row-major), `words` words: bit b of word w is light 32 w + b.
layout(std430, set = 0, binding = 3) writeonly buffer Masks { uint masks[]; };

#include "shadows.glsl"

// One entry per subgroup (at most one per invocation).
shared vec3 sub_lo[64];
shared vec3 sub_hi[64];

void main() {
    uvec2 tile = gl_WorkGroupID.xy;
    vec3 lo = vec3(3.0e38);
    vec3 hi = vec3(-3.0e38);
    // Each invocation takes 4 pixels of the tile, 8 apart, so that a subgroup reads along rows.
    for (uint dy = 0u; dy < 2u; ++dy) {
        for (uint dx = 0u; dx < 2u; ++dx) {
            uvec2 px = tile * TILE + gl_LocalInvocationID.xy + 8u * uvec2(dx, dy);
            if (px.x < pc.width && px.y < pc.height) {
                float z = imageLoad(depth, int(px.y * pc.width + px.x)).x;
                if (z > 0.0) {
                    vec3 p = world_point(px, z);
                    lo = min(lo, p);
                    hi = max(hi, p);
                }
            }
        }
    }
    lo = subgroupMin(lo);
    hi = subgroupMax(hi);
    if (subgroupElect()) {
        sub_lo[gl_SubgroupID] = lo;
        sub_hi[gl_SubgroupID] = hi;
    }
    barrier();
    lo = sub_lo[0];
    hi = sub_hi[0];
    for (uint s = 1u; s < gl_NumSubgroups; ++s) {
        lo = min(lo, sub_lo[s]);
        hi = max(hi, sub_hi[s]);
    }
    bool empty = lo.x > hi.x;
    vec3 c = 0.5 * (lo + hi);
    // Half the diagonal, and 1e-6 relative for its rounding (the slack adds more).
    float radius = 0.5 * length(hi - lo) * 1.000001;
    uint base = (tile.y * pc.tiles_x + tile.x) * pc.words;
    for (uint w = gl_LocalInvocationIndex; w < pc.words; w += 64u) {
        uint bits = 0u;
        if (!empty) {
            for (uint b = 0u; b < 32u; ++b) {
                uint n = 32u * w + b;
                if (n >= pc.lights) {
                    break;
                }
                SceneLight l = lights[n];
                if (segment_near_object(c, l.position.xyz, max(radius, l.colour.w))) {
                    bits |= 1u << b;
                }
            }
        }
        masks[base + w] = bits;
    }
}
