// btf_lod: the BTF level from screen-space UV derivatives (METHOD.md section 6, "the mip
// level and UV are chosen from the difference of UV coordinates between neighbouring
// pixels"). lambda = log2(rho) with rho the larger footprint length in level-0 texels,
// the OpenGL ES 3.0 spec's scale factor (section 3.8.10, eq. 3.21, its max-of-lengths form).
// uBtfForceLevel >= 0 replaces lambda (parity tests, the panel's "level" override).

uniform float uBtfForceLevel;
uniform float uBtfLodBias;

float btfLod( const in vec2 uvBtf, const in vec2 size0 ) {
	if ( uBtfForceLevel >= 0.0 ) return uBtfForceLevel;
	vec2 dx = dFdx( uvBtf ) * size0;
	vec2 dy = dFdy( uvBtf ) * size0;
	float rho2 = max( dot( dx, dx ), dot( dy, dy ) );
	return 0.5 * log2( max( rho2, 1e-20 ) ) + uBtfLodBias;
}

#ifndef BTF_ANALYTIC   // (uBtfRect: btf_fetch)
// The continuous level index of footprint lambda (level-0 texels, log2) for material `mat`:
// level l's texel is s_l = sqrt((w_0 / w_l)(h_0 / h_l)) level-0 texels (its real size: a
// 40-texel tile's levels are 20, 10, 5, 3, 2, 1 texels, so s_5 = 20, not 2^5), and the index
// is l + (lambda - log2 s_l) / (log2 s_{l+1} - log2 s_l) between them, clamped to the
// pyramid. For a power-of-two pyramid it is lambda itself. A forced level (uBtfForceLevel)
// is returned as it is.
float btfLevelOf( const in int mat, const in float lambda, const in float nLevels ) {
	if ( uBtfForceLevel >= 0.0 ) return clamp( lambda, 0.0, nLevels - 1.0 );
	vec4 r0 = uBtfRect[ mat * BTF_MAX_LEVELS ];
	float prev = 0.0;
	for ( int l = 1; l < BTF_MAX_LEVELS; l ++ ) {
		if ( float( l ) >= nLevels ) break;
		vec4 r = uBtfRect[ mat * BTF_MAX_LEVELS + l ];
		float a = 0.5 * log2( ( r0.z / r.z ) * ( r0.w / r.w ) );
		if ( lambda < a ) return float( l - 1 ) + clamp( ( lambda - prev ) / max( a - prev, 1e-3 ), 0.0, 1.0 );
		prev = a;
	}
	return nLevels - 1.0;
}
#endif
