// Lit shading for the SRC-Bot renderer: hemisphere ambient, a headlight at
// the eye and a key light from above, Blinn-Phong specular.

struct Globals {
    clip_from_world: mat4x4<f32>,
    // xyz: eye position in world (m)
    eye: vec4<f32>,
    // xyz: direction towards the key light (world)
    key_dir: vec4<f32>,
    // x: 1 if the target is not sRGB and the shader must encode
    misc: vec4<f32>,
};

@group(0) @binding(0) var<uniform> globals: Globals;

struct VsIn {
    @location(0) position: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) color: vec4<f32>,
    @location(3) params: vec2<f32>,
};

struct VsOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) world: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) color: vec4<f32>,
    @location(3) params: vec2<f32>,
};

@vertex
fn vs_main(v: VsIn) -> VsOut {
    var out: VsOut;
    out.clip = globals.clip_from_world * vec4<f32>(v.position, 1.0);
    out.world = v.position;
    out.normal = v.normal;
    out.color = v.color;
    out.params = v.params;
    return out;
}

fn encode(c: vec3<f32>) -> vec3<f32> {
    if globals.misc.x > 0.5 {
        return pow(max(c, vec3<f32>(0.0)), vec3<f32>(1.0 / 2.2));
    }
    return c;
}

@fragment
fn fs_main(in: VsOut) -> @location(0) vec4<f32> {
    if in.params.x < 0.5 {
        return vec4<f32>(encode(in.color.rgb), in.color.a);
    }
    var n = normalize(in.normal);
    let v = normalize(globals.eye.xyz - in.world);
    // Two-sided: light the face that looks at the camera.
    if dot(n, v) < 0.0 {
        n = -n;
    }
    let l = normalize(globals.key_dir.xyz);
    let sky = vec3<f32>(0.34, 0.36, 0.40);
    let ground = vec3<f32>(0.16, 0.15, 0.14);
    let ambient = mix(ground, sky, n.z * 0.5 + 0.5);
    let head = max(dot(n, v), 0.0);
    let key = max(dot(n, l), 0.0);
    let diffuse = ambient + vec3<f32>(0.45 * head + 0.55 * key);
    let h_key = normalize(l + v);
    let spec = in.params.y * (0.45 * pow(max(dot(n, h_key), 0.0), 40.0)
        + 0.25 * pow(head, 60.0));
    let rgb = in.color.rgb * diffuse + vec3<f32>(spec);
    return vec4<f32>(encode(rgb), in.color.a);
}
