// btf_fetch: one texel of one level of one material from the BTF atlas (docs/viewer.md,
// "BTF atlas"). Every level of every material lives in one RGBA16F 2D array texture:
// layer 0 = diffuse, 1 = normal, 2 = weights, 3 + 2k = lobe<k>_geom, 4 + 2k = lobe<k>_color
// (docs/formats/btf.md, section 2). uBtfRect[mat * BTF_MAX_LEVELS + level] = (x0, y0, w, h)
// of that level's rectangle in the atlas, in texels. Nearest texel: lobe parameters are
// never interpolated (interpolating them is the averaging the multi-resolution BTF avoids).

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

BtfTexel btfFetch( const in int mat, const in int level, const in vec2 uv ) {
	ivec2 p = btfTexelCoord( mat, level, uv );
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

// Reflectance factor R(l, v) of a texel: docs/formats/btf.md, "How a level is evaluated":
//   R = t * R_model(N = n, rho_d, rho_s = 0) + sum_{k: weight_k > 0} R_model(N_k, psi_k, sigma_k, rho_d = 0, rho_s_k)
// (rho_s already carries the slot's share: weight is not multiplied in).
vec3 btfPrepReflectance( const in BtfPrep p, const in vec3 l, const in vec3 v, const in float spread ) {
	float ci = dot( l, p.n );
	vec3 R = ( ci > 0.0 && p.con > 0.0 ) ? p.rho_d * ci : vec3( 0.0 );   // both models' diffuse term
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
