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
vec3 btfTexelReflectance( const in BtfTexel tx, const in vec3 l, const in vec3 v, const in float spread ) {
	bool paper = tx.model == 0;
	float d = paper ? paperDiffuse( l, v, tx.n ) : beckmannDiffuse( l, v, tx.n );
	vec3 R = tx.rho_d * ( tx.t * d );
	for ( int k = 0; k < BTF_K; k ++ ) {
		if ( tx.weight[ k ] > 0.0 ) {
			vec3 Nk = normalize( vec3( tx.geom[ k ].xy, 1.0 ) );
			R += paper ? paperSpecular( l, v, Nk, tx.color[ k ].a, tx.geom[ k ].zw, spread, tx.color[ k ].rgb )
			           : beckmannSpecular( l, v, Nk, tx.color[ k ].a, tx.geom[ k ].zw, spread, tx.color[ k ].rgb, tx.options );
		}
	}
	return R;
}
