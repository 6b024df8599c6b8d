// model_paper: eq. (1) of Tanaka et al. (METHOD.md section 2), as src/takigi/models/paper.py:
//   R = rho_d cos(theta_i) + rho_s D / (max(cos theta_i, COS_MIN) max(cos theta_r, COS_MIN))
//   D = exp(-(hx^2 / sigma_x^2 + hy^2 / sigma_y^2) / hz^2)   (h in the lobe frame T, B, N)
// R = 0 where l.N <= 0 or v.N <= 0; COS_MIN = 0.05 (paper.py's grazing guard).

#define BTF_PAPER_COS_MIN 0.05

float paperDiffuse( const in vec3 l, const in vec3 v, const in vec3 N ) {
	float ci = dot( l, N );
	float co = dot( v, N );
	return ( ci > 0.0 && co > 0.0 ) ? ci : 0.0;
}

// Specular reflectance factor of one lobe. `spread` widens the lobe for an area light
// (docs/formats/lights.md, "How a renderer uses a light set"): sigma'^2 = sigma^2 +
// spread^2 / 2, and D is scaled by sigma_x sigma_y / (sigma_x' sigma_y') so the
// unnormalised lobe keeps its energy. spread = 0: the paper's point light.
// Framed form: the lobe frame (T, B, N) and co = v.N precomputed once per texel (btf_fetch).
vec3 paperSpecularFramed( const in vec3 l, const in vec3 v, const in vec3 T, const in vec3 B, const in vec3 N,
		const in float co, const in vec2 sigma, const in float spread, const in vec3 rho_s ) {
	float ci = dot( l, N );
	if ( ci <= 0.0 || co <= 0.0 ) return vec3( 0.0 );
	vec3 h = normalize( l + v );
	float hx = dot( h, T ), hy = dot( h, B ), hz = dot( h, N );
	if ( hz <= 0.0 ) return vec3( 0.0 );
	vec2 s2 = sigma * sigma + 0.5 * spread * spread;
	// exponent >= (hx^2 + hy^2) / (hz^2 max s2): past 30 the lobe is < 1e-13 of its peak
	if ( hx * hx + hy * hy > 30.0 * hz * hz * max( s2.x, s2.y ) ) return vec3( 0.0 );
	float energy = ( spread > 0.0 ) ? sigma.x * sigma.y * inversesqrt( s2.x * s2.y ) : 1.0;
	float E = ( hx * hx / s2.x + hy * hy / s2.y ) / ( hz * hz );
	return rho_s * ( energy * exp( - E ) / ( max( ci, BTF_PAPER_COS_MIN ) * max( co, BTF_PAPER_COS_MIN ) ) );
}

vec3 paperSpecular( const in vec3 l, const in vec3 v, const in vec3 N, const in float psi,
		const in vec2 sigma, const in float spread, const in vec3 rho_s ) {
	vec3 T, B;
	btfTangentFrame( N, psi, T, B );
	return paperSpecularFramed( l, v, T, B, N, dot( v, N ), sigma, spread, rho_s );
}
