// model_beckmann: normalised anisotropic Beckmann microfacet model, as
// src/takigi/models/beckmann.py (Walter et al. 2007 eq. 20, 25, 27; Heitz 2014 eq. 86;
// Mitsuba 3 roughconductor):
//   R = rho_d (l.N) + F pi D G / (4 (v.N)),  D = exp(-(hx^2/sx^2 + hy^2/sy^2)/hz^2) / (pi sx sy hz^4)
//   G = G1(l) G1(v), the W07 rational G1 (option shadowing, define BECKMANN_SHADOWING);
//   F = rho_s (default) or Schlick rho_s + (1 - rho_s)(1 - l.h)^5 (define BECKMANN_FRESNEL).
// R = 0 where l.N <= 0 or v.N <= 0. D is normalised, so an area light's spread only widens
// sigma (sigma'^2 = sigma^2 + spread^2 / 2, docs/formats/lights.md); energy is kept.

float beckmannDiffuse( const in vec3 l, const in vec3 v, const in vec3 N ) {
	float ci = dot( l, N );
	float co = dot( v, N );
	return ( ci > 0.0 && co > 0.0 ) ? ci : 0.0;
}

// W07 eq. (27): rational fit of the Beckmann G1 (beckmann.smith_g1, exact=False).
float beckmannG1( const in vec3 w, const in vec2 s ) {
	if ( w.z <= 0.0 ) return 0.0;
	float q = s.x * s.x * w.x * w.x + s.y * s.y * w.y * w.y;
	if ( q <= 0.0 ) return 1.0;
	float a = w.z * inversesqrt( q );
	if ( a >= 1.6 ) return 1.0;
	return ( 3.535 * a + 2.181 * a * a ) / ( 1.0 + 2.276 * a + 2.577 * a * a );
}

// Framed form: the lobe frame (T, B, N), co = v.N and the view's G1 precomputed per texel.
vec3 beckmannSpecularFramed( const in vec3 l, const in vec3 v, const in vec3 T, const in vec3 B, const in vec3 N,
		const in float co, const in float g1v, const in vec2 sigma, const in float spread, const in vec3 rho_s,
		const in vec2 options ) {
	float ci = dot( l, N );
	if ( ci <= 0.0 || co <= 0.0 ) return vec3( 0.0 );
	vec3 h = normalize( l + v );
	float hx = dot( h, T ), hy = dot( h, B ), hz = dot( h, N );
	if ( hz <= 0.0 ) return vec3( 0.0 );
	vec2 s = spread > 0.0 ? sqrt( sigma * sigma + 0.5 * spread * spread ) : sigma;
	float hz2 = hz * hz;
	// exponent >= (hx^2 + hy^2) / (hz^2 max s^2): past 30 the lobe is < 1e-13 of its peak
	if ( hx * hx + hy * hy > 30.0 * hz2 * max( s.x * s.x, s.y * s.y ) ) return vec3( 0.0 );
	float D = exp( - ( hx * hx / ( s.x * s.x ) + hy * hy / ( s.y * s.y ) ) / hz2 ) / ( BTF_PI * s.x * s.y * hz2 * hz2 );
	float G = 1.0;
#ifdef BTF_ANY_SHADOWING   // compiled out where no material of the program uses the option (btfMaterial.ts)
	if ( options.x > 0.5 ) {   // shadowing
		// G1(v) uses the widened sigma only for area lights (rare: recompute then)
		float gv = spread > 0.0 ? beckmannG1( vec3( dot( v, T ), dot( v, B ), co ), s ) : g1v;
		G = beckmannG1( vec3( dot( l, T ), dot( l, B ), ci ), s ) * gv;
	}
#endif
	vec3 F = rho_s;
#ifdef BTF_ANY_FRESNEL
	if ( options.y > 0.5 ) {   // fresnel
		float w5 = pow( 1.0 - clamp( dot( l, h ), 0.0, 1.0 ), 5.0 );
		F = rho_s + ( 1.0 - rho_s ) * w5;
	}
#endif
	return F * ( BTF_PI * D * G / ( 4.0 * co ) );
}

vec3 beckmannSpecular( const in vec3 l, const in vec3 v, const in vec3 N, const in float psi,
		const in vec2 sigma, const in float spread, const in vec3 rho_s, const in vec2 options ) {
	vec3 T, B;
	btfTangentFrame( N, psi, T, B );
	float co = dot( v, N );
	float g1v = beckmannG1( vec3( dot( v, T ), dot( v, B ), co ), sigma );
	return beckmannSpecularFramed( l, v, T, B, N, co, g1v, sigma, spread, rho_s, options );
}
