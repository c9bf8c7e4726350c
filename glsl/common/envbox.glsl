// Environment-box addressing (DESIGN.md, "Environment box addressing"): faces in Vulkan's
// cube-map order +x -x +y -y +z -z, in world axes; on a tie of |x|, |y|, |z|, x wins over y
// and y over z. u = (sc/|ma| + 1)/2, v = (tc/|ma| + 1)/2 (the spec's cube-map face table).

// The face of direction r and its (u, v) in [0, 1].
uint cube_face(vec3 r, out vec2 uv) {
    vec3 a = abs(r);
    float ma, sc, tc;
    uint face;
    if (a.x >= a.y && a.x >= a.z) {
        face = r.x >= 0.0 ? 0u : 1u;
        ma = a.x; sc = r.x >= 0.0 ? -r.z : r.z; tc = -r.y;
    } else if (a.y >= a.z) {
        face = r.y >= 0.0 ? 2u : 3u;
        ma = a.y; sc = r.x; tc = r.y >= 0.0 ? r.z : -r.z;
    } else {
        face = r.z >= 0.0 ? 4u : 5u;
        ma = a.z; sc = r.z >= 0.0 ? r.x : -r.x; tc = -r.y;
    }
    uv = vec2(sc / ma + 1.0, tc / ma + 1.0) * 0.5;
    return face;
}

// Texel (i, j) of (u, v) on an n x n face.
uvec2 cube_texel(vec2 uv, uint n) {
    return min(uvec2(floor(uv * float(n))), uvec2(n - 1u));
}

// The unit direction through the centre of texel (i, j) of `face` (the inverse of cube_face).
vec3 texel_direction(uint face, uvec2 ij, uint n) {
    vec2 st = (vec2(ij) + 0.5) / float(n) * 2.0 - 1.0;  // sc/|ma|, tc/|ma|
    vec3 r;
    switch (face) {
        case 0u: r = vec3(1.0, -st.y, -st.x); break;
        case 1u: r = vec3(-1.0, -st.y, st.x); break;
        case 2u: r = vec3(st.x, 1.0, st.y); break;
        case 3u: r = vec3(st.x, -1.0, -st.y); break;
        case 4u: r = vec3(st.x, -st.y, 1.0); break;
        default: r = vec3(-st.x, -st.y, -1.0); break;
    }
    return normalize(r);
}
