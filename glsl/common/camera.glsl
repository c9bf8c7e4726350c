// The pinhole camera: the point at depth z (metres, along z) seen at pixel xy, with intrinsics
// k = (fx, fy, cx, cy). Twin of `cpu::maps::back_project` in Rust.
vec3 back_project(vec4 k, vec2 xy, float z) {
    return vec3((xy - k.zw) / k.xy * z, z);
}

// v rotated by the unit quaternion q = (x, y, z, w) (`glam::Quat`'s order).
vec3 rotate(vec4 q, vec3 v) {
    vec3 t = 2.0 * cross(q.xyz, v);
    return v + q.w * t + cross(q.xyz, t);
}
