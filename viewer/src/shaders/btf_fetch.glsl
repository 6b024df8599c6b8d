// btf_fetch: one texel of one level of one material from the BTF atlas (docs/viewer.md,
// "BTF atlas"). Every level of every material lives in one RGBA16F 2D array texture:
// layer 0 = diffuse, 1 = normal, 2 = weights, 3 + 2k = lobe<k>_geom, 4 + 2k = lobe<k>_color
// (docs/formats/btf.md, section 2). uBtfRect[mat * BTF_MAX_LEVELS + level] = (x0, y0, w, h)
// of that level's rectangle in the atlas, in texels. Lobe parameters are never interpolated
// (interpolating them is the averaging the multi-resolution BTF avoids): btfFetch reads one
// texel, and the filtered path at the end of this chunk (btfFilteredRadiance) *evaluates*
// the 4 nearest texels of two levels and blends their radiance (issue 21, item 2).

uniform highp sampler2DArray uBtfAtlas;
uniform vec4 uBtfRect[ BTF_MAX_MATS * BTF_MAX_LEVELS ];
uniform float uBtfNumLevels[ BTF_MAX_MATS ];
uniform vec3 uBtfModel[ BTF_MAX_MATS ];   // (model id, shadowing, fresnel) per material

ivec2 btfTexelCoord( const in int mat, const in int level, const in vec2 uv ) {
	vec4 r = uBtfRect[ mat * BTF_MAX_LEVELS + level ];
	ivec2 size = ivec2( r.zw );
	// The swatch tiles: fract() wraps, and every level spans the same [0, 1) tile.
	ivec2 p = min( ivec2( floor( fract( uv ) * r.zw ) ), size - 1 );
	return ivec2( r.xy ) + p;
}

BtfTexel btfFetchAt( const in int mat, const in ivec2 p ) {
	BtfTexel tx;
	vec3 m = uBtfModel[ mat ];
	tx.model = int( m.x + 0.5 );
	tx.options = m.yz;
	vec4 d = texelFetch( uBtfAtlas, ivec3( p, 0 ), 0 );
	tx.rho_d = d.rgb;
	tx.t = d.a;
	tx.n = normalize( texelFetch( uBtfAtlas, ivec3( p, 1 ), 0 ).xyz );
	tx.weight = texelFetch( uBtfAtlas, ivec3( p, 2 ), 0 );
	for ( int k = 0; k < BTF_K; k ++ ) {
		tx.geom[ k ] = texelFetch( uBtfAtlas, ivec3( p, 3 + 2 * k ), 0 );
		tx.color[ k ] = texelFetch( uBtfAtlas, ivec3( p, 4 + 2 * k ), 0 );
	}
	return tx;
}

BtfTexel btfFetch( const in int mat, const in int level, const in vec2 uv ) {
	return btfFetchAt( mat, btfTexelCoord( mat, level, uv ) );
}

// Bilinear taps of uv at one level: the 4 texels around uv (texel centres at (i + 0.5) /
// size, wrapping: the swatch tiles) in atlas coordinates, and their weights.
void btfBilinearTaps( const in int mat, const in int level, const in vec2 uv, out ivec2 p0, out ivec2 p1,
		out ivec2 p2, out ivec2 p3, out vec4 w ) {
	vec4 r = uBtfRect[ mat * BTF_MAX_LEVELS + level ];
	vec2 st = fract( uv ) * r.zw - 0.5;
	vec2 i0 = floor( st );
	vec2 f = st - i0;
	vec2 a = mod( i0, r.zw );
	vec2 b = mod( i0 + 1.0, r.zw );
	ivec2 o = ivec2( r.xy );
	p0 = o + ivec2( a.x, a.y ); p1 = o + ivec2( b.x, a.y );
	p2 = o + ivec2( a.x, b.y ); p3 = o + ivec2( b.x, b.y );
	w = vec4( ( 1.0 - f.x ) * ( 1.0 - f.y ), f.x * ( 1.0 - f.y ), ( 1.0 - f.x ) * f.y, f.x * f.y );
}

// Reflectance factor R(l, v) of a texel: docs/formats/btf.md, "How a level is evaluated":
//   R = t * R_model(N = n, rho_d, rho_s = 0) + sum_{k: weight_k > 0} R_model(N_k, psi_k, sigma_k, rho_d = 0, rho_s_k)
// (rho_s already carries the slot's share: weight is not multiplied in).
// The texel's model: tx.model 0 = paper, 1 = beckmann (MODEL_ID of src/takigi/models);
// tx.options = (shadowing, fresnel) of beckmann's model_options.
BtfPrep btfPrepare( const in BtfTexel tx, const in vec3 v ) {
	BtfPrep p;
	p.rho_d = tx.rho_d * tx.t;
	p.n = tx.n;
	p.con = dot( v, tx.n );
	p.model = tx.model;
	p.options = tx.options;
	for ( int k = 0; k < BTF_K; k ++ ) {
		p.on[ k ] = tx.weight[ k ] > 0.0;
		vec3 Nk = normalize( vec3( tx.geom[ k ].xy, 1.0 ) );
		vec3 T, B;
		btfTangentFrame( Nk, tx.color[ k ].a, T, B );
		p.N[ k ] = Nk; p.T[ k ] = T; p.B[ k ] = B;
		p.co[ k ] = dot( v, Nk );
		p.sigma[ k ] = tx.geom[ k ].zw;
		p.rho_s[ k ] = tx.color[ k ].rgb;
		p.g1v[ k ] = ( tx.model == 1 && tx.options.x > 0.5 ) ? beckmannG1( vec3( dot( v, T ), dot( v, B ), p.co[ k ] ), p.sigma[ k ] ) : 1.0;
	}
	return p;
}

// Specular part of the reflectance factor R(l, v) of a texel: docs/formats/btf.md, "How a
// level is evaluated":
//   R = t * R_model(N = n, rho_d, rho_s = 0) + sum_{k: weight_k > 0} R_model(N_k, psi_k, sigma_k, rho_d = 0, rho_s_k)
// (rho_s already carries the slot's share: weight is not multiplied in). The diffuse term
// t rho_d (l . n) is summed over the lights in btf_lights (its total is clamped there).
vec3 btfPrepSpecular( const in BtfPrep p, const in vec3 l, const in vec3 v, const in float spread ) {
	vec3 R = vec3( 0.0 );
	for ( int k = 0; k < BTF_K; k ++ ) {
		if ( ! p.on[ k ] ) continue;
		// BTF_USE_PAPER / BTF_USE_BECKMANN: the models the atlas holds (btfMaterial.ts); a
		// model no material uses is compiled out.
#if defined( BTF_USE_PAPER ) && defined( BTF_USE_BECKMANN )
		if ( p.model == 0 ) R += paperSpecularFramed( l, v, p.T[ k ], p.B[ k ], p.N[ k ], p.co[ k ], p.sigma[ k ], spread, p.rho_s[ k ] );
		else R += beckmannSpecularFramed( l, v, p.T[ k ], p.B[ k ], p.N[ k ], p.co[ k ], p.g1v[ k ], p.sigma[ k ], spread, p.rho_s[ k ], p.options );
#elif defined( BTF_USE_PAPER )
		R += paperSpecularFramed( l, v, p.T[ k ], p.B[ k ], p.N[ k ], p.co[ k ], p.sigma[ k ], spread, p.rho_s[ k ] );
#else
		R += beckmannSpecularFramed( l, v, p.T[ k ], p.B[ k ], p.N[ k ], p.co[ k ], p.g1v[ k ], p.sigma[ k ], spread, p.rho_s[ k ], p.options );
#endif
	}
	return R;
}

// ---------------------------------------------------------------- filtered radiance
// Defined in btf_lights (included after this chunk).
vec3 btfLevelRadiance( const in BtfTexel tx, const in vec3 v, const in mat3 toSample, const in BtfPixelLights pl, const in vec3 shadow );
BtfPixelLights btfPixelLights( const in vec3 P, const in vec3 shadow );

vec3 btfTapRadiance( const in int mat, const in ivec2 p, const in vec3 v, const in mat3 toSample, const in BtfPixelLights pl,
		const in vec3 shadow, const in bool usePattern, const in vec3 pattern ) {
	BtfTexel tx = btfFetchAt( mat, p );
	if ( usePattern ) tx.rho_d = pattern;
	return btfLevelRadiance( tx, v, toSample, pl, shadow );
}

// Bilinear filtering of the *evaluated* radiance at one level: the 4 texels' lobes are each
// evaluated, then blended with the bilinear weights (taps of weight ~0 are skipped). A level
// 1 texel wide (or high) wraps the two taps of a row (column) onto one texel: their weights
// are merged and the texel is shaded once (the coarsest levels, what a distant costume uses).
vec3 btfBilinearRadiance( const in int mat, const in int level, const in vec2 uv, const in vec3 v,
		const in mat3 toSample, const in BtfPixelLights pl, const in vec3 shadow, const in bool usePattern, const in vec3 pattern ) {
	ivec2 p0, p1, p2, p3;
	vec4 w;
	btfBilinearTaps( mat, level, uv, p0, p1, p2, p3, w );
	if ( p1 == p0 ) { w.x += w.y; w.y = 0.0; w.z += w.w; w.w = 0.0; }
	if ( p2 == p0 ) { w.x += w.z; w.z = 0.0; w.y += w.w; w.w = 0.0; }
	vec4 on = step( vec4( 1e-3 ), w );
	vec3 L = vec3( 0.0 );
	if ( on.x > 0.0 ) L += w.x * btfTapRadiance( mat, p0, v, toSample, pl, shadow, usePattern, pattern );
	if ( on.y > 0.0 ) L += w.y * btfTapRadiance( mat, p1, v, toSample, pl, shadow, usePattern, pattern );
	if ( on.z > 0.0 ) L += w.z * btfTapRadiance( mat, p2, v, toSample, pl, shadow, usePattern, pattern );
	if ( on.w > 0.0 ) L += w.w * btfTapRadiance( mat, p3, v, toSample, pl, shadow, usePattern, pattern );
	return L / max( dot( w, on ), 1e-6 );
}

// Trilinear: bilinear radiance of levels floor(lod) and floor(lod) + 1 mixed by the lod's
// fraction (Williams 1983's trilinear mipmap, applied to the evaluated reflectance).
vec3 btfFilteredRadiance( const in int mat, const in float lod, const in float nLevels, const in vec2 uv,
		const in vec3 v, const in mat3 toSample, const in BtfPixelLights pl, const in vec3 shadow, const in bool usePattern,
		const in vec3 pattern ) {
	float l0 = floor( lod );
	float f = lod - l0;
	if ( l0 + 1.0 >= nLevels ) f = 0.0;
	vec3 L = vec3( 0.0 );
	if ( f < 0.999 ) L += ( 1.0 - f ) * btfBilinearRadiance( mat, int( l0 ), uv, v, toSample, pl, shadow, usePattern, pattern );
	if ( f > 0.001 ) L += f * btfBilinearRadiance( mat, int( l0 ) + 1, uv, v, toSample, pl, shadow, usePattern, pattern );
	return L / ( ( f < 0.999 ? 1.0 - f : 0.0 ) + ( f > 0.001 ? f : 0.0 ) );
}

// The unfiltered path (BTF_NEAREST): nearest texel, the two levels blended over the middle
// half of each level interval only.
vec3 btfNearestRadiance( const in int mat, const in float lod, const in float nLevels, const in vec2 uv,
		const in vec3 v, const in mat3 toSample, const in BtfPixelLights pl, const in vec3 shadow, const in bool usePattern,
		const in vec3 pattern ) {
	float l0 = floor( lod );
	float f = clamp( ( lod - l0 - 0.25 ) * 2.0, 0.0, 1.0 );
	if ( l0 + 1.0 >= nLevels ) f = 0.0;
	int la = f >= 1.0 ? int( l0 ) + 1 : int( l0 );
	vec3 L = btfTapRadiance( mat, btfTexelCoord( mat, la, uv ), v, toSample, pl, shadow, usePattern, pattern );
	if ( f > 0.0 && f < 1.0 )
		L = mix( L, btfTapRadiance( mat, btfTexelCoord( mat, int( l0 ) + 1, uv ), v, toSample, pl, shadow, usePattern, pattern ), f );
	return L;
}

// Radiance of the costume at scene point P towards v (sample frame): the fires' geometry
// once per pixel (btfPixelLights), then the filtered (or nearest) taps.
vec3 btfRadiance( const in int mat, const in float lod, const in float nLevels, const in vec2 uv,
		const in vec3 v, const in mat3 toSample, const in vec3 P, const in vec3 shadow, const in bool usePattern,
		const in vec3 pattern ) {
	BtfPixelLights pl = btfPixelLights( P, shadow );
#ifdef BTF_NEAREST
	return btfNearestRadiance( mat, lod, nLevels, uv, v, toSample, pl, shadow, usePattern, pattern );
#else
	return btfFilteredRadiance( mat, lod, nLevels, uv, v, toSample, pl, shadow, usePattern, pattern );
#endif
}
