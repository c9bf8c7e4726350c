#version 460
// Stage 8, `objects` (paper §4.1-4.2, DESIGN.md eq. 3-4): one object's share of the object
// layer. A camera ray per pixel of the object's screen bounds (the dispatch covers only them)
// against every object; where this object is the nearest hit and the real surface is not in
// front, the hit is shaded by the object's material with its own box and lights:
// - phong: I = K_a L_a + sum_n (w_n / sum w) V_n (K_d L_n max(l.n, 0) + K_s L_n max(r.v, 0)^s),
//   the specular term only where l.n > 0 (ours: a light behind the surface gives no highlight);
// - mirror: the box along the reflected ray;
// - glass: Schlick's F (Schlick 1994) mixes the box along the reflected ray and along the ray
//   refracted in and out (total internal reflection inside: one inner bounce, then out).
// Box lookups with the parallax correction (ours) find where the ray from the hit point meets
// the stored distances in 3 fixed-point steps (distance impostors, Szirmay-Kalos et al. 2005).
// A pixel whose centre and 4 rotated-grid sub-samples do not all see the same (object, or none,
// or the real surface in front) is an edge pixel, shaded per sub-sample. Every dispatch adds
// its own samples: premultiplied colour and coverage, and the nearest camera z.
// Twin of `cpu::objects`.
#extension GL_GOOGLE_include_directive : require
#include "scene.glsl"
#include "envbox.glsl"
#include "objects.glsl"

layout(local_size_x = 8, local_size_y = 8) in;

layout(constant_id = 0) const uint FACE_SIZE = 640;   // texels per face side
layout(constant_id = 1) const uint PARALLAX = 1;      // objects.parallax
layout(constant_id = 2) const float KS = 0.5;         // K_s
layout(constant_id = 3) const float SHININESS = 32.0;
layout(constant_id = 4) const float IOR = 1.5;

layout(std430, set = 0, binding = 0) readonly buffer Objects { SceneObject objects[]; };
layout(set = 0, binding = 1, rgba32f) uniform readonly imageBuffer shade;
layout(set = 0, binding = 2, rgba32f) uniform readonly imageBuffer texels;
layout(set = 0, binding = 3, r32ui) uniform readonly uimageBuffer counts;
layout(set = 0, binding = 4, r32f) uniform readonly imageBuffer real_depth;
layout(std430, set = 0, binding = 5) buffer Colour { vec4 colour[]; };
layout(std430, set = 0, binding = 6) buffer Depth { float depth[]; };

const float FAR = 1e30;

// The real depth (m, 0 = none) at pixel position xy: bilinear between the 4 pixel centres
// around it where all 4 have depth within 5 % of each other, else the nearest pixel's.
float real_depth_at(vec2 xy) {
    ivec2 size = ivec2(pc.width, pc.height);
    vec2 f0 = floor(xy);
    vec2 f = xy - f0;
    ivec2 p = ivec2(f0);
    ivec2 p1 = clamp(p + 1, ivec2(0), size - 1);
    p = clamp(p, ivec2(0), size - 1);
    float d00 = imageLoad(real_depth, p.y * size.x + p.x).x;
    float d10 = imageLoad(real_depth, p.y * size.x + p1.x).x;
    float d01 = imageLoad(real_depth, p1.y * size.x + p.x).x;
    float d11 = imageLoad(real_depth, p1.y * size.x + p1.x).x;
    float lo = min(min(d00, d10), min(d01, d11));
    float hi = max(max(d00, d10), max(d01, d11));
    if (lo > 0.0 && hi <= 1.05 * lo) {
        return mix(mix(d00, d10, f.x), mix(d01, d11, f.x), f.y);
    }
    ivec2 n = clamp(ivec2(floor(xy + 0.5)), ivec2(0), size - 1);
    return imageLoad(real_depth, n.y * size.x + n.x).x;
}

// What the camera ray through pixel position xy sees: the nearest object (or -1: none, or the
// real surface in front of it), the hit's distance t, outward normal and camera z.
struct Sample {
    int id;
    float t;
    vec3 n;
    float z;
    vec3 d;     // the ray's unit direction (world)
};

Sample classify(vec2 xy) {
    vec3 dc = normalize(vec3((xy - pc.intrinsics.zw) / pc.intrinsics.xy, 1.0));
    vec3 o = pc.t_wc[3].xyz;
    Sample s;
    s.d = mat3(pc.t_wc) * dc;
    s.id = -1;
    s.t = FAR;
    s.n = vec3(0.0);
    s.z = 0.0;
    for (uint k = 0u; k < pc.objects; ++k) {
        SceneObject obj = objects[k];
        if ((obj.flags & 1u) != 0u || inside_object(obj, o)) {
            continue;
        }
        float t;
        vec3 n;
        if (intersect_object(obj, o, s.d, 0.0, s.t, t, n)) {
            s.id = int(k);
            s.t = t;
            s.n = n;
        }
    }
    if (s.id >= 0) {
        s.z = s.t * dc.z;
        float real = real_depth_at(xy);
        if (real > 0.0 && s.z > real) {
            s.id = -1;  // behind the real surface: hidden
        }
    }
    return s;
}

// Texel t of the box as (colour or L_a where never observed, distance, observed 0/1).
vec4 texel_colour(int t, out float dist, out float observed) {
    vec4 c = imageLoad(texels, t);
    observed = imageLoad(counts, t).x > 0u ? 1.0 : 0.0;
    dist = c.a;
    return observed > 0.0 ? vec4(c.rgb, 0.0) : vec4(pc.ambient.rgb, 0.0);
}

// Bilinear lookup in direction r (from the box centre) within r's face, edges clamped:
// returns the colour (an unobserved texel counts as L_a) and, in dist, the distance
// interpolated over the observed texels only (-1 when none of the four is observed).
vec3 box_lookup(vec3 r, out float dist) {
    vec2 uv;
    uint face = cube_face(r, uv);
    vec2 st = uv * float(FACE_SIZE) - 0.5;
    vec2 s0 = floor(st);
    vec2 f = st - s0;
    ivec2 i0 = clamp(ivec2(s0), ivec2(0), ivec2(FACE_SIZE - 1u));
    ivec2 i1 = clamp(ivec2(s0) + 1, ivec2(0), ivec2(FACE_SIZE - 1u));
    int base = int(face * FACE_SIZE * FACE_SIZE);
    int n = int(FACE_SIZE);
    float d00, d10, d01, d11, o00, o10, o01, o11;
    vec4 c00 = texel_colour(base + i0.y * n + i0.x, d00, o00);
    vec4 c10 = texel_colour(base + i0.y * n + i1.x, d10, o10);
    vec4 c01 = texel_colour(base + i1.y * n + i0.x, d01, o01);
    vec4 c11 = texel_colour(base + i1.y * n + i1.x, d11, o11);
    vec4 w = vec4((1.0 - f.x) * (1.0 - f.y), f.x * (1.0 - f.y), (1.0 - f.x) * f.y, f.x * f.y);
    vec4 wo = w * vec4(o00, o10, o01, o11);
    float wsum = wo.x + wo.y + wo.z + wo.w;
    dist = wsum > 0.0 ? dot(wo, vec4(d00, d10, d01, d11)) / wsum : -1.0;
    return (w.x * c00 + w.y * c10 + w.z * c01 + w.w * c11).rgb;
}

// The box seen from p (world) along the unit direction r.
vec3 environment(vec3 p, vec3 r) {
    vec3 o = p - objects[pc.object].centre.xyz;
    vec3 dir = r;
    float dist;
    box_lookup(r, dist);
    if (PARALLAX != 0u && dist > 0.0) {
        // The ray point where the stored distance along r would put the surface, then fixed-
        // point steps t += D(x / |x|) - |x| toward |x| = D (the ray point x = o + t r from the
        // centre, D the stored distance in its direction).
        float t = max(dist - dot(o, r), 0.0);
        for (int k = 0; k < 3; ++k) {
            vec3 x = o + t * r;
            float len = length(x);
            if (len == 0.0) {
                break;
            }
            box_lookup(x / len, dist);
            if (dist <= 0.0) {
                break;
            }
            t = max(t + dist - len, 0.0);
        }
        vec3 x = o + t * r;
        float len = length(x);
        if (len > 0.0) {
            dir = x / len;
        }
    }
    return box_lookup(dir, dist);
}

// Refraction of unit d at unit normal n facing it (dot(n, d) < 0) with eta = n1 / n2; false on
// total internal reflection.
bool refract_ray(vec3 d, vec3 n, float eta, out vec3 t) {
    float c = -dot(n, d);
    float k = 1.0 - eta * eta * (1.0 - c * c);
    t = vec3(0.0);
    if (k < 0.0) {
        return false;
    }
    t = normalize(eta * d + (eta * c - sqrt(k)) * n);
    return true;
}

vec3 reflect_ray(vec3 d, vec3 n) {
    return d - 2.0 * dot(n, d) * n;
}

vec3 shade_sample(Sample s) {
    SceneObject obj = objects[pc.object];
    vec3 o = pc.t_wc[3].xyz;
    vec3 p = o + s.t * s.d;
    vec3 n = s.n;
    if (obj.material == MATERIAL_MIRROR) {
        return environment(p, reflect_ray(s.d, n));
    }
    if (obj.material == MATERIAL_GLASS) {
        vec3 refl = environment(p, reflect_ray(s.d, n));
        float cos_i = clamp(-dot(s.d, n), 0.0, 1.0);
        // Schlick 1994; with ior 1 there is no interface: nothing is reflected.
        float r0 = (1.0 - IOR) / (1.0 + IOR);
        r0 *= r0;
        float m = 1.0 - cos_i;
        float fresnel = IOR == 1.0 ? 0.0 : r0 + (1.0 - r0) * (m * m) * (m * m) * m;
        vec3 t1;
        if (!refract_ray(s.d, n, 1.0 / IOR, t1)) {
            return refl;  // total reflection at the entry (ior < 1)
        }
        float eps = 1e-4 * obj.centre.w;
        vec3 q = p;
        vec3 dir = t1;
        float t;
        vec3 n2;
        if (intersect_object(obj, q, dir, eps, FAR, t, n2)) {
            q += t * dir;
            vec3 out_dir;
            if (refract_ray(dir, -n2, IOR, out_dir)) {
                dir = out_dir;
            } else {
                // Total internal reflection: one inner bounce, then out (unbent if it
                // reflects again).
                dir = reflect_ray(dir, n2);
                if (intersect_object(obj, q, dir, eps, FAR, t, n2)) {
                    q += t * dir;
                    if (refract_ray(dir, -n2, IOR, out_dir)) {
                        dir = out_dir;
                    }
                }
            }
        }
        return mix(environment(q, dir), refl, fresnel);
    }
    vec3 kd = obj.colour.rgb;
    vec3 v = -s.d;
    vec3 diffuse = vec3(0.0);
    vec3 specular = vec3(0.0);
    for (uint i = 0u; i < pc.light_count; ++i) {
        vec4 pos = imageLoad(shade, int(2u * i));
        if (pos.w == 0.0) {
            continue;
        }
        vec3 l = pos.xyz - p;
        float len = length(l);
        if (len == 0.0) {
            continue;
        }
        l /= len;
        float nl = dot(n, l);
        if (nl <= 0.0) {
            continue;
        }
        vec3 lc = imageLoad(shade, int(2u * i + 1u)).rgb;
        vec3 r = 2.0 * nl * n - l;
        diffuse += lc * nl;
        specular += lc * pow(max(dot(r, v), 0.0), SHININESS);
    }
    return kd * pc.ambient.rgb + kd * diffuse + KS * specular;
}

void main() {
    uvec2 origin = uvec2(pc.origin & 0xffffu, pc.origin >> 16);
    uvec2 end = uvec2(pc.end & 0xffffu, pc.end >> 16);
    uvec2 px = origin + gl_GlobalInvocationID.xy;
    if (px.x >= end.x || px.y >= end.y) {
        return;
    }
    vec2 xy = vec2(px);
    int me = int(pc.object);
    Sample centre = classify(xy);
    Sample subs[4];
    bool edge = false;
    bool mine = centre.id == me;
    for (int i = 0; i < 4; ++i) {
        subs[i] = classify(xy + SUBSAMPLES[i]);
        edge = edge || subs[i].id != centre.id;
        mine = mine || subs[i].id == me;
    }
    if (!mine) {
        return;
    }
    vec4 sum = vec4(0.0);
    float z = FAR;
    if (!edge) {
        sum = vec4(shade_sample(centre), 1.0);
        z = centre.z;
    } else {
        for (int i = 0; i < 4; ++i) {
            if (subs[i].id == me) {
                sum += 0.25 * vec4(shade_sample(subs[i]), 1.0);
                z = min(z, subs[i].z);
            }
        }
        if (sum.w == 0.0) {
            return;
        }
    }
    uint at = px.y * pc.width + px.x;
    colour[at] += sum;
    float before = depth[at];
    depth[at] = before > 0.0 ? min(before, z) : z;
}
