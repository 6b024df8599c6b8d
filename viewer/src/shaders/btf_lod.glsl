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
