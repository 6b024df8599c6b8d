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

// Radiance towards v (sample frame) from one level's texel at scene position P.
vec3 btfLevelRadiance( const in BtfTexel tx, const in vec3 v, const in mat3 toSample,
		const in vec3 P, const in vec3 shadow ) {
	BtfPrep pr = btfPrepare( tx, v );
	vec3 sum = vec3( 0.0 );
	for ( int i = 0; i < BTF_MAX_STATIC; i ++ ) {
		if ( i >= uNumStatic ) break;
		vec3 l = toSample * uStaticDir[ i ];
		if ( l.z <= 0.0 ) continue;  // below the cloth's macro surface: the cloth occludes it
		float s = ( i == uBtfKeyLight ) ? shadow.x : 1.0;
		sum += s * uStaticE[ i ] * btfPrepReflectance( pr, l, v, uStaticSpread[ i ] );
	}
	for ( int i = 0; i < BTF_MAX_DYN; i ++ ) {
		if ( i >= uNumDyn ) break;
		vec3 l = toSample * uDynDir[ i ];
		if ( l.z <= 0.0 ) continue;
		sum += uDynE[ i ] * btfPrepReflectance( pr, l, v, uDynSpread[ i ] );
	}
	for ( int i = 0; i < BTF_MAX_FIRES; i ++ ) {
		if ( i >= uNumFires ) break;
		vec3 d = uFirePos[ i ] - P;
		float d2 = max( dot( d, d ), 1e-4 );
		vec3 l = toSample * ( d * inversesqrt( d2 ) );
		if ( l.z <= 0.0 ) continue;
		float s = ( i == 0 ) ? shadow.y : ( ( i == 1 ) ? shadow.z : 1.0 );
		// A sphere of radius r at distance d subtends a cone of half-angle asin(r/d) ~ r/d
		// (small angle: r/d < 0.2 on the stage, error < 0.7 %); its spread (lights.md: the
		// per-axis RMS of a uniform disk of angular radius r) is that half-angle / 2.
		float spread = min( uFireRadius[ i ] * inversesqrt( d2 ), 1.0 ) * 0.5;
		sum += s * ( uFireI[ i ] / d2 ) * btfPrepReflectance( pr, l, v, spread );
	}
	// SH correction: diffuse only (lights.md), on the Toksvig-shortened diffuse normal.
	vec3 nScene = transpose( toSample ) * tx.n;
	sum += tx.rho_d * tx.t * max( btfShIrradiance( nScene ), vec3( 0.0 ) );
	return sum / BTF_PI;
}
