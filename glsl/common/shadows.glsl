// Stage 9, `shadows` (paper §4.1, fig. 6): what shadows_tiles.comp and shadows.comp share: the
// push constants, the world point of a pixel, the conservative segment-object test of the
// culling, and the shadow rays of one light. Twin of `src/abi/shadows.rs` (the push block and
// the weights' fixed point) and of `src/cpu/shadows.rs` (the same rays in f64).
//
// Sums are exact integers, so that neither the order of the lights nor which of them a tile
// culls can change a bit (DESIGN.md, determinism; `shadows.cull = false` gives the same bytes):
// light n's weight is q_n = round(w_n S) (S a power of two the host picks so that nothing
// overflows), its share of blocked rays o_n = hits_n / rays_n is hits_n (R / rays_n) / R with
// R = ray_lcm, the least common multiple of every light's ray count, and per pixel
//   num = sum over lights in front of hits_n (R / rays_n) q_n,   den = sum over lights in front of q_n,
//   factor = 1 - (1 - floor) num / (R den)   (1 where num = 0).
//
// Real occluders (ours): the stage's occluders are the virtual objects, but a ray that meets
// one counts as blocked by it only if no real surface lies between p and the object's hit
// (else the real surface, already in the camera image's shading, blocks that light; without
// this, the floor under a table is darkened by a sphere on the table). `real_occluder`
// marches from p towards the hit against the accumulated depth, in the depth's
// camera (the pose and intrinsics of `world_point`), as a height field: a sample is solid when
// it lies behind the stored surface of the pixel it projects to (rounded to the nearest pixel
// centre) by more than MARCH_BIAS(d) = 1 cm + 0.004 d^2 m (d the stored depth: over 3 sigma of
// the Kinect noise at 2 m, sigma = 0.0012 + 0.0019 (d - 0.4)^2, which the accumulated depth
// only lowers; and over the half-pixel depth step of a surface seen at 80 degrees, 0.5 d /
// 525 tan 80 = 0.5 cm at 1 m, 2.2 cm at 4 m); a sample that leaves the image, lies behind
// the camera, projects within one pixel of p's own (p's surface itself, noise and grazing) or
// onto a pixel without depth is free. Samples at fixed distances j MARCH_STEP (j >= 1) from p
// short of the hit, at most MARCH_MAX (10.24 m). A slab of thickness t crossed by the ray is
// at least t deep along the camera's z, so the part of the ray over MARCH_BIAS behind its
// front is at least t - MARCH_BIAS long: MARCH_STEP = 2 cm finds a 4 cm slab wherever the bias
// is at most 2 cm (d up to 1.58 m), and a table's top anywhere (the space under it, hidden
// from a camera above, is solid too: a ray from the floor under it is behind the top by tens
// of cm). (1 cm, which finds the 4 cm slab up to 2.2 m, doubled the stage's time: measured on
// the synthetic room, 164 lights, machine loaded.) One march per light, not per ray: along
// the ray to the light's centre, up to the near side of the bounding sphere of the nearest
// object one of its rays hits (before every hit); a real surface there takes all of the
// light's hits away. A ray to its disc's edge lies within s rho of that ray at the share s of
// the way to the light, so at the object within rho t / |L - p|: under 2 cm, the march's own
// step, on the synthetic room (rho = the cell's 1.4 degrees times ~3 m = 7 cm, and t / |L - p|
// = 0.2 to 0.3). Marching every ray to its own hit took the stage 3.5 to 4 times as long at
// 164 lights, one march per light to the nearest hit 1.4 times (measured, machine loaded). Only a light with a hit marches (the cost is in shadowed
// pixels); the march depends on the light, its hits and the depth, and culling changes no hit,
// so it changes nothing.
//
// Include it after scene.glsl, camera.glsl and packing.glsl and after the kernel's bindings
// `depth` (r32f), `object_texels` and `light_texels` (rgba32f texel buffers), which its
// functions read.
//
// The objects and lights come as texels, 3 vec4 per object and 2 per light
// (`abi::shadows::object_texels`, `light_texels`: vec4s, integers as float values), not as
// std430 records: on lavapipe a storage buffer's load in divergent code is a loop over the
// lanes, one word at a time, where a texel load is one gather (measured on the synthetic room's last
// frames, 164 lights, the machine loaded ~10 on 2 cores: 1.3 s for the stage with std430
// records, 0.37 s with texels).

layout(push_constant, std430) uniform ShadowsPush {
    mat4 t_wc;          // camera-to-world pose of the depth's camera
    vec4 intrinsics;    // fx, fy, cx, cy in pixels
    uint width;         // image width, pixels
    uint height;        // image height, pixels
    uint lights;        // lights this frame (the union of every box's)
    uint objects;       // virtual objects
    uint spheres;       // of which the first `spheres` are spheres, the others cubes
    uint words;         // 32-bit words of one tile's light mask: ceil(lights / 32), at least 1
    uint tiles_x;       // 16x16 tiles per row
    uint ray_lcm;       // R: the least common multiple of every light's 1 + k
    uint flags;         // FLAG_*
    float floor_factor; // [shadows] floor: the factor of a pixel every light's rays are blocked from
} pc;

// Cull: shadows.comp reads the tiles' light masks and skips, per pixel, a light whose rays all
// pass clear of every object; without it every light is cast at every pixel (brute force).
const uint FLAG_CULL = 1u;
// shadows.comp also writes every pixel's (num, den) (the tests compare them with the reference).
const uint FLAG_SUMS = 2u;
const uint TILE = 16u;
const float TWO_PI = 6.28318530717958647692;
// The march against the depth (see the header; twins in `abi::shadows`).
const float MARCH_STEP = 0.02;
const uint MARCH_MAX = 512u;
float march_bias(float d) {
    return 0.01 + 0.004 * d * d;
}

SceneObject load_object(uint j) {
    vec4 c = imageLoad(object_texels, int(3u * j + 2u));
    return SceneObject(imageLoad(object_texels, int(3u * j)),
                       imageLoad(object_texels, int(3u * j + 1u)),
                       uint(c.x), uint(c.y), uint(c.z), uint(c.w));
}

// A light as the shadows read it (`abi::shadows::light_texels`, 2 texels): its position, its
// fixed-point weight q_n, its disc radius rho, its extra rays k and the cosine and sine of
// 2 pi / k.
struct ShadowLight {
    vec3 position;
    uint q;
    float rho;
    uint rays;
    vec2 rot;
};

// The first texel of light n: its position and q_n (all the denominator needs).
vec4 light_position(uint n) {
    return imageLoad(light_texels, int(2u * n));
}

ShadowLight load_light(uint n) {
    vec4 a = light_position(n);
    vec4 b = imageLoad(light_texels, int(2u * n + 1u));
    return ShadowLight(a.xyz, uint(a.w), b.x, uint(b.y), b.zw);
}

// The world point of pixel px at depth z (m): x and y the pixel's centre as `back_project`
// takes them (integer coordinates, as maps_normal.comp).
vec3 world_point(uvec2 px, float z) {
    vec3 p = back_project(pc.intrinsics, vec2(px), z);
    return (pc.t_wc * vec4(p, 1.0)).xyz;
}

// The radius of a sphere around obj that holds it: its bounding radius (the record's colour.w;
// for a cube sqrt(3) times its half-size, which the record's own value is, or more).
float bounding_radius(SceneObject obj) {
    float own = obj.kind == KIND_CUBE ? 1.7320509 * obj.centre.w : obj.centre.w;
    return max(obj.colour.w, own * 1.000001);
}

// Whether object `obj`'s bounding sphere comes within (1 - s) ra + s rb of the point at s of
// the segment a -> b, for some s in [0, 1]: whether a ray from a point within ra of a to a
// point within rb of b can meet it (its point at s lies within (1 - s) ra + s rb of the
// segment's; shadows_tiles.comp says why this culls nothing that could hit).
//
// The least of |C - (a + s u)| - (rb - ra) s over s (u = b - a) is convex in s: with s0 the
// foot of C on the line, h its distance from it and g = (rb - ra) / |u|, it is where
// |u| (s - s0) = g h / sqrt(1 - g^2), clamped to [0, 1].
//
// Slack for f32: a ray's hit is decided from quantities of the size of the ray's length D
// squared (intersect_object's discriminant b^2 - |oc|^2 + r^2, with |oc| <= D), each rounded
// by a few units in the last place (6e-8 relative): the test may say "hit" for a ray whose true
// closest approach exceeds the bounding radius B by up to ~8 ulp D^2 / (2 B) = 2.4e-7 D^2 / B.
// The slack here is 40 times that, 1e-5 D^2 / B, plus 1e-4 m for the points' own rounding
// and the minimum's (f is flat there); it only ever keeps more.
bool cone_near_object(SceneObject obj, vec3 a, vec3 b, float ra, float rb) {
    vec3 u = b - a;
    vec3 w = obj.centre.xyz - a;
    float len = length(u);
    float gamma = rb - ra;
    float s = 0.0;
    if (len > 0.0) {
        float s0 = dot(w, u) / (len * len);
        float h = length(w - s0 * u);
        float g = gamma / len;
        if (g >= 0.999999) {
            s = 1.0;
        } else if (g <= -0.999999) {
            s = 0.0;
        } else {
            s = clamp(s0 + g * h / (sqrt(1.0 - g * g) * len), 0.0, 1.0);
        }
    }
    float gap = length(w - s * u) - ra - gamma * s;
    // Bounds every ray's length and its origin's distance to the object.
    float big = len + ra + rb + length(w);
    float br = bounding_radius(obj);
    float slack = 1e-4 + 1e-5 * big * big / br;
    return gap <= br + slack;
}

// Whether some object's bounding sphere can meet a ray from within ra of a to within rb of b.
bool cone_near_objects(vec3 a, vec3 b, float ra, float rb) {
    for (uint j = 0u; j < pc.objects; ++j) {
        if (cone_near_object(load_object(j), a, b, ra, rb)) {
            return true;
        }
    }
    return false;
}

// An orthonormal basis (u, v) across the unit vector d (Duff et al., "Building an Orthonormal
// Basis, Revisited", JCGT 2017). Twin of `cpu::shadows::basis`.
void basis(vec3 d, out vec3 u, out vec3 v) {
    float s = d.z >= 0.0 ? 1.0 : -1.0;
    float a = -1.0 / (s + d.z);
    float b = d.x * d.y * a;
    u = vec3(1.0 + s * d.x * d.x * a, s * b, -s * d.x);
    v = vec3(b, s + d.y * d.y * a, -d.y);
}

// Whether light `l` is in front of the surface at p with world normal n (ours: a light behind
// it, n.l <= 0, counts in neither sum); every light is, where there is no normal. `precise`:
// the numerator's and the denominator's loops must agree on every light.
bool in_front(bool has_normal, vec3 n, vec3 p, vec3 l) {
    precise vec3 to = l - p;
    precise float d = n.x * to.x + n.y * to.y + n.z * to.z;
    return !has_normal || d > 0.0;
}

// Whether the segment from p to p + q meets the boundary of the sphere of centre p + w and
// radius^2 r2 (ww = |w|^2): the same answer as intersect_object's for the ray from p towards
// p + q with t_max = |q|, without its roots. A segment with one end inside the sphere crosses
// it; one with both outside does where its closest point to the centre lies strictly between
// its ends, nearer than r: with a = |q|^2 and b = w.q, 0 < b < a and |w|^2 - b^2 / a < r^2;
// one with both inside never does (intersect_object: the exit lies beyond t_max).
bool segment_hits_sphere(vec3 w, float ww, float r2, vec3 q) {
    vec3 e = w - q;
    bool in_p = ww < r2;
    bool in_q = dot(e, e) < r2;
    float a = dot(q, q);
    float b = dot(w, q);
    bool crosses = b > 0.0 && b < a && ww * a - b * b < r2 * a;
    return in_p != in_q || (!in_p && crosses);
}

// Whether a real surface lies between the camera-frame point pcam of pixel px and the object's
// hit, `len` metres from it along the unit camera-frame direction u (the header's march).
bool real_occluder(vec3 pcam, uvec2 px, vec3 u, float len) {
    // The sample's homogeneous image point (fx x + cx z, fy y + cy z, z), linear along the ray:
    // one division per sample.
    vec4 k = pc.intrinsics;
    vec3 h0 = vec3(k.xy * pcam.xy + k.zw * pcam.z, pcam.z);
    vec3 hd = vec3(k.xy * u.xy + k.zw * u.z, u.z);
    for (uint j = 1u; j < MARCH_MAX; ++j) {
        float s = float(j) * MARCH_STEP;
        if (s >= len) {
            break;
        }
        vec3 x = h0 + s * hd;
        if (x.z <= 0.0) {
            continue;
        }
        vec2 uv = floor(x.xy / x.z + 0.5);
        if (uv.x < 0.0 || uv.y < 0.0 || uv.x >= float(pc.width) || uv.y >= float(pc.height)) {
            continue;
        }
        uvec2 q = uvec2(uv);
        if (abs(int(q.x) - int(px.x)) <= 1 && abs(int(q.y) - int(px.y)) <= 1) {
            continue;
        }
        float d = imageLoad(depth, int(q.y * pc.width + q.x)).x;
        if (d > 0.0 && x.z > d + march_bias(d)) {
            return true;
        }
    }
    return false;
}

// Light l's rays from p against one object, the first `count` of them (1 + k, or 0 for none):
// ray 0 to the light's centre, ray i > 0 to the point at angle 2 pi (i - 1) / k of the circle
// of radius rho across the ray (basis u, v; the angles by the rotation `rot`, whose cosine and
// sine the host computes). Returns the rays that hit it, one bit each.
uint object_rays(SceneObject obj, vec3 p, ShadowLight l, uint count) {
    vec3 centre = l.position;
    float rho = l.rho;
    vec2 rot = l.rot;
    vec3 u, v;
    basis(normalize(centre - p), u, v);
    vec2 cs = vec2(1.0, 0.0);
    // A sphere's test without roots (see segment_hits_sphere), with what every ray shares.
    vec3 w = obj.centre.xyz - p;
    float ww = dot(w, w);
    float r2 = obj.centre.w * obj.centre.w;
    uint hits = 0u;
    for (uint i = 0u; i < count; ++i) {
        vec3 q = (i == 0u ? centre : centre + rho * (cs.x * u + cs.y * v)) - p;
        bool hit;
        if (obj.kind == KIND_SPHERE) {
            hit = segment_hits_sphere(w, ww, r2, q);
        } else {
            float lq = length(q);
            float t;
            vec3 n;
            hit = intersect_object(obj, p, q / lq, 0.0, lq, t, n);
        }
        if (hit) {
            hits |= 1u << i;
        }
        if (i > 0u) {
            cs = vec2(cs.x * rot.x - cs.y * rot.y, cs.x * rot.y + cs.y * rot.x);
        }
    }
    return hits;
}

// How far along the unit direction d from p the march goes for an object one of the light's
// rays hits: to the near side of the object's own bounding sphere (radius r, sqrt(3) r for a
// cube) along d, before every hit of a ray near d (the header). Twin of `cpu::shadows`.
float march_length(SceneObject obj, vec3 p, vec3 d) {
    float br = obj.kind == KIND_CUBE ? 1.7320508 * obj.centre.w : obj.centre.w;
    return dot(obj.centre.xyz - p, d) - br;
}

// How many of light l's 1 + k rays from p (camera frame pcam, pixel px) are blocked by an
// object (fig. 6): one to its centre and k to points evenly spaced on the circle of its disc's
// radius around it, across the ray; every ray against every object. With FLAG_CULL an object
// is not tried when every one of the rays passes clear of its bounding sphere; the hits are the
// same (every ray that could hit it is tried). Then the real occluders (the header): if some
// ray hits, one march along the ray to the light's centre, up to the nearest object hit; a
// real surface there takes every hit of the light away.
//
// lavapipe runs both sides of a branch (masked) and a loop as often as its longest lane, so
// the work is in loops and the kinds in loops of their own (the host puts the spheres first):
// `intersect_object` is called with the kind fixed, and each copy keeps only its own half
// (constant folding).
uint light_hits(vec3 p, vec3 pcam, uvec2 px, ShadowLight l) {
    bool cull = (pc.flags & FLAG_CULL) != 0u;
    uint rays = 1u + l.rays;
    uint blocked = 0u;
    vec3 d = normalize(l.position - p);
    float len = 3.0e38;
    for (uint j = 0u; j < pc.spheres; ++j) {
        SceneObject obj = load_object(j);
        obj.kind = KIND_SPHERE;
        bool near = !cull || cone_near_object(obj, p, l.position, 0.0, l.rho);
        uint hits = object_rays(obj, p, l, near ? rays : 0u);
        blocked |= hits;
        len = hits != 0u ? min(len, march_length(obj, p, d)) : len;
    }
    for (uint j = pc.spheres; j < pc.objects; ++j) {
        SceneObject obj = load_object(j);
        obj.kind = KIND_CUBE;
        bool near = !cull || cone_near_object(obj, p, l.position, 0.0, l.rho);
        uint hits = object_rays(obj, p, l, near ? rays : 0u);
        blocked |= hits;
        len = hits != 0u ? min(len, march_length(obj, p, d)) : len;
    }
    // World to camera directions.
    if (blocked != 0u && len > MARCH_STEP &&
        real_occluder(pcam, px, transpose(mat3(pc.t_wc)) * d, len)) {
        blocked = 0u;
    }
    return uint(bitCount(blocked));
}
