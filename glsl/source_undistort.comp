#version 460
// Stage 1, `source`: registers the colour image to the depth's pinhole camera. A Kinect registers
// its depth to the colour camera by a pinhole model (we take the depth to lie on the pinhole grid
// of the intrinsics), but its colour image is as the lens took it: on TUM freiburg1 the lens moves
// a pixel by 4.8 px (median) and up to 37 px at the corners. Each pixel's pinhole ray (x, y) is
// distorted (Brown-Conrady, OpenCV's k1 k2 p1 p2 k3) to where the lens imaged it, and the colour
// is sampled bilinearly there (per sRGB-encoded channel, rounded half up to 8 bits, as OpenCV's
// undistort). A pixel whose ray the colour camera did not see (outside its image: the corners, 6 %
// of a freiburg1 frame) has no colour: its depth is cleared, so that no later stage pairs it with
// a colour, and its colour is the image's nearest one. Twin of `cpu::source::undistort`.
#extension GL_GOOGLE_include_directive : require
#include "colour.glsl"
#include "source.glsl"

layout(local_size_x = 8, local_size_y = 8) in;

layout(set = 0, binding = 0, r32ui) uniform readonly uimageBuffer raw_colour;
layout(std430, set = 0, binding = 1) writeonly buffer Colour { uint colour[]; };
layout(std430, set = 0, binding = 2) writeonly buffer Depth { float depth[]; };

// Where the lens images the normalised pinhole point v: twin of `io::Distortion::distort`.
vec2 distort(vec2 v) {
    vec4 d = pc.k1_k2_p1_p2;
    float r2 = dot(v, v);
    float radial = 1.0 + r2 * (d.x + r2 * (d.y + r2 * pc.k3));
    return v * radial + vec2(2.0 * d.z * v.x * v.y + d.w * (r2 + 2.0 * v.x * v.x),
                             d.z * (r2 + 2.0 * v.y * v.y) + 2.0 * d.w * v.x * v.y);
}

void main() {
    uvec2 p = gl_GlobalInvocationID.xy;
    if (p.x >= pc.width || p.y >= pc.height) {
        return;
    }
    uint i = p.y * pc.width + p.x;
    vec4 k = pc.intrinsics;
    vec2 m = k.xy * distort((vec2(p) - k.zw) / k.xy) + k.zw;
    vec2 lim = vec2(float(pc.width - 1u), float(pc.height - 1u));
    // Written as "not inside", so that a position that is not a number counts as outside.
    if (!(all(greaterThanEqual(m, vec2(0.0))) && all(lessThanEqual(m, lim)))) {
        ivec2 n = ivec2(clamp(floor(m + 0.5), vec2(0.0), lim));
        colour[i] = imageLoad(raw_colour, n.y * int(pc.width) + n.x).x;
        depth[i] = 0.0;
        return;
    }
    ivec2 a = min(ivec2(floor(m)), ivec2(lim) - 1);
    vec2 f = m - vec2(a);
    int j = a.y * int(pc.width) + a.x;
    int jw = j + int(pc.width);
    vec3 top = mix(unpack_rgb8(imageLoad(raw_colour, j).x), unpack_rgb8(imageLoad(raw_colour, j + 1).x), f.x);
    vec3 bottom = mix(unpack_rgb8(imageLoad(raw_colour, jw).x), unpack_rgb8(imageLoad(raw_colour, jw + 1).x), f.x);
    uvec3 c = uvec3(floor(mix(top, bottom, f.y) * 255.0 + 0.5));
    colour[i] = c.r | (c.g << 8) | (c.b << 16) | 0xff000000u;
}
