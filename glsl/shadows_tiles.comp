#version 460
// Stage 9, `shadows`: the lights each 16x16 tile keeps (the culling). One invocation per tile:
// the bounds of the tile's world points (valid depth only), then one bit per light in the
// tile's mask, set when some object's bounding sphere comes within (1 - s) R + s rho of the
// point at s of the segment from the tile's centre c to the light L (R: the tile's radius, rho:
// the light's disc radius), for some s in [0, 1]; within max(R, rho) of the segment, at most.
// A tile without a valid point keeps none. shadows.comp writes a factor of 1 over a tile that
// keeps none.
//
// Why culling changes no bit. Let the tile's points lie within R of c (the centre and half
// diagonal of their bounding box) and let a ray go from one of them, p (|p - c| <= R), to a
// point q of light n's circle (|q - L| = rho) or to L itself. Its point at parameter s in [0, 1],
// (1 - s) p + s q, is (1 - s)(p - c) + s (q - L) away from the point (1 - s) c + s L of the
// segment c -> L: at most (1 - s) R + s rho. A ray that hits an object meets it inside its
// bounding sphere (centre C, radius B), so at some s the segment's point lies within
// B + (1 - s) R + s rho of C. A light the test rejects therefore has no ray that hits, o_n = 0
// at every pixel of the tile, and the sums are exact integers (shadows.glsl), in which a term
// of 0 left out changes nothing; its weight still counts in the denominator, which loops over
// every light. shadows.comp's own tests are the same, per subgroup (its points' centre and
// radius) and per pixel (R = 0). The f32 slack of
// `cone_near_object` covers the rounding of the rays' own tests and of the points, which the
// two kernels compute with the same formula.
//
// lavapipe (DESIGN.md): barriers are expensive, so there are none: an invocation walks its
// tile's 256 pixels itself (gathers from the texel buffer) and writes all of its mask.
#extension GL_GOOGLE_include_directive : require
#include "scene.glsl"
#include "camera.glsl"
#include "packing.glsl"

layout(local_size_x = 64) in;

layout(set = 0, binding = 0, r32f) uniform readonly imageBuffer depth;
layout(set = 0, binding = 1, rgba32f) uniform readonly imageBuffer object_texels;
layout(set = 0, binding = 2, rgba32f) uniform readonly imageBuffer light_texels;
// Per tile (row-major), `words` words: bit b of word w is light 32 w + b.
layout(std430, set = 0, binding = 3) writeonly buffer Masks { uint masks[]; };

#include "shadows.glsl"

void main() {
    uint tiles_y = (pc.height + TILE - 1u) / TILE;
    uint index = gl_GlobalInvocationID.x;
    if (index >= pc.tiles_x * tiles_y) {
        return;
    }
    uvec2 tile = uvec2(index % pc.tiles_x, index / pc.tiles_x);
    vec3 lo = vec3(3.0e38);
    vec3 hi = vec3(-3.0e38);
    uvec2 end = min(tile * TILE + TILE, uvec2(pc.width, pc.height));
    for (uint y = tile.y * TILE; y < end.y; ++y) {
        for (uint x = tile.x * TILE; x < end.x; ++x) {
            float z = imageLoad(depth, int(y * pc.width + x)).x;
            if (z > 0.0) {
                vec3 p = world_point(uvec2(x, y), z);
                lo = min(lo, p);
                hi = max(hi, p);
            }
        }
    }
    bool empty = lo.x > hi.x;
    vec3 c = 0.5 * (lo + hi);
    // Half the diagonal, and 1e-6 relative for its rounding (the slack adds more).
    float radius = 0.5 * length(hi - lo) * 1.000001;
    uint base = index * pc.words;
    for (uint w = 0u; w < pc.words; ++w) {
        uint bits = 0u;
        if (!empty) {
            for (uint b = 0u; b < 32u; ++b) {
                uint n = 32u * w + b;
                if (n >= pc.lights) {
                    break;
                }
                ShadowLight l = load_light(n);
                if (cone_near_objects(c, l.position, radius, l.rho)) {
                    bits |= 1u << b;
                }
            }
        }
        masks[base + w] = bits;
    }
}
