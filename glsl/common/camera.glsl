// The pinhole camera: the point at depth z (metres, along z) seen at pixel xy, with intrinsics
// k = (fx, fy, cx, cy). Twin of `cpu::maps::back_project` in Rust.
vec3 back_project(vec4 k, vec2 xy, float z) {
    return vec3((xy - k.zw) / k.xy * z, z);
}
