// smoke_frag: a little smoke above the flame, a thin absorbing/scattering noise volume.
// A plume widens linearly with height (Morton, Taylor and Turner 1956: half-width ~ 0.12 z
// for a buoyant plume; here a visual 0.25 z so it shows over a short column) and thins out
// as it spreads; inside it, seeded value noise advected up at uSmokeRise (m/s, slower than
// the flame) breaks it into wisps. Ray-marched front to back with Beer-Lambert transmittance
// (single scattering of a dim grey, lit from below by the fire: uSmokeColor), drawn after the
// flame with normal blending: it greys and darkens what lies behind it.
//
// Box: object space x, z in [-1, 1], y in [0, 1]; scaled to the column in smoke.ts.
varying vec3 vSmokeObjPos;
uniform float uSmokeTime;
uniform uint uSmokeSeed;
uniform mat4 uSmokeInvModel;    // world -> object
uniform vec3 uSmokeScale;       // box half-widths and height, m (object -> metres)
uniform float uSmokeRise;       // m/s
uniform float uSmokeDensity;    // extinction at the column's foot, 1/m
uniform vec3 uSmokeColor;       // in-scattered radiance (linear RGB, display units)
#include <common>
#include <logdepthbuf_pars_fragment>
#include <fire_noise>

void main() {
	#include <logdepthbuf_fragment>
	vec3 ro = ( uSmokeInvModel * vec4( cameraPosition, 1.0 ) ).xyz;
	vec3 rd = normalize( vSmokeObjPos - ro );
	vec3 bmin = vec3( -1.0, 0.0, -1.0 ), bmax = vec3( 1.0, 1.0, 1.0 );
	vec2 tab = takigiRayBox( ro, rd, bmin, bmax );
	float ta = tab.x, tb = tab.y;
	if ( tb <= ta ) discard;
	const int STEPS = 12;
	float dt = ( tb - ta ) / float( STEPS );
	// object-space step length in metres (the box is scaled non-uniformly)
	float dm = length( rd * uSmokeScale ) * dt;
	float jitter = fract( 52.9829189 * fract( dot( gl_FragCoord.xy, vec2( 0.06711056, 0.00583715 ) ) ) );
	float trans = 1.0;
	for ( int i = 0; i < STEPS; i ++ ) {
		vec3 p = ro + rd * ( ta + ( float( i ) + jitter ) * dt );
		float z = p.y;                                  // 0 at the flame top, 1 at the column top
		float halfw = 0.35 + 0.65 * z;                  // the plume widens with height
		float r = length( p.xz ) / halfw;
		if ( r >= 1.0 ) continue;
		vec3 m = p * uSmokeScale;                       // metres
		vec3 q = vec3( m.x * 5.0, m.y * 2.4 - uSmokeTime * uSmokeRise * 2.4, m.z * 5.0 );   // wisps stretched upward
		float n = takigiValueNoise( q, uSmokeSeed + 41u ) * 0.6 + takigiValueNoise( q * 2.3, uSmokeSeed + 53u ) * 0.4;
		float wisp = smoothstep( 0.5, 0.85, n );
		// thinner as it spreads and rises, faded in above the flame and out at the top
		float d = uSmokeDensity * wisp * ( 1.0 - r * r ) / ( halfw * halfw ) * smoothstep( 0.0, 0.15, z ) * ( 1.0 - smoothstep( 0.6, 1.0, z ) );
		trans *= exp( -d * dm );
		if ( trans < 0.02 ) break;
	}
	float alpha = 1.0 - trans;
#ifdef TAKIGI_ID
	if ( alpha < 0.05 ) discard;
	gl_FragColor = vec4( 0.5, 0.5, 0.5, 1.0 );   // ID pass: smoke grey
	return;
#endif
	if ( alpha < 1e-3 ) discard;
	gl_FragColor = vec4( uSmokeColor, alpha );
	#include <tonemapping_fragment>
	#include <colorspace_fragment>
}
