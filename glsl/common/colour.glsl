// Colour conversions: sRGB transfer function (IEC 61966-2-1) and RGBA8 packing (r in the low byte).

vec3 srgb_to_linear(vec3 c) {
    return mix(c / 12.92, pow((c + 0.055) / 1.055, vec3(2.4)), greaterThan(c, vec3(0.04045)));
}

vec3 linear_to_srgb(vec3 c) {
    c = clamp(c, 0.0, 1.0);
    return mix(c * 12.92, 1.055 * pow(c, vec3(1.0 / 2.4)) - 0.055, greaterThan(c, vec3(0.0031308)));
}

uint pack_srgb8(vec3 linear_rgb) {
    uvec3 b = uvec3(round(linear_to_srgb(linear_rgb) * 255.0));
    return b.r | (b.g << 8) | (b.b << 16) | 0xff000000u;
}

vec3 unpack_rgb8(uint c) {
    return vec3(float(c & 0xffu), float((c >> 8) & 0xffu), float((c >> 16) & 0xffu)) / 255.0;
}
