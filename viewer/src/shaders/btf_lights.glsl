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

BtfPixelLights btfPixelLights( const in vec3 P, const in vec3 shadow ) {
	BtfPixelLights pl;
	pl.total = uLumStaticDyn;
	for ( int i = 0; i < BTF_MAX_FIRES; i ++ ) {
		if ( i >= uNumFires ) break;
		vec3 d = uFirePos[ i ] - P;
		float d2 = max( dot( d, d ), 1e-4 );
		float invd = inversesqrt( d2 );
		pl.fireDir[ i ] = d * invd;
		float s = ( i == 0 ) ? shadow.y : ( ( i == 1 ) ? shadow.z : 1.0 );
		vec3 E = uFireI[ i ] / d2;
		pl.fireE[ i ] = s * E;
		// A sphere of radius a at distance d is a uniform disk of angular radius asin(a/d);
		// its spread (lights.md: the disk's per-axis RMS angle) is asin(a/d) / 2.
		pl.fireSpread[ i ] = 0.5 * asin( min( uFireRadius[ i ] * invd, 1.0 ) );
		pl.fireSpec[ i ] = dot( E, BTF_LUMA );   // its luminance, until the total is known
		pl.total += pl.fireSpec[ i ];
	}
	for ( int i = 0; i < BTF_MAX_FIRES; i ++ ) {
		if ( i >= uNumFires ) break;
		pl.fireSpec[ i ] = btfCullWeight( pl.fireSpec[ i ], pl.total );
	}
	return pl;
}

// Radiance towards v (sample frame) from one level's texel.
vec3 btfLevelRadiance( const in BtfTexel tx, const in vec3 v, const in mat3 toSample,
		const in BtfPixelLights pl, const in vec3 shadow ) {
	BtfPrep pr = btfPrepare( tx, v );
	vec3 Ed = vec3( 0.0 );     // irradiance of the diffuse term (before the clamp)
	vec3 spec = vec3( 0.0 );   // sum of E R_specular
	for ( int i = 0; i < BTF_MAX_STATIC; i ++ ) {
		if ( i >= uNumStatic ) break;
		vec3 l = toSample * uStaticDir[ i ];
		if ( l.z <= 0.0 ) continue;  // below the cloth's macro surface: the cloth occludes it
		vec3 E = ( ( i == uBtfKeyLight ) ? shadow.x : 1.0 ) * uStaticE[ i ];
		Ed += E * max( dot( l, pr.n ), 0.0 );
		float w = btfCullWeight( dot( uStaticE[ i ], BTF_LUMA ), pl.total );
		if ( w > 0.0 ) spec += ( w * E ) * btfPrepSpecular( pr, l, v, uStaticSpread[ i ] );
	}
	for ( int i = 0; i < BTF_MAX_DYN; i ++ ) {
		if ( i >= uNumDyn ) break;
		vec3 l = toSample * uDynDir[ i ];
		if ( l.z <= 0.0 ) continue;
		Ed += uDynE[ i ] * max( dot( l, pr.n ), 0.0 );
		float w = btfCullWeight( dot( uDynE[ i ], BTF_LUMA ), pl.total );
		if ( w > 0.0 ) spec += ( w * uDynE[ i ] ) * btfPrepSpecular( pr, l, v, uDynSpread[ i ] );
	}
	for ( int i = 0; i < BTF_MAX_FIRES; i ++ ) {
		if ( i >= uNumFires ) break;
		vec3 l = toSample * pl.fireDir[ i ];
		if ( l.z <= 0.0 ) continue;
		Ed += pl.fireE[ i ] * max( dot( l, pr.n ), 0.0 );
		if ( pl.fireSpec[ i ] > 0.0 ) spec += ( pl.fireSpec[ i ] * pl.fireE[ i ] ) * btfPrepSpecular( pr, l, v, pl.fireSpread[ i ] );
	}
	// SH correction on the Toksvig-shortened diffuse normal; the total diffuse irradiance is
	// clamped at 0 (lights.md), and the diffuse term is 0 where the view is below n (the models).
	Ed += btfShIrradiance( transpose( toSample ) * pr.n );
	vec3 diffuse = pr.con > 0.0 ? pr.rho_d * max( Ed, vec3( 0.0 ) ) : vec3( 0.0 );
	return ( diffuse + spec ) / BTF_PI;
}
