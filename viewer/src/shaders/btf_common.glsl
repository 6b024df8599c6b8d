// btf_common: the texel frame shared by every reflectance model (docs/viewer.md, "Shader").
// Tangent frame exactly as src/takigi/models/geometry.py (docs/models.md, "Tangent frame"):
//   T0 = (cos psi, sin psi, 0); T = normalize(T0 - (T0.N) N); B = N x T.
// All vectors here are in the sample (texel) frame: z = macro normal, x = u = weft, y = v = warp.
//
// Cost (docs/viewer.md "Shader cost"): no local arrays and no structs holding arrays. A
// dynamically indexed local array lives in memory with per-lane gathers under SwiftShader
// (and in spilled local memory on many GPUs); the per-texel BtfPrep struct of arrays it
// replaces made the shader ~100x MeshPhysical per pixel on the close-up.

#define BTF_PI 3.141592653589793

// BTF_ABLATE (profiling only, set by bench/bench_viewer.py --profile; the viewer never sets
// it): 1 diffuse term only, 2 one lobe, 3 texel fetches only, 4 SH term only, 5 one tap
// (nearest texel, one level), 6 the taps a pixel shades as its colour (red = taps / 8, green = lod / 8).
#ifndef BTF_ABLATE
#define BTF_ABLATE 0
#endif
#if BTF_ABLATE == 6
float btfTaps = 0.0;
#endif
#if BTF_ABLATE == 1
#define BTF_LOBES_SHADED 0
#elif BTF_ABLATE == 2
#define BTF_LOBES_SHADED 1
#else
#define BTF_LOBES_SHADED BTF_K
#endif

void btfTangentFrame( const in vec3 N, const in float psi, out vec3 T, out vec3 B ) {
	vec3 T0 = vec3( cos( psi ), sin( psi ), 0.0 );
	T = normalize( T0 - dot( T0, N ) * N );
	B = cross( N, T );
}

// One lobe of one texel prepared for one view direction: everything that does not depend on
// the light (its frame, v.N, the view factor of its model), computed once per lobe and texel.
// An empty slot has rho_s = 0 and kv = 0 (it adds exactly 0; no branch: docs/viewer.md
// "Shader cost").
struct BtfLobe {
	vec3 N;
	vec3 T;
	vec3 B;
	float co;           // v.N
	vec2 vtb;           // (v.T, v.B): the view's G1 (beckmann's shadowing) per light
	vec2 sigma2;        // sigma^2 (a light's spread adds spread^2 / 2 per axis)
	float kv;           // the view's factor: paper sigma_x sigma_y / max(v.N, COS_MIN), beckmann 1 / (4 v.N); 0 if v.N <= 0 or empty
	vec3 rho_s;         // the slot's share included (formats/btf.md)
};
