// pcss: percentage-closer soft shadows (Fernando 2005, "Percentage-Closer Soft Shadows",
// SIGGRAPH sketch; METHOD.md section 7), replacing three.js's BasicShadowMap getShadow for
// every material (src/shadows.ts patches ShaderChunk.shadowmap_pars_fragment).
// 1. blocker search: mean depth of the shadow-map texels nearer than the receiver;
// 2. penumbra width from the similar triangles of light, blocker and receiver;
// 3. PCF over that width (Vogel disk, rotated per pixel by interleaved gradient noise).
// `shadowRadius` carries the light's size, set by src/shadows.ts:
//   orthographic (directional; shadowCoord.w == 1): w_uv = shadowRadius * (zR - zB), depths
//     linear in [0, 1], shadowRadius = depth range * tan(angular radius) / frustum width;
//   perspective (spot lights of the fires): w_uv = shadowRadius * (dR - dB) / (dB dR), d the
//     linear distances (TAKIGI_SPOT_NEAR/FAR), shadowRadius = sphere radius / (2 tan(fov/2)).

#ifndef TAKIGI_SPOT_NEAR
	#define TAKIGI_SPOT_NEAR 0.25
	#define TAKIGI_SPOT_FAR 40.0
#endif
#ifndef TAKIGI_PCSS_SAMPLES
	#define TAKIGI_PCSS_SAMPLES 16   // a material's define overrides it (quality tiers, viewer/src/quality.ts)
#endif
#define TAKIGI_PCSS_MAX_UV 0.03

float takigiIgn( vec2 p ) { return fract( 52.9829189 * fract( dot( p, vec2( 0.06711056, 0.00583715 ) ) ) ); }

vec2 takigiVogel( int i, int n, float phi ) {
	float r = sqrt( ( float( i ) + 0.5 ) / float( n ) );
	float th = float( i ) * 2.399963229728653 + phi;
	return vec2( cos( th ), sin( th ) ) * r;
}

float takigiLinearDepth( float d ) {
	return TAKIGI_SPOT_NEAR * TAKIGI_SPOT_FAR / ( TAKIGI_SPOT_FAR - d * ( TAKIGI_SPOT_FAR - TAKIGI_SPOT_NEAR ) );
}

float getShadow( sampler2D shadowMap, vec2 shadowMapSize, float shadowIntensity, float shadowBias, float shadowRadius, vec4 shadowCoord ) {
	bool ortho = abs( shadowCoord.w - 1.0 ) < 1e-6;
	shadowCoord.xyz /= shadowCoord.w;
	shadowCoord.z += shadowBias;
	bool inFrustum = shadowCoord.x >= 0.0 && shadowCoord.x <= 1.0 && shadowCoord.y >= 0.0 && shadowCoord.y <= 1.0;
	if ( ! inFrustum || shadowCoord.z > 1.0 ) return 1.0;
	float zR = shadowCoord.z;
	float dR = ortho ? zR : takigiLinearDepth( zR );
	float phi = takigiIgn( gl_FragCoord.xy ) * 6.283185307;
	// 1. blocker search over the widest penumbra this receiver can have (blocker at the light)
	float searchUV = ortho ? shadowRadius * zR : shadowRadius * ( dR - TAKIGI_SPOT_NEAR ) / ( TAKIGI_SPOT_NEAR * dR );
	searchUV = clamp( searchUV, 1.0 / shadowMapSize.x, TAKIGI_PCSS_MAX_UV );
	float sumB = 0.0, nB = 0.0;
	for ( int i = 0; i < TAKIGI_PCSS_SAMPLES; i ++ ) {
		float d = texture2D( shadowMap, shadowCoord.xy + takigiVogel( i, TAKIGI_PCSS_SAMPLES, phi ) * searchUV ).r;
		if ( d < zR ) { sumB += d; nB += 1.0; }
	}
	if ( nB == 0.0 ) return 1.0;
	float zB = sumB / nB;
	// 2. penumbra width (Fernando 2005 eq. 1, in shadow-map uv)
	float wUV;
	if ( ortho ) {
		wUV = shadowRadius * ( zR - zB );
	} else {
		float dB = takigiLinearDepth( zB );
		wUV = shadowRadius * ( dR - dB ) / ( dB * dR );
	}
	wUV = clamp( wUV, 1.0 / shadowMapSize.x, TAKIGI_PCSS_MAX_UV );
	// 3. PCF
	float lit = 0.0;
	for ( int i = 0; i < TAKIGI_PCSS_SAMPLES; i ++ ) {
		float d = texture2D( shadowMap, shadowCoord.xy + takigiVogel( i, TAKIGI_PCSS_SAMPLES, phi + 1.7 ) * wUV ).r;
		lit += step( zR, d );
	}
	return mix( 1.0, lit / float( TAKIGI_PCSS_SAMPLES ), shadowIntensity );
}
