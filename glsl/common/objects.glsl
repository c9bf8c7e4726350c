// Stage 8, `objects`: the push constants of objects.comp and the box lookups it shares with
// objects_lights.comp. Twin of `src/abi/objects.rs` (push block) and `src/cpu/objects.rs` (the
// same lookups in f64).
//
// The shading lights of one object, written by objects_lights.comp, two texels per light:
//   [2i]     xyz: world position (m); w: w_n / sum w times V_n (0: the light is skipped)
//   [2i + 1] rgb: L_n times that factor; a: 0

// Push constants of objects.comp; twin of `abi::objects::ObjectsPush`.
layout(push_constant, std430) uniform ObjectsPush {
    mat4 t_wc;          // camera-to-world pose of the view
    vec4 intrinsics;    // fx, fy, cx, cy in pixels
    vec4 ambient;       // rgb: L_a of the object's box (linear); w: 0
    uint width;         // view width, pixels (the row pitch of the layer and the real depth)
    uint height;        // view height, pixels
    uint origin;        // first pixel of the object's screen bounds: x | y << 16
    uint end;           // one past its last pixel: x | y << 16
    uint object;        // the object this dispatch shades
    uint objects;       // objects in the scene buffer
    uint light_count;   // lights of the object
    uint pad;
} pc;

// Rotated-grid sub-samples of an edge pixel, pixel units from its centre (RGSS).
const vec2 SUBSAMPLES[4] = vec2[4](vec2(0.125, 0.375), vec2(0.375, -0.125),
                                   vec2(-0.125, -0.375), vec2(-0.375, 0.125));

// Whether the point o lies strictly inside `obj` (a camera there skips the object).
bool inside_object(SceneObject obj, vec3 o) {
    vec3 oc = abs(o - obj.centre.xyz);
    if (obj.kind == KIND_SPHERE) {
        return dot(oc, oc) < obj.centre.w * obj.centre.w;
    }
    return max(max(oc.x, oc.y), oc.z) < obj.centre.w;
}
