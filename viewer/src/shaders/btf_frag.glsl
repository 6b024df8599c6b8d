// btf_frag: the costume's fragment shader (METHOD.md sections 4 and 6, eq. (2)-(4)):
// the mask picks the weave (material) and the pattern colour, the level comes from the
// screen-space derivatives of the BTF uv (btf_lod), the two nearest levels are shaded and
// blended, and three.js's shadow, fog, tone-mapping and colour-space chunks finish the pixel.

varying vec3 vBtfWorldPos;
varying vec3 vBtfWorldNormal;
varying vec2 vBtfUv;
varying vec3 vViewPosition;

#ifdef BTF_ANALYTIC
// materials.analytic (docs/formats/bundle.md): constant lobe, rho_d from the base colour map
uniform sampler2D uBaseMap;       // sRGB, decoded by three.js
uniform vec3 uBaseFactor;
uniform vec3 uAnalyticRhoS;
uniform vec3 uAnalyticLobe;       // sigma_x, sigma_y, psi (radians)
uniform vec3 uAnalyticModel;      // model id, shadowing, fresnel
#else
uniform sampler2D uMask;          // fabric_index.png: r * 255 = slot index
uniform sampler2D uPattern;       // pattern_color.png, sRGB (decoded by three.js)
uniform float uSlotMaterial[ BTF_MAX_MATS ];  // slot -> atlas material
uniform float uSlotPattern[ BTF_MAX_MATS ];   // slot diffuse: 1 = "pattern" replaces rho_d
uniform vec2 uBtfTileScale[ BTF_MAX_MATS ];   // slot btf_uv_scale: uv_btf = uv * scale
#endif
#ifdef TAKIGI_REFLECTION
#include <reflect_frag>
#endif

#include <common>
#include <packing>
#include <fog_pars_fragment>
#include <shadowmap_pars_fragment>
#include <logdepthbuf_pars_fragment>

#include <btf_common>
#include <model_paper>
#include <model_beckmann>
#ifndef BTF_ANALYTIC
#include <btf_fetch>
#else
BtfPrep btfPrepare( const in BtfTexel tx, const in vec3 v ) {
	BtfPrep p;
	p.rho_d = tx.rho_d; p.n = tx.n; p.con = dot( v, tx.n ); p.model = tx.model; p.options = tx.options;
	vec3 T, B;
	btfTangentFrame( vec3( 0.0, 0.0, 1.0 ), tx.color[ 0 ].a, T, B );
	p.on[ 0 ] = true; p.N[ 0 ] = vec3( 0.0, 0.0, 1.0 ); p.T[ 0 ] = T; p.B[ 0 ] = B; p.co[ 0 ] = v.z;
	p.sigma[ 0 ] = tx.geom[ 0 ].zw; p.rho_s[ 0 ] = tx.color[ 0 ].rgb;
	p.g1v[ 0 ] = ( tx.model == 1 && tx.options.x > 0.5 ) ? beckmannG1( vec3( dot( v, T ), dot( v, B ), v.z ), p.sigma[ 0 ] ) : 1.0;
	return p;
}
vec3 btfPrepSpecular( const in BtfPrep p, const in vec3 l, const in vec3 v, const in float spread ) {
	return p.model == 0 ? paperSpecularFramed( l, v, p.T[ 0 ], p.B[ 0 ], p.N[ 0 ], p.co[ 0 ], p.sigma[ 0 ], spread, p.rho_s[ 0 ] )
	                    : beckmannSpecularFramed( l, v, p.T[ 0 ], p.B[ 0 ], p.N[ 0 ], p.co[ 0 ], p.g1v[ 0 ], p.sigma[ 0 ], spread, p.rho_s[ 0 ], p.options );
}
#endif
#include <btf_lod>
#include <btf_lights>

void main() {
	#include <logdepthbuf_fragment>
#ifndef BTF_ANALYTIC
	int slot = int( clamp( floor( texture2D( uMask, vBtfUv ).r * 255.0 + 0.5 ), 0.0, float( BTF_MAX_MATS - 1 ) ) );
	int mat = int( uSlotMaterial[ slot ] + 0.5 );
	bool usePattern = uSlotPattern[ slot ] > 0.5;
	vec3 pattern = texture2D( uPattern, vBtfUv ).rgb;
	vec2 uvBtf = vBtfUv * uBtfTileScale[ slot ];
#endif

	// Texel frame (T = dP/du, B = dP/dv, N) from screen-space derivatives (Schueler 2013's
	// cotangent frame): follows the mesh's UV layout without a tangent attribute, skinned or not.
	vec3 N = normalize( vBtfWorldNormal ) * ( gl_FrontFacing ? 1.0 : -1.0 );
	vec3 dp1 = dFdx( vBtfWorldPos ), dp2 = dFdy( vBtfWorldPos );
	vec2 du1 = dFdx( vBtfUv ), du2 = dFdy( vBtfUv );
	vec3 dp2perp = cross( dp2, N ), dp1perp = cross( N, dp1 );
	vec3 T = dp2perp * du1.x + dp1perp * du2.x;
	vec3 B = dp2perp * du1.y + dp1perp * du2.y;
	T = normalize( T - dot( T, N ) * N + vec3( 1e-9 ) );
	B = cross( N, T ) * ( dot( cross( N, T ), B ) < 0.0 ? -1.0 : 1.0 );
	mat3 toSample = transpose( mat3( T, B, N ) );

	vec3 V = normalize( cameraPosition - vBtfWorldPos );
	vec3 v = toSample * V;
	v.z = max( v.z, 1e-3 );   // silhouettes: keep the view just above the cloth
	v = normalize( v );

	vec3 shadow = vec3( 1.0 );
	#if defined( USE_SHADOWMAP ) && NUM_DIR_LIGHT_SHADOWS > 0
		shadow.x = getShadow( directionalShadowMap[ 0 ], directionalLightShadows[ 0 ].shadowMapSize,
			directionalLightShadows[ 0 ].shadowIntensity, directionalLightShadows[ 0 ].shadowBias,
			directionalLightShadows[ 0 ].shadowRadius, vDirectionalShadowCoord[ 0 ] );
	#endif
	#if defined( USE_SHADOWMAP ) && NUM_SPOT_LIGHT_SHADOWS > 0
		shadow.y = getShadow( spotShadowMap[ 0 ], spotLightShadows[ 0 ].shadowMapSize,
			spotLightShadows[ 0 ].shadowIntensity, spotLightShadows[ 0 ].shadowBias,
			spotLightShadows[ 0 ].shadowRadius, vSpotLightCoord[ 0 ] );
	#endif
	#if defined( USE_SHADOWMAP ) && NUM_SPOT_LIGHT_SHADOWS > 1
		shadow.z = getShadow( spotShadowMap[ 1 ], spotLightShadows[ 1 ].shadowMapSize,
			spotLightShadows[ 1 ].shadowIntensity, spotLightShadows[ 1 ].shadowBias,
			spotLightShadows[ 1 ].shadowRadius, vSpotLightCoord[ 1 ] );
	#endif

#ifdef BTF_ANALYTIC
	BtfTexel tx;
	tx.rho_d = texture2D( uBaseMap, vBtfUv ).rgb * uBaseFactor;
	tx.t = 1.0;
	tx.n = vec3( 0.0, 0.0, 1.0 );
	tx.weight = vec4( 1.0, 0.0, 0.0, 0.0 );
	tx.geom[ 0 ] = vec4( 0.0, 0.0, uAnalyticLobe.xy );
	tx.color[ 0 ] = vec4( uAnalyticRhoS, uAnalyticLobe.z );
	tx.model = int( uAnalyticModel.x + 0.5 );
	tx.options = uAnalyticModel.yz;
	vec3 L = btfLevelRadiance( tx, v, toSample, btfPixelLights( vBtfWorldPos, shadow ), shadow );
#else
	// Level and blend: the 4 nearest texels of the two nearest levels are shaded and their
	// *radiance* mixed (bilinear + trilinear, btf_fetch; BTF_NEAREST: nearest texel); mixing
	// the lobe parameters instead would be the averaging the EM pyramid exists to avoid.
	vec4 r0 = uBtfRect[ mat * BTF_MAX_LEVELS ];
	float nLevels = uBtfNumLevels[ mat ];
	float lod = clamp( btfLod( uvBtf, r0.zw ), 0.0, nLevels - 1.0 );
	vec3 L = btfRadiance( mat, lod, nLevels, uvBtf, v, toSample, vBtfWorldPos, shadow, usePattern, pattern );   // btf_fetch
#endif
#ifdef TAKIGI_REFLECTION
	L += takigiFloorReflection();
#endif

	gl_FragColor = vec4( L, 1.0 );
	#include <tonemapping_fragment>
	#include <colorspace_fragment>
	#include <fog_fragment>
}
