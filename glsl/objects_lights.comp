#version 460
// Stage 8, `objects`: the shading lights of one object, once per frame and view, before
// objects.comp. Per light n of the object's own box: V_n (DESIGN.md, eq. 3-4) — 1 when the
// distance the box stores in the light's direction, seen from the box centre, is within the
// tolerance of the light's own distance; 0 when it differs (something nearer blocks it); 1 when
// that texel was never observed (ours: nothing is known to block it) — and the factor
// w_n / sum w times V_n that objects.comp multiplies the light's terms by.
#extension GL_GOOGLE_include_directive : require
#include "scene.glsl"
#include "envbox.glsl"

layout(local_size_x = 64) in;

layout(constant_id = 0) const uint FACE_SIZE = 640;          // texels per face side
layout(constant_id = 1) const float TOLERANCE = 0.1;         // objects.visibility_tolerance, m

layout(push_constant, std430) uniform LightsPush {
    uint object;            // the object (its record's centre is its box centre)
    uint light_count;       // its lights
    float inv_weight_sum;   // 1 / sum of its lights' weights w_n
    uint pad;
} pc;

layout(std430, set = 0, binding = 0) readonly buffer Objects { SceneObject objects[]; };
layout(std430, set = 0, binding = 1) readonly buffer Lights { SceneLight lights[]; };
layout(set = 0, binding = 2, rgba32f) uniform readonly imageBuffer texels;
layout(set = 0, binding = 3, r32ui) uniform readonly uimageBuffer counts;
layout(std430, set = 0, binding = 4) writeonly buffer Shade { vec4 shade[]; };

void main() {
    uint i = gl_GlobalInvocationID.x;
    if (i >= pc.light_count) {
        return;
    }
    SceneLight light = lights[i];
    vec3 to_light = light.position.xyz - objects[pc.object].centre.xyz;
    float distance = length(to_light);
    float visible = 1.0;
    if (distance > 0.0) {
        vec2 uv;
        uint face = cube_face(to_light, uv);
        uvec2 ij = cube_texel(uv, FACE_SIZE);
        int t = int((face * FACE_SIZE + ij.y) * FACE_SIZE + ij.x);
        if (imageLoad(counts, t).x > 0u &&
            abs(imageLoad(texels, t).a - distance) > TOLERANCE) {
            visible = 0.0;
        }
    }
    float factor = light.position.w * pc.inv_weight_sum * visible;
    shade[2u * i] = vec4(light.position.xyz, factor);
    shade[2u * i + 1u] = vec4(light.colour.rgb * factor, 0.0);
}
