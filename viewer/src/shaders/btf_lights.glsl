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
	float w = clamp( lum / max( uBtfCull * total, 1e-30 ) - 1.0, 0.0, 1.0 );
	return uBtfCull > 0.0 ? w : 1.0;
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

// A lobe of normal N, tangent angle psi, sigma and rho_s prepared for view v; `on` false: an
// empty slot (it then adds exactly 0).
BtfLobe btfLobeFrom( const in vec3 N, const in float psi, const in vec2 sigma, const in vec3 rho_s, const in vec3 v,
		const in int model, const in bool on ) {
	BtfLobe b;
	b.N = N;
	btfTangentFrame( N, psi, b.T, b.B );
	b.co = dot( v, N );
	b.vtb = vec2( dot( v, b.T ), dot( v, b.B ) );
	b.sigma2 = sigma * sigma;
#if defined( BTF_USE_PAPER ) && defined( BTF_USE_BECKMANN )
	float kv = model == 0 ? paperViewFactor( b.co, sigma ) : beckmannViewFactor( b.co );
#elif defined( BTF_USE_PAPER )
	float kv = paperViewFactor( b.co, sigma );
#else
	float kv = beckmannViewFactor( b.co );
#endif
	b.kv = ( on && b.co > 0.0 ) ? kv : 0.0;
	b.rho_s = on ? rho_s : vec3( 0.0 );
	return b;
}

// Specular reflectance factor of one lobe for light l (sample frame), h = normalize(l + v),
// s2h = spread^2 / 2 of the light, options = (shadowing, fresnel, (1 - l.h)^5). Both models in one form (model_paper,
// model_beckmann):
//   R = F exp(-x) kv m(l) / sqrt(s2x s2y),  x = (hx^2 / s2x + hy^2 / s2y) / hz^2,  s2 = sigma^2 + s2h,
// 0 where l.N <= 0 or h.N <= 0 (v.N <= 0: kv = 0). No early-out: under SwiftShader a branch
// costs both sides, so the arithmetic is cheaper than the test (docs/viewer.md "Shader cost").
vec3 btfLobeSpecular( const in BtfLobe b, const in vec3 l, const in vec3 v, const in vec3 h, const in float s2h,
		const in int model, const in vec3 options ) {
	float ci = dot( l, b.N );
	float hx = dot( h, b.T ), hy = dot( h, b.B ), hz = dot( h, b.N );
	vec2 s2 = b.sigma2 + s2h;
	float hz2 = max( hz * hz, 1e-8 );   // hz < 1e-4: exp(-x) underflows to 0 first; hz2^2 stays a normal float
	float x = ( hx * hx / s2.x + hy * hy / s2.y ) / hz2;
	float f = exp( - x ) * inversesqrt( s2.x * s2.y ) * b.kv;
	// BTF_USE_PAPER / BTF_USE_BECKMANN: the models the atlas holds (btfMaterial.ts); a
	// model no material uses is compiled out.
#if defined( BTF_USE_PAPER ) && defined( BTF_USE_BECKMANN )
	float m = model == 0 ? paperLightFactor( ci ) : beckmannLightFactor( l, b.T, b.B, ci, b.vtb, b.co, hz2, s2, options );
#elif defined( BTF_USE_PAPER )
	float m = paperLightFactor( ci );
#else
	float m = beckmannLightFactor( l, b.T, b.B, ci, b.vtb, b.co, hz2, s2, options );
#endif
	f *= ( ci > 0.0 && hz > 0.0 ) ? m : 0.0;
	vec3 F = b.rho_s;
#if defined( BTF_USE_BECKMANN ) && defined( BTF_ANY_FRESNEL )
	// Schlick (beckmann's fresnel option): rho_s + (1 - rho_s)(1 - l.h)^5; an empty slot has kv = 0
	F = ( model == 1 && options.y > 0.5 ) ? F + ( 1.0 - F ) * options.z : F;
#endif
	return F * f;
}

// The lobes of one texel, prepared for the view (btfLobeFrom); an empty slot adds 0.
// Separate members, no array (docs/viewer.md "Shader cost").
struct BtfLobes {
	BtfLobe b0;
	BtfLobe b1;
	BtfLobe b2;
	BtfLobe b3;
};

// sum_k R_k(l, v) over the lobes for one light of spread `spread` (its angular spread): the
// half vector, l.h and the spread's s2h are shared by the lobes.
vec3 btfLobesSpecular( const in BtfLobes s, const in vec3 l, const in vec3 v, const in float spread, const in int model,
		const in vec2 options ) {
	vec3 hv = l + v;
	vec3 h = hv * inversesqrt( max( dot( hv, hv ), 1e-20 ) );   // l = -v: h = 0, the lobes' h.N > 0 test gives 0
	float s2h = 0.5 * spread * spread;
	// options.z: Schlick's (1 - l.h)^5, shared by the lobes
	vec3 o = vec3( options, 0.0 );
#if defined( BTF_USE_BECKMANN ) && defined( BTF_ANY_FRESNEL )
	o.z = pow( 1.0 - clamp( dot( l, h ), 0.0, 1.0 ), 5.0 );
#endif
	vec3 r = vec3( 0.0 );
#if BTF_LOBES_SHADED > 0
	r += btfLobeSpecular( s.b0, l, v, h, s2h, model, o );
#endif
#if BTF_LOBES_SHADED > 1
	r += btfLobeSpecular( s.b1, l, v, h, s2h, model, o );
#endif
#if BTF_LOBES_SHADED > 2
	r += btfLobeSpecular( s.b2, l, v, h, s2h, model, o );
#endif
#if BTF_LOBES_SHADED > 3
	r += btfLobeSpecular( s.b3, l, v, h, s2h, model, o );
#endif
	return r;
}

// Radiance factor sum of one texel over every light, times pi (the caller divides):
//   rho_dt max(0, E_d(n) + E_sh(n))  [0 where v.n <= 0]  +  sum_l w_l E_l sum_k R_k(l, v)
// E_d(n) = sum_l E_l max(0, n . l) (lights.md: the diffuse irradiance, lights plus the SH
// correction, clamped at 0 as a whole); w_l the specular cull weight (btfCullWeight of the
// light's luminance against `total`); shadow factors on both terms. Lights below the cloth's
// macro surface (l.z <= 0) are occluded by the cloth.
// One loop over all the lights, static, dynamic and fires in that order (light i picks its
// parameters from its own arrays by selects): under SwiftShader a loop runs its body at least
// once even when it has no light, so three loops cost three iterations more than the lights;
// one pass serves the diffuse term and every lobe (a light's direction in the sample frame,
// irradiance, cull weight, distance and spread computed once per texel, not once per term).
vec3 btfShade( const in vec3 rho_dt, const in vec3 n, const in BtfLobes lobes, const in vec3 v, const in mat3 toSample,
		const in vec3 P, const in float total, const in vec3 shadow, const in int model, const in vec2 options ) {
	vec3 Ed = vec3( 0.0 );
	vec3 spec = vec3( 0.0 );
	int nS = uNumStatic;
	int nSD = nS + uNumDyn;
	int nAll = min( nSD + uNumFires, BTF_MAX_STATIC + BTF_MAX_DYN + BTF_MAX_FIRES );
	// do-while with the test at the bottom (btfFilteredRadiance: a `for` runs its body once
	// more, masked, after the last light); with no light at all the one pass adds 0 (on).
	int i = 0;
	do {
		bool on = i < nAll;
		bool isStatic = i < nS;
		bool isFire = i >= nSD;
		int iS = min( i, BTF_MAX_STATIC - 1 );
		int iD = clamp( i - nS, 0, BTF_MAX_DYN - 1 );
		int iF = clamp( i - nSD, 0, BTF_MAX_FIRES - 1 );
		vec3 d = uFirePos[ iF ] - P;
		float d2 = max( dot( d, d ), 1e-4 );
		float invd = inversesqrt( d2 );
		vec3 dir = isFire ? d * invd : ( isStatic ? uStaticDir[ iS ] : uDynDir[ iD ] );
		vec3 E = isFire ? uFireI[ iF ] / d2 : ( isStatic ? uStaticE[ iS ] : uDynE[ iD ] );
		// A sphere of radius a at distance d is a uniform disk of angular radius asin(a/d);
		// its spread (lights.md: the disk's per-axis RMS angle) is asin(a/d) / 2.
		float spread = isFire ? 0.5 * asin( min( uFireRadius[ iF ] * invd, 1.0 ) )
			: ( isStatic ? uStaticSpread[ iS ] : uDynSpread[ iD ] );
		float sh = isFire ? btfFireShadow( iF, shadow ) : ( ( isStatic && i == uBtfKeyLight ) ? shadow.x : 1.0 );
		vec3 l = toSample * dir;
		vec3 Es = ( on && l.z > 0.0 ? sh : 0.0 ) * E;
		Ed += Es * max( dot( l, n ), 0.0 );
		float w = btfCullWeight( dot( E, BTF_LUMA ), total );
		spec += w * Es * btfLobesSpecular( lobes, l, v, spread, model, options );
	} while ( ++ i < nAll );
	vec3 diffuse = rho_dt * max( Ed + btfShIrradiance( transpose( toSample ) * n ), vec3( 0.0 ) );
	return ( dot( v, n ) > 0.0 ? diffuse : vec3( 0.0 ) ) + spec;
}
