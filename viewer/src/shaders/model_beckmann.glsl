// model_beckmann: normalised anisotropic Beckmann microfacet model, as
// src/takigi/models/beckmann.py (Walter et al. 2007 eq. 20, 25, 27; Heitz 2014 eq. 86;
// Mitsuba 3 roughconductor):
//   R = rho_d (l.N) + F pi D G / (4 (v.N)),  D = exp(-(hx^2/sx^2 + hy^2/sy^2)/hz^2) / (pi sx sy hz^4)
//   G = G1(l) G1(v), the W07 rational G1 (option shadowing);
//   F = rho_s (default) or Schlick rho_s + (1 - rho_s)(1 - l.h)^5 (option fresnel).
// R = 0 where l.N <= 0 or v.N <= 0. D is normalised, so an area light's spread only widens
// sigma (sigma'^2 = sigma^2 + spread^2 / 2, docs/formats/lights.md); energy is kept.
// The options are runtime values (options.x shadowing, options.y fresnel) under the defines
// BTF_ANY_SHADOWING / BTF_ANY_FRESNEL (btfMaterial.ts).

float beckmannDiffuse( const in vec3 l, const in vec3 v, const in vec3 N ) {
	float ci = dot( l, N );
	float co = dot( v, N );
	return ( ci > 0.0 && co > 0.0 ) ? ci : 0.0;
}

// W07 eq. (27): rational fit of the Beckmann G1 (beckmann.smith_g1, exact=False), for the
// squared roughness s2 = (sigma_x^2, sigma_y^2); selects, no early return (docs/viewer.md
// "Shader cost": under SwiftShader every branch costs both sides).
float beckmannG1( const in vec3 w, const in vec2 s2 ) {
	float q = s2.x * w.x * w.x + s2.y * w.y * w.y;
	float a = w.z * inversesqrt( max( q, 1e-30 ) );
	float g = ( 3.535 * a + 2.181 * a * a ) / ( 1.0 + 2.276 * a + 2.577 * a * a );
	return w.z <= 0.0 ? 0.0 : ( a >= 1.6 ? 1.0 : g );
}

// The specular lobe in the shared form of btf_lights's btfLobeSpecular,
//   R = F exp(-x) kv m / sqrt(s2x s2y),  x = (hx^2 / s2x + hy^2 / s2y) / hz^2,  s2 = sigma^2 + spread^2 / 2:
// F pi D G / (4 cos theta_r) with pi D = exp(-x) / (sqrt(s2x s2y) hz^4) gives
//   kv = 1 / (4 cos theta_r)   (per lobe and view),
//   m  = G / hz^4               (per light; G = G1(l) G1(v) with the widened sigma, option shadowing).
float beckmannViewFactor( const in float co ) {
	return 0.25 / max( co, 1e-6 );
}

// vtb = (v.T, v.B), co = v.N: the view in the lobe frame.
float beckmannLightFactor( const in vec3 l, const in vec3 T, const in vec3 B, const in float ci, const in vec2 vtb,
		const in float co, const in float hz2, const in vec2 s2, const in vec3 options ) {
	float G = 1.0;
#ifdef BTF_ANY_SHADOWING   // compiled out where no material of the program uses the option (btfMaterial.ts)
	float g = beckmannG1( vec3( dot( l, T ), dot( l, B ), ci ), s2 ) * beckmannG1( vec3( vtb, co ), s2 );
	G = options.x > 0.5 ? g : 1.0;
#endif
	return G / ( hz2 * hz2 );
}
