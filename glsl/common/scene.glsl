// What the rendering stages (objects, shadows, views) know of the scene: the virtual objects and
// the lights, as storage-buffer records, and the ray-object intersection they share. Twin of
// `src/abi/scene.rs`: the CPU references intersect with the same formulas in f64.

const uint KIND_SPHERE = 0u;
const uint KIND_CUBE = 1u;
const uint MATERIAL_PHONG = 0u;
const uint MATERIAL_MIRROR = 1u;
const uint MATERIAL_GLASS = 2u;

// One virtual object (std430, 48 bytes).
struct SceneObject {
    vec4 centre;        // xyz: world centre (m); w: radius (sphere) or half-size (cube), m
    vec4 colour;        // rgb: linear K_d = K_a; w: bounding radius (sqrt(3) x a cube's half-size), m
    uint kind;          // KIND_*
    uint material;      // MATERIAL_*
    uint box;           // index of its environment box (its own)
    uint flags;         // bit 0: skipped this frame (the camera is inside it)
};

// One light (std430, 48 bytes).
struct SceneLight {
    vec4 position;      // xyz: world position (m); w: weight w_n (its cell's ratio)
    vec4 colour;        // rgb: linear colour L_n; w: radius of the light's disc (m), its cell's
                        // angle times its distance from the box centre
    uint box;           // the box it was found in
    uint rays;          // extra rays k: 12 for weight > 0.7, 1 for > 0.5, else 0
    uint pad0;
    uint pad1;
};

// The nearest hit of the ray o + t d (d unit) with `obj` for t in (t_min, t_max): returns
// whether there is one, with t and the outward unit normal n. A ray starting inside the object
// hits its far side (the exit), with the normal still outward.
bool intersect_object(SceneObject obj, vec3 o, vec3 d, float t_min, float t_max,
                      out float t, out vec3 n) {
    vec3 c = obj.centre.xyz;
    float r = obj.centre.w;
    vec3 oc = o - c;
    t = 0.0;
    n = vec3(0.0);
    if (obj.kind == KIND_SPHERE) {
        float b = dot(oc, d);
        float q = dot(oc, oc) - r * r;
        float disc = b * b - q;
        if (disc < 0.0) {
            return false;
        }
        float s = sqrt(disc);
        float t0 = -b - s;
        float t1 = -b + s;
        float th = t0 > t_min ? t0 : t1;
        if (th <= t_min || th >= t_max) {
            return false;
        }
        t = th;
        n = (oc + th * d) / r;
        return true;
    }
    // Slabs of the axis-aligned cube [c - r, c + r].
    vec3 inv = 1.0 / d;
    vec3 ta = (-r - oc) * inv;
    vec3 tb = (r - oc) * inv;
    vec3 tn = min(ta, tb);
    vec3 tf = max(ta, tb);
    float t_near = max(max(tn.x, tn.y), tn.z);
    float t_far = min(min(tf.x, tf.y), tf.z);
    if (t_near > t_far) {
        return false;
    }
    bool entering = t_near > t_min;
    float th = entering ? t_near : t_far;
    if (th <= t_min || th >= t_max) {
        return false;
    }
    t = th;
    // The face the hit lies on: the axis whose slab bound is th.
    vec3 bound = entering ? tn : tf;
    vec3 axis = vec3(equal(bound, vec3(th)));
    if (axis.x > 0.0) {
        axis = vec3(1.0, 0.0, 0.0);
    } else if (axis.y > 0.0) {
        axis = vec3(0.0, 1.0, 0.0);
    } else {
        axis = vec3(0.0, 0.0, 1.0);
    }
    n = axis * sign(oc + th * d);
    return true;
}
