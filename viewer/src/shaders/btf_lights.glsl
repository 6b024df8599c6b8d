// btf_lights: the light sums of the paper's eq. (2)-(4) (METHOD.md section 6) in
// docs/conventions.md's units: L_o = (1/pi) sum_l E_l R(omega_l, omega_o), for
//   static  lights (panorama or sky light set, docs/formats/lights.md section 1/2),
//   dynamic lights (the 20-frame bonfire lighting panorama, section 3 "panorama_frames";
//                   the viewer writes this frame's irradiances into uDynE),
//   fires   (near-field sphere lights, E = I s(t) / d^2, section 3).
// Directions are in the scene frame here; `toSample` (rows T, B, N of the texel frame)
// brings them into the sample frame the models work in.
// Shadow factors: light uBtfKeyLight of the static set takes shadow.x; fires 0 and 1 take
// shadow.y and shadow.z (docs/viewer.md, "Shadows").
//
// Diffuse (lights.md "How a renderer uses a light set", binding): E_d(n) = sum_l E_l
// max(0, n . l) + E_sh(n), clamped at 0 as a whole, times rho_d t.
// Specular culling (docs/viewer.md "Shader cost"): a light whose luminance irradiance at
// normal incidence is below uBtfCull of the pixel's total (all lights, normal incidence)
// keeps its diffuse term and drops its lobes; between uBtfCull and 2 uBtfCull the lobes fade
// in linearly, so nothing pops when the fires flicker. uBtfCull = 0 shades every lobe.

uniform vec3 uStaticDir[ BTF_MAX_STATIC ];
uniform vec3 uStaticE[ BTF_MAX_STATIC ];
uniform float uStaticSpread[ BTF_MAX_STATIC ];
uniform int uNumStatic;
uniform int uBtfKeyLight;
uniform vec3 uStaticSH[ 9 ];      // radiance SH of "panorama minus lights", three.js order

uniform vec3 uDynDir[ BTF_MAX_DYN ];
uniform vec3 uDynE[ BTF_MAX_DYN ];
uniform float uDynSpread[ BTF_MAX_DYN ];
uniform int uNumDyn;

uniform vec3 uFirePos[ BTF_MAX_FIRES ];
uniform vec3 uFireI[ BTF_MAX_FIRES ];   // radiant intensity times the flicker s(t), W/sr
uniform float uFireRadius[ BTF_MAX_FIRES ];
uniform int uNumFires;

uniform float uBtfCull;          // specular cull fraction (0 = off)
uniform float uLumStaticDyn;     // sum of the luminances of uStaticE and uDynE (LightRig)

const vec3 BTF_LUMA = vec3( 0.2126, 0.7152, 0.0722 );   // Rec.709 Y

// Irradiance of the SH correction at normal n: Ramamoorthi & Hanrahan (2001) eq. 13, the
// same constants as three.js's shGetIrradianceAt (lights.md: binding).
vec3 btfShIrradiance( const in vec3 n ) {
	float x = n.x, y = n.y, z = n.z;
	vec3 r = uStaticSH[ 0 ] * 0.886227;
	r += uStaticSH[ 1 ] * 2.0 * 0.511664 * y;
	r += uStaticSH[ 2 ] * 2.0 * 0.511664 * z;
	r += uStaticSH[ 3 ] * 2.0 * 0.511664 * x;
	r += uStaticSH[ 4 ] * 2.0 * 0.429043 * x * y;
	r += uStaticSH[ 5 ] * 2.0 * 0.429043 * y * z;
	r += uStaticSH[ 6 ] * ( 0.743125 * z * z - 0.247708 );
	r += uStaticSH[ 7 ] * 2.0 * 0.429043 * x * z;
	r += uStaticSH[ 8 ] * 0.429043 * ( x * x - y * y );
	return r;
}

// Specular weight of a light of luminance irradiance `lum` in a pixel whose lights total `total`.
float btfCullWeight( const in float lum, const in float total ) {
	if ( uBtfCull <= 0.0 ) return 1.0;
	return clamp( lum / ( uBtfCull * max( total, 1e-30 ) ) - 1.0, 0.0, 1.0 );
}

// Luminance of every light's irradiance at normal incidence at scene point P: the cull's total.
float btfLightTotal( const in vec3 P ) {
	float total = uLumStaticDyn;
	for ( int i = 0; i < BTF_MAX_FIRES; i ++ ) {
		if ( i >= uNumFires ) break;
		vec3 d = uFirePos[ i ] - P;
		total += dot( uFireI[ i ], BTF_LUMA ) / max( dot( d, d ), 1e-4 );
	}
	return total;
}

float btfFireShadow( const in int i, const in vec3 shadow ) {
	return ( i == 0 ) ? shadow.y : ( ( i == 1 ) ? shadow.z : 1.0 );
}

// A lobe of normal N, tangent angle psi, sigma and rho_s prepared for view v.
BtfLobe btfLobeFrom( const in vec3 N, const in float psi, const in vec2 sigma, const in vec3 rho_s, const in vec3 v,
		const in int model, const in vec2 options ) {
	BtfLobe b;
	b.N = N;
	btfTangentFrame( N, psi, b.T, b.B );
	b.co = dot( v, N );
	b.sigma = sigma;
	b.rho_s = rho_s;
#ifdef BTF_ANY_SHADOWING
	b.g1v = ( model == 1 && options.x > 0.5 ) ? beckmannG1( vec3( dot( v, b.T ), dot( v, b.B ), b.co ), sigma ) : 1.0;
#else
	b.g1v = 1.0;
#endif
	return b;
}

// Specular reflectance factor of one lobe for light l (sample frame) of spread `spread`.
vec3 btfLobeSpecular( const in BtfLobe b, const in vec3 l, const in vec3 v, const in float spread, const in int model,
		const in vec2 options ) {
	// BTF_USE_PAPER / BTF_USE_BECKMANN: the models the atlas holds (btfMaterial.ts); a
	// model no material uses is compiled out.
#if defined( BTF_USE_PAPER ) && defined( BTF_USE_BECKMANN )
	if ( model == 0 ) return paperSpecularFramed( l, v, b.T, b.B, b.N, b.co, b.sigma, spread, b.rho_s );
	return beckmannSpecularFramed( l, v, b.T, b.B, b.N, b.co, b.g1v, b.sigma, spread, b.rho_s, options );
#elif defined( BTF_USE_PAPER )
	return paperSpecularFramed( l, v, b.T, b.B, b.N, b.co, b.sigma, spread, b.rho_s );
#else
	return beckmannSpecularFramed( l, v, b.T, b.B, b.N, b.co, b.g1v, b.sigma, spread, b.rho_s, options );
#endif
}

// The lobes of one texel, prepared for the view (btfLobeFrom); `on` marks the filled slots.
// Separate members, no array (docs/viewer.md "Shader cost").
struct BtfLobes {
	BtfLobe b0;
	BtfLobe b1;
	BtfLobe b2;
	BtfLobe b3;
	bvec4 on;
};

// sum_k R_k(l, v) over the filled lobes for one light (spread: its angular spread).
vec3 btfLobesSpecular( const in BtfLobes s, const in vec3 l, const in vec3 v, const in float spread, const in int model,
		const in vec2 options ) {
	vec3 r = vec3( 0.0 );
	if ( s.on.x ) r += btfLobeSpecular( s.b0, l, v, spread, model, options );
#if BTF_LOBES_SHADED > 1
	if ( s.on.y ) r += btfLobeSpecular( s.b1, l, v, spread, model, options );
#endif
#if BTF_LOBES_SHADED > 2
	if ( s.on.z ) r += btfLobeSpecular( s.b2, l, v, spread, model, options );
#endif
#if BTF_LOBES_SHADED > 3
	if ( s.on.w ) r += btfLobeSpecular( s.b3, l, v, spread, model, options );
#endif
	return r;
}

// Radiance factor sum of one texel over every light, times pi (the caller divides):
//   rho_dt max(0, E_d(n) + E_sh(n))  [0 where v.n <= 0]  +  sum_l w_l E_l sum_k R_k(l, v)
// E_d(n) = sum_l E_l max(0, n . l) (lights.md: the diffuse irradiance, lights plus the SH
// correction, clamped at 0 as a whole); w_l the specular cull weight (btfCullWeight of the
// light's luminance against `total`); shadow factors on both terms. Lights below the cloth's
// macro surface (l.z <= 0) are occluded by the cloth. One pass over the lights serves the
// diffuse term and every lobe: a light's direction in the sample frame, its irradiance, cull
// weight and (fires) distance and spread are computed once per texel, not once per term.
vec3 btfShade( const in vec3 rho_dt, const in vec3 n, const in BtfLobes lobes, const in vec3 v, const in mat3 toSample,
		const in vec3 P, const in float total, const in vec3 shadow, const in int model, const in vec2 options ) {
	vec3 Ed = vec3( 0.0 );
	vec3 spec = vec3( 0.0 );
	for ( int i = 0; i < BTF_MAX_STATIC; i ++ ) {
		if ( i >= uNumStatic ) break;
		vec3 l = toSample * uStaticDir[ i ];
		if ( l.z <= 0.0 ) continue;
		vec3 E = ( ( i == uBtfKeyLight ) ? shadow.x : 1.0 ) * uStaticE[ i ];
		Ed += E * max( dot( l, n ), 0.0 );
		float w = btfCullWeight( dot( uStaticE[ i ], BTF_LUMA ), total );
		if ( w > 0.0 ) spec += w * E * btfLobesSpecular( lobes, l, v, uStaticSpread[ i ], model, options );
	}
	for ( int i = 0; i < BTF_MAX_DYN; i ++ ) {
		if ( i >= uNumDyn ) break;
		vec3 l = toSample * uDynDir[ i ];
		if ( l.z <= 0.0 ) continue;
		Ed += uDynE[ i ] * max( dot( l, n ), 0.0 );
		float w = btfCullWeight( dot( uDynE[ i ], BTF_LUMA ), total );
		if ( w > 0.0 ) spec += w * uDynE[ i ] * btfLobesSpecular( lobes, l, v, uDynSpread[ i ], model, options );
	}
	for ( int i = 0; i < BTF_MAX_FIRES; i ++ ) {
		if ( i >= uNumFires ) break;
		vec3 d = uFirePos[ i ] - P;
		float d2 = max( dot( d, d ), 1e-4 );
		float invd = inversesqrt( d2 );
		vec3 l = toSample * ( d * invd );
		if ( l.z <= 0.0 ) continue;
		vec3 E = uFireI[ i ] / d2;
		vec3 Es = btfFireShadow( i, shadow ) * E;
		Ed += Es * max( dot( l, n ), 0.0 );
		float w = btfCullWeight( dot( E, BTF_LUMA ), total );
		if ( w <= 0.0 ) continue;
		// A sphere of radius a at distance d is a uniform disk of angular radius asin(a/d);
		// its spread (lights.md: the disk's per-axis RMS angle) is asin(a/d) / 2.
		float spread = 0.5 * asin( min( uFireRadius[ i ] * invd, 1.0 ) );
		spec += w * Es * btfLobesSpecular( lobes, l, v, spread, model, options );
	}
	vec3 diffuse = vec3( 0.0 );
	if ( dot( v, n ) > 0.0 ) diffuse = rho_dt * max( Ed + btfShIrradiance( transpose( toSample ) * n ), vec3( 0.0 ) );
	return diffuse + spec;
}
