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
// Include it after scene.glsl, camera.glsl and packing.glsl and after the kernel's binding of
// `objects[]` (SceneObject records), which its functions read.

layout(push_constant, std430) uniform ShadowsPush {
    mat4 t_wc;          // camera-to-world pose of the depth's camera
    vec4 intrinsics;    // fx, fy, cx, cy in pixels
    uint width;         // image width, pixels
    uint height;        // image height, pixels
    uint lights;        // lights this frame (the union of every box's)
    uint objects;       // virtual objects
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

// Whether some object's bounding sphere comes within `reach` of the segment a -> b (the test
// is conservative: see shadows_tiles.comp for why, and for the slack it adds).
//
// Slack for f32: a ray's hit is decided from quantities of the size of the ray's length D
// squared (intersect_object's discriminant b^2 - |oc|^2 + r^2, with |oc| <= D), each rounded
// by a few units in the last place (6e-8 relative): the test may say "hit" for a ray whose true
// closest approach exceeds the bounding radius B by up to ~8 ulp D^2 / (2 B) = 2.4e-7 D^2 / B.
// The slack here is 40 times that, 1e-5 D^2 / B, plus 1e-4 m for the world points' own
// rounding; it only ever keeps more.
bool segment_near_object(vec3 a, vec3 b, float reach) {
    vec3 ab = b - a;
    float len2 = dot(ab, ab);
    float len = sqrt(len2);
    for (uint j = 0u; j < pc.objects; ++j) {
        SceneObject obj = objects[j];
        vec3 c = obj.centre.xyz;
        float s = len2 > 0.0 ? clamp(dot(c - a, ab) / len2, 0.0, 1.0) : 0.0;
        float dist = length(c - (a + s * ab));
        // Bounds every ray's length and its origin's distance to the object: a ray from within
        // `reach` of a to within `reach` of b.
        float big = len + 2.0 * reach + length(c - a);
        float br = bounding_radius(obj);
        float slack = 1e-4 + 1e-5 * big * big / br;
        if (dist <= br + reach + slack) {
            return true;
        }
    }
    return false;
}

// Whether the ray o + t d (d unit), 0 < t < t_max, hits any object.
bool blocked(vec3 o, vec3 d, float t_max) {
    for (uint j = 0u; j < pc.objects; ++j) {
        float t;
        vec3 n;
        if (intersect_object(objects[j], o, d, 0.0, t_max, t, n)) {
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

// How many of light l's 1 + k rays from p hit an object (fig. 6): one to its centre and k to
// points evenly spaced on the circle of its disc's radius around it, across the ray. With
// FLAG_CULL, none is cast when every one of them passes clear of every object.
uint light_hits(vec3 p, SceneLight l) {
    vec3 centre = l.position.xyz;
    float rho = l.colour.w;
    // Every point of a ray from p to a point within rho of the centre lies within rho of the
    // segment p -> centre (at parameter s, within s rho of its point there).
    if ((pc.flags & FLAG_CULL) != 0u && !segment_near_object(p, centre, rho)) {
        return 0u;
    }
    vec3 to = centre - p;
    float dist = length(to);
    vec3 d = to / dist;
    uint hits = blocked(p, d, dist) ? 1u : 0u;
    uint k = l.rays;
    if (k > 0u) {
        vec3 u, v;
        basis(d, u, v);
        for (uint i = 0u; i < k; ++i) {
            float a = TWO_PI * float(i) / float(k);
            vec3 q = centre + rho * (cos(a) * u + sin(a) * v) - p;
            float lq = length(q);
            hits += blocked(p, q / lq, lq) ? 1u : 0u;
        }
    }
    return hits;
}
