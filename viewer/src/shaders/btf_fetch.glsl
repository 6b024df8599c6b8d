// btf_fetch: one texel of one level of one material from the BTF atlas (docs/viewer.md,
// "BTF atlas"). Every level of every material lives in one RGBA16F 2D array texture:
// layer 0 = diffuse, 1 = normal, 2 = weights, 3 + 2k = lobe<k>_geom, 4 + 2k = lobe<k>_color
// (docs/formats/btf.md, section 2). uBtfRect[mat * BTF_MAX_LEVELS + level] = (x0, y0, w, h)
// of that level's rectangle in the atlas, in texels. Lobe parameters are never interpolated
// (interpolating them is the averaging the multi-resolution BTF avoids): btfFetch reads one
// texel, and the filtered path at the end of this chunk (btfFilteredRadiance) *evaluates*
// the 4 nearest texels of two levels and blends their radiance (issue 21, item 2).

uniform highp sampler2DArray uBtfAtlas;
uniform highp usampler2DArray uBtfPacked;   // the same values packed, 1 + K fetches per texel (btfPack.ts)
uniform vec4 uBtfRect[ BTF_MAX_MATS * BTF_MAX_LEVELS ];
uniform float uBtfNumLevels[ BTF_MAX_MATS ];
uniform vec3 uBtfModel[ BTF_MAX_MATS ];   // (model id, shadowing, fresnel) per material
uniform float uBtfLevelBlend;             // width of the level blend window (btfFilteredRadiance)


ivec2 btfTexelCoord( const in int mat, const in int level, const in vec2 uv ) {
	vec4 r = uBtfRect[ mat * BTF_MAX_LEVELS + level ];
	ivec2 size = ivec2( r.zw );
	// The swatch tiles: fract() wraps, and every level spans the same [0, 1) tile.
	ivec2 p = min( ivec2( floor( fract( uv ) * r.zw ) ), size - 1 );
	return ivec2( r.xy ) + p;
}

// The bilinear footprint of uv at one level has nx x ny distinct texels: 2 x 2, except that
// a level 1 texel wide (high) wraps both columns (rows) onto one texel, so it is shaded once
// (the coarsest levels, what a distant costume uses).
int btfLevelTaps( const in int mat, const in int level ) {
	vec4 r = uBtfRect[ mat * BTF_MAX_LEVELS + level ];
	return ( r.z < 1.5 ? 1 : 2 ) * ( r.w < 1.5 ? 1 : 2 );
}

// Tap c (0 .. btfLevelTaps - 1) of the bilinear footprint of uv at one level: its atlas
// coordinate p and bilinear weight w (texel centres at (i + 0.5) / size; the swatch tiles, so
// indices wrap). A merged (1-wide) axis has one tap of weight 1.
void btfBilinearCorner( const in int mat, const in int level, const in vec2 uv, const in int c, out ivec2 p,
		out float w ) {
	vec4 r = uBtfRect[ mat * BTF_MAX_LEVELS + level ];
	vec2 st = fract( uv ) * r.zw - 0.5;
	vec2 i0 = floor( st );
	vec2 f = st - i0;
	int nx = r.z < 1.5 ? 1 : 2;
	bvec2 hi = bvec2( nx == 2 && ( c & 1 ) != 0, ( nx == 2 ? c >> 1 : c ) != 0 );
	vec2 idx = mod( i0 + vec2( hi ), r.zw );
	vec2 wxy = vec2( hi.x ? f.x : 1.0 - f.x, hi.y ? f.y : 1.0 - f.y );
	if ( r.z < 1.5 ) wxy.x = 1.0;
	if ( r.w < 1.5 ) wxy.y = 1.0;
	p = ivec2( r.xy ) + ivec2( idx );
	w = wxy.x * wxy.y;
}

// Lobe slot k of texel p into `dst`: (slope_x, slope_y, sigma_x, sigma_y), (rho_s, psi)
// unpacked, the lobe frame built. An empty slot (sigma_x = -1, btfPack.ts) is prepared with
// safe values and adds exactly 0 (btfLobeFrom): no branch, which SwiftShader would run anyway.
#define BTF_FETCH_LOBE( k, dst ) { \
	uvec4 e = texelFetch( uBtfPacked, ivec3( p, 1 + k ), 0 ); \
	vec4 g = vec4( unpackHalf2x16( e.x ), unpackHalf2x16( e.y ) ); \
	vec4 c = vec4( unpackHalf2x16( e.z ), unpackHalf2x16( e.w ) ); \
	bool on = g.z >= 0.0; \
	dst = btfLobeFrom( normalize( vec3( on ? g.xy : vec2( 0.0 ), 1.0 ) ), on ? c.a : 0.0, on ? g.zw : vec2( 1.0 ), c.rgb, v, \
		model, on ); \
	}

// Radiance of one texel (atlas coordinate p) towards v (sample frame) at scene point P:
// docs/formats/btf.md, "How a level is evaluated",
//   R = t * R_model(N = n, rho_d, rho_s = 0) + sum_{k: weight_k > 0} R_model(N_k, psi_k, sigma_k, rho_d = 0, rho_s_k)
// (rho_s already carries the slot's share: weight is not multiplied in), summed over the
// lights in one pass (btf_lights: btfShade), the filled lobes prepared once per texel.
// `total` = btfLightTotal(P) (the specular cull's reference); usePattern: the pattern colour
// replaces rho_d. uBtfModel[mat] = (model: 0 paper, 1 beckmann; beckmann's shadowing, fresnel).
vec3 btfTexelRadiance( const in int mat, const in ivec2 p, const in vec3 v, const in mat3 toSample, const in vec3 P,
		const in float total, const in vec3 shadow, const in bool usePattern, const in vec3 pattern ) {
	vec3 m = uBtfModel[ mat ];
	int model = int( m.x + 0.5 );
	uvec4 q = texelFetch( uBtfPacked, ivec3( p, 0 ), 0 );
	vec4 d = vec4( unpackHalf2x16( q.x ), unpackHalf2x16( q.y ) );   // rho_d, t
	vec3 n = normalize( vec3( unpackHalf2x16( q.z ), unpackHalf2x16( q.w ).x ) );
#if BTF_ABLATE == 3
	// profiling (bench_viewer.py --profile): the fetches and unpacking only, no light sums
	vec3 L = d.rgb * d.a + n;
	for ( int k = 0; k < BTF_K; k ++ ) {
		uvec4 e = texelFetch( uBtfPacked, ivec3( p, 1 + k ), 0 );
		L += vec3( unpackHalf2x16( e.x ), unpackHalf2x16( e.y ).x ) + vec3( unpackHalf2x16( e.z ), unpackHalf2x16( e.w ).x );
	}
	return L * 1e-3;
#elif BTF_ABLATE == 4
	// profiling: the SH term only (no lights, no lobes)
	return ( usePattern ? pattern : d.rgb ) * d.a * max( btfShIrradiance( transpose( toSample ) * n ), vec3( 0.0 ) ) / BTF_PI;
#endif
	BtfLobes lobes;
#if BTF_LOBES_SHADED > 0   // profiling: BTF_ABLATE 1 = the diffuse term only (no lobe)
	BTF_FETCH_LOBE( 0, lobes.b0 )
#endif
#if BTF_LOBES_SHADED > 1
	BTF_FETCH_LOBE( 1, lobes.b1 )
#endif
#if BTF_LOBES_SHADED > 2
	BTF_FETCH_LOBE( 2, lobes.b2 )
#endif
#if BTF_LOBES_SHADED > 3
	BTF_FETCH_LOBE( 3, lobes.b3 )
#endif
	return btfShade( ( usePattern ? pattern : d.rgb ) * d.a, n, lobes, v, toSample, P, total, shadow, model, m.yz ) / BTF_PI;
}

// Bilinear + trilinear filtering of the *evaluated* radiance (Williams 1983's trilinear
// mipmap, applied to the reflectance, not to the lobe parameters): the 4 texels around uv of
// levels floor(lod) and floor(lod) + 1 are each shaded, and their radiance blended with
// weights (1 - f) w_bilinear and f w_bilinear, f = fract(lod) (narrowed by uBtfLevelBlend).
// Taps of weight <= 1e-3 are skipped. One loop with one call site of btfTexelRadiance (8
// inlined copies of the light loops would be 8x the code; docs/viewer.md "Shader cost").
vec3 btfFilteredRadiance( const in int mat, const in float lod, const in float nLevels, const in vec2 uv,
		const in vec3 v, const in mat3 toSample, const in vec3 P, const in float total, const in vec3 shadow, const in bool usePattern,
		const in vec3 pattern ) {
	float l0 = floor( lod );
	// the level blend over the middle uBtfLevelBlend of each level interval (1: Williams's
	// trilinear blend over all of it; 0.5, the default, blends over lod in [l + 0.25, l + 0.75]
	// and shades one level elsewhere: half the pixels shade 4 taps instead of 8; continuous in lod)
	float f = clamp( ( lod - l0 - 0.5 ) / max( uBtfLevelBlend, 1e-3 ) + 0.5, 0.0, 1.0 );
	if ( l0 + 1.0 >= nLevels ) f = 0.0;
	// The taps that carry weight, enumerated densely (level l0's, then level l0 + 1's), and a
	// loop that stops after the last: a SIMD lane that skips a tap (continue) still pays for
	// it while any lane of its group runs it (SwiftShader shades 2 x 2 pixels as one 4-wide
	// vector; GPUs run warps), a loop that ends does not.
	int n0 = f < 1.0 - 1e-3 ? btfLevelTaps( mat, int( l0 ) ) : 0;
	int n1 = f > 1e-3 ? btfLevelTaps( mat, int( l0 ) + 1 ) : 0;
	int n = n0 + n1;
	vec3 L = vec3( 0.0 );
	float wsum = 0.0;
	// do-while (n >= 1: f < 1 - 1e-3 or f > 1e-3 holds): under SwiftShader a loop's body is
	// emitted as straight-line code masked by the active lanes and the loop repeats while any
	// lane reached its back edge, so a `for` whose test sits at the top runs its body once more
	// with no lane active after the last tap (the test fails only in the next iteration); a
	// test at the bottom leaves after the last tap (docs/viewer.md "Shader cost").
	int j = 0;
	do {
		bool second = j >= n0;
		ivec2 p;
		float w;
		btfBilinearCorner( mat, int( l0 ) + ( second ? 1 : 0 ), uv, second ? j - n0 : j, p, w );
		w *= second ? f : 1.0 - f;
		if ( w <= 1e-3 ) continue;
		L += w * btfTexelRadiance( mat, p, v, toSample, P, total, shadow, usePattern, pattern );
		wsum += w;
#if BTF_ABLATE == 6
		btfTaps += 1.0;
#endif
	} while ( ++ j < n );
	return L / max( wsum, 1e-6 );
}

// The unfiltered path (BTF_NEAREST): nearest texel, the two levels blended over the middle
// half of each level interval only.
vec3 btfNearestRadiance( const in int mat, const in float lod, const in float nLevels, const in vec2 uv,
		const in vec3 v, const in mat3 toSample, const in vec3 P, const in float total, const in vec3 shadow, const in bool usePattern,
		const in vec3 pattern ) {
	float l0 = floor( lod );
	float f = clamp( ( lod - l0 - 0.25 ) * 2.0, 0.0, 1.0 );
	if ( l0 + 1.0 >= nLevels ) f = 0.0;
	vec3 L = vec3( 0.0 );
	for ( int j = f >= 1.0 ? 1 : 0; j < 2; j ++ ) {   // the levels of weight > 0 only (a loop that ends)
		if ( j == 1 && f <= 0.0 ) break;
		float wl = j == 0 ? 1.0 - f : f;
		L += wl * btfTexelRadiance( mat, btfTexelCoord( mat, int( l0 ) + j, uv ), v, toSample, P, total, shadow, usePattern, pattern );
	}
	return L;
}

// Radiance of the costume at scene point P towards v (sample frame): the fires' geometry
// the cull's total once per pixel (btfLightTotal), then the filtered (or nearest) taps.
vec3 btfRadiance( const in int mat, const in float lod, const in float nLevels, const in vec2 uv,
		const in vec3 v, const in mat3 toSample, const in vec3 P, const in vec3 shadow, const in bool usePattern,
		const in vec3 pattern ) {
	float total = btfLightTotal( P );
#if BTF_ABLATE == 5
	return btfTexelRadiance( mat, btfTexelCoord( mat, int( lod ), uv ), v, toSample, P, total, shadow, usePattern, pattern ) ;
#endif
#ifdef BTF_NEAREST
	return btfNearestRadiance( mat, lod, nLevels, uv, v, toSample, P, total, shadow, usePattern, pattern );
#else
	return btfFilteredRadiance( mat, lod, nLevels, uv, v, toSample, P, total, shadow, usePattern, pattern );
#endif
}
