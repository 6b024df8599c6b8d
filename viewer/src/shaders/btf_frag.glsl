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
#include <btf_lights>
#ifndef BTF_ANALYTIC
#include <btf_fetch>
#endif
#include <btf_lod>

void main() {
	#include <logdepthbuf_fragment>
#ifndef BTF_ANALYTIC
	int slot = int( clamp( floor( texture2D( uMask, vBtfUv ).r * 255.0 + 0.5 ), 0.0, float( BTF_MAX_MATS - 1 ) ) );
	int mat = int( uSlotMaterial[ slot ] + 0.5 );
	bool usePattern = uSlotPattern[ slot ] > 0.5;
	vec3 pattern = texture2D( uPattern, vBtfUv ).rgb;
	vec2 uvBtf = vBtfUv * uBtfTileScale[ slot ];
#endif

	// Texel frame (T = dP/du, B = dP/dv, N) from screen-space derivatives: P and uv are linear
	// on the triangle, so [dp1 dp2] = [T B] [du1 du2] (Schueler, ShaderX5 2006); follows the
	// mesh's UV layout without a tangent attribute, skinned or live cloth. Not the cotangent
	// (gradient of u, normal to the warp): the cloth shears, and the lobes follow the weft
	// itself (docs/cloth.md, "BTF frames"; takigi.cloth.frames.shader_tangents).
	vec3 N = normalize( vBtfWorldNormal ) * ( gl_FrontFacing ? 1.0 : -1.0 );
	vec3 dp1 = dFdx( vBtfWorldPos ), dp2 = dFdy( vBtfWorldPos );
	vec2 du1 = dFdx( vBtfUv ), du2 = dFdy( vBtfUv );
	float uvSign = du1.x * du2.y - du2.x * du1.y < 0.0 ? -1.0 : 1.0;
	vec3 T = ( dp1 * du2.y - dp2 * du1.y ) * uvSign;
	vec3 B = ( dp2 * du1.x - dp1 * du2.x ) * uvSign;
	T = normalize( T - dot( T, N ) * N + vec3( 1e-9 ) );
	B = cross( N, T ) * ( dot( cross( N, T ), B ) < 0.0 ? -1.0 : 1.0 );
	mat3 toSample = transpose( mat3( T, B, N ) );

	vec3 V = normalize( cameraPosition - vBtfWorldPos );
	vec3 v = toSample * V;
	v.z = max( v.z, 1e-3 );   // silhouettes: keep the view just above the cloth
	v = normalize( v );

	vec3 shadow = vec3( 1.0 );
	#if defined( USE_SHADOWMAP ) && NUM_DIR_LIGHT_SHADOWS > 0
		// the key sky light's shadow, unless the key was folded into the SH (lightCull.ts)
		if ( uBtfKeyLight >= 0 ) shadow.x = getShadow( directionalShadowMap[ 0 ], directionalLightShadows[ 0 ].shadowMapSize,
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
	// one constant lobe on the macro normal, rho_d from the base colour map
	int model = int( uAnalyticModel.x + 0.5 );
	vec3 nA = vec3( 0.0, 0.0, 1.0 );
	BtfLobes lobes;
	lobes.b0 = btfLobeFrom( nA, uAnalyticLobe.z, uAnalyticLobe.xy, uAnalyticRhoS, v, model, true );
	vec3 rhoA = texture2D( uBaseMap, vBtfUv ).rgb * uBaseFactor;
	vec3 L = btfShade( rhoA, nA, lobes, v, toSample, vBtfWorldPos, btfLightTotal( vBtfWorldPos ), shadow, model,
		uAnalyticModel.yz ) / BTF_PI;
#else
	// Level and blend: the 4 nearest texels of the two nearest levels are shaded and their
	// *radiance* mixed (bilinear + trilinear, btf_fetch; BTF_NEAREST: nearest texel); mixing
	// the lobe parameters instead would be the averaging the EM pyramid exists to avoid.
	vec4 r0 = uBtfRect[ mat * BTF_MAX_LEVELS ];
	float nLevels = uBtfNumLevels[ mat ];
	float lod = btfLevelOf( mat, btfLod( uvBtf, r0.zw ), nLevels );   // the level by the levels' real texel sizes
	vec3 L = btfRadiance( mat, lod, nLevels, uvBtf, v, toSample, vBtfWorldPos, shadow, usePattern, pattern );   // btf_fetch
#endif
#ifdef TAKIGI_REFLECTION
	L += takigiFloorReflection();
#endif

	gl_FragColor = vec4( L, 1.0 );
	#include <tonemapping_fragment>
	#include <colorspace_fragment>
	#include <fog_fragment>
#ifndef BTF_ANALYTIC
#if BTF_ABLATE == 6
	gl_FragColor = vec4( btfTaps / 8.0, lod / 8.0, 0.0, 1.0 );   // profiling: taps shaded, level
#endif
#endif
}
