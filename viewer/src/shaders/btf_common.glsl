// btf_common: the texel frame shared by every reflectance model (docs/viewer.md, "Shader").
// Tangent frame exactly as src/takigi/models/geometry.py (docs/models.md, "Tangent frame"):
//   T0 = (cos psi, sin psi, 0); T = normalize(T0 - (T0.N) N); B = N x T.
// All vectors here are in the sample (texel) frame: z = macro normal, x = u = weft, y = v = warp.

#define BTF_PI 3.141592653589793

void btfTangentFrame( const in vec3 N, const in float psi, out vec3 T, out vec3 B ) {
	vec3 T0 = vec3( cos( psi ), sin( psi ), 0.0 );
	T = normalize( T0 - dot( T0, N ) * N );
	B = cross( N, T );
}

// One light as the shader sees it: direction towards the light (sample frame), RGB
// irradiance at normal incidence E, angular spread (radians, 0 = point light, lights.md).
struct BtfLight {
	vec3 dir;
	vec3 E;
	float spread;
};

// The parameters of one texel of one level (docs/formats/btf.md, "What a texel holds").
struct BtfTexel {
	vec3 rho_d;
	float t;            // diffuse_length (Toksvig), 1 at level 0
	vec3 n;             // mean diffuse normal
	vec4 weight;        // slot weights; 0 = empty slot
	vec4 geom[ BTF_K ]; // slope_x, slope_y, sigma_x, sigma_y
	vec4 color[ BTF_K ];// rho_s.rgb (slot share included), psi
	int model;          // 0 = paper, 1 = beckmann
	vec2 options;       // beckmann (shadowing, fresnel) as 0/1
};

// A texel prepared for one view direction: everything that does not depend on the light,
// computed once per texel instead of once per light (lobe frames, v.N, the view's G1).
struct BtfPrep {
	vec3 rho_d;         // rho_d * t
	vec3 n;
	float con;          // v.n
	int model;
	vec2 options;
	bool on[ BTF_K ];
	vec3 N[ BTF_K ];
	vec3 T[ BTF_K ];
	vec3 B[ BTF_K ];
	float co[ BTF_K ];
	float g1v[ BTF_K ];
	vec2 sigma[ BTF_K ];
	vec3 rho_s[ BTF_K ];
};

// What the fires are at one shaded point (btf_lights: btfPixelLights): computed once per
// pixel, shared by every tap of the filtered fetch.
struct BtfPixelLights {
	vec3 fireDir[ BTF_MAX_FIRES ];    // scene frame, towards the fire
	vec3 fireE[ BTF_MAX_FIRES ];      // I s(t) / d^2 times its shadow factor
	float fireSpread[ BTF_MAX_FIRES ];
	float fireSpec[ BTF_MAX_FIRES ];  // specular weight of the cull (0..1)
	float total;                      // luminance of every light's E, normal incidence
};

