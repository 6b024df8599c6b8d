// fire_frag: procedural volumetric flame with rising tongues.
// Shape after Fuller, Krishnan, Mahrous, Hamann, Joy, "Real-time procedural volumetric fire"
// (I3D 2007): a flame-shape profile looked up at a position displaced by rising turbulence,
// integrated along the view ray (ray-marched in the box instead of their slicing), emission
// only (flames are optically thin). The tongues follow the advected-noise recipe of real-time
// procedural fire (e.g. Hasan's): a noise field moving up with the buoyant flow, sampled at a
// frequency that grows with height, cuts the upper flame into tongues; a threshold that rises
// with height makes them detach and shrink as they rise. Temperature -> blackbody emission
// (fire_blackbody.glsl, after Nguyen et al. 2002). The same flicker s(t) that drives the
// fire's light (docs/formats/lights.md, "signal(t)") scales the flame's height and brightness.
// Everything is a function of (position, t, uFireSeed): `takigi render --time T` is repeatable.
//
// Box: object space x, z in [-1, 1] (basket radius), y in [0, 1.6] (flame height at s = 1).

varying vec3 vFireObjPos;
uniform float uFireTime;
uniform float uFireSignal;      // s(t), mean 1
uniform uint uFireSeed;
uniform vec3 uFireRadiance;     // mean emitted radiance of the flame, linear RGB, W m^-2 sr^-1
uniform mat4 uFireInvModel;     // world -> object
uniform float uFirePuffHz;
uniform float uFireGain;        // display gain on the physical radiance (src/fire.ts: FLAME_GAIN)
uniform float uFireTempK;       // colour temperature of the fire light (fire.json), K

#include <common>
#include <logdepthbuf_pars_fragment>
#include <fire_noise>
#include <fire_blackbody>

// Temperature range of the visible flame, K: a visual range around the fire light's colour
// temperature (1850 K, fire.json): cooler, darker, redder tips and edges, a hotter core.
const float T_TIP = 1450.0;
const float T_CORE = 2000.0;
// Normalisation of the emission (a visual choice, not a measured match): with it the flame's
// brightness up close reads as the fire light's mean radiance (fire.ts: L ~ I / A) would.
const float EMIT_NORM = 1.8;

// Density of flame (0..1) at object-space point p, y in units of the flame height at s = 1.
// height: the flame height now (s-dependent); returns the normalised temperature in .y.
// The flame is the level set {n(x, y - v t, z) > f(y)} of a noise n advected up at v: f rises
// with height, so the set is solid at the foot, splits into tongues higher up, and each rising
// blob of n shrinks to its peak and vanishes (a tongue detaches and dies out).
vec2 takigiFlameField( vec3 p, float height ) {
	float y = p.y / height;                 // 0 at the basket, 1 at the tip of a mean flame
	// lateral sway at the basket's puffing rate (Cetegen and Ahmed 1993), growing with height
	float wob = 0.10 * sin( 6.2831853 * uFirePuffHz * uFireTime + p.y * 3.0 ) * y;
	// rising turbulence (Fuller et al.'s displacement): the field moves up at 1.8 heights/s
	vec3 q = vec3( p.x * 2.0, p.y * 1.8 - uFireTime * 1.8, p.z * 2.0 );
	float turb = takigiTurbulence3( q, uFireSeed );
	vec2 xz = p.xz + vec2( wob, 0.0 ) + ( turb - 0.4 ) * 0.5 * y;
	float yd = y + ( turb - 0.4 ) * 0.25;
	float r = length( xz );
	float env = 0.92 * ( 1.0 - 0.5 * clamp( yd, 0.0, 1.0 ) );   // the fuel bed's width, narrowing
	if ( r >= env || yd >= 1.3 ) return vec2( 0.0 );
	// tongue noise: horizontal frequency growing with height (tongues narrow as they rise),
	// stretched vertically, moving up faster than the flame body (2.6 heights/s)
	float fq = 3.0 + 3.0 * clamp( y, 0.0, 1.2 );
	vec3 k = vec3( xz.x * fq, y * 1.3 - uFireTime * 2.6, xz.y * fq );
	float n = takigiValueNoise( k, uFireSeed + 17u ) * 0.75 + takigiValueNoise( k * 2.3, uFireSeed + 29u ) * 0.25;
	n = smoothstep( 0.2, 0.8, n );   // more contrast: fewer, more separate tongues
	// the level rises with height; the fuel bed's edge lowers the flame (lower n there)
	float f = 0.06 + 0.85 * yd + 0.35 * smoothstep( 0.5 * env, env, r );
	float dens = smoothstep( f, f + 0.06, n ) * smoothstep( 0.0, 0.05, y );
	// hottest deep inside a tongue and low down; its edges and tips are cooler
	float Tn = clamp( 3.0 * ( n - f ) + 0.55 * ( 1.0 - clamp( yd, 0.0, 1.0 ) ), 0.0, 1.0 );
	return vec2( dens, Tn );
}

void main() {
	#include <logdepthbuf_fragment>
	vec3 ro = ( uFireInvModel * vec4( cameraPosition, 1.0 ) ).xyz;
	vec3 rd = normalize( vFireObjPos - ro );
	float height = clamp( uFireSignal, 0.3, 1.6 );
	// ray / box [-1,1] x [0, ytop] x [-1,1]: the box top follows the flame height (early exit
	// for rays above the tallest tongue)
	float ytop = min( 1.6, 1.3 * height + 0.05 );
	vec3 bmin = vec3( -1.0, 0.0, -1.0 ), bmax = vec3( 1.0, ytop, 1.0 );
	vec2 tab = takigiRayBox( ro, rd, bmin, bmax );
	float ta = tab.x, tb = tab.y;
	if ( tb <= ta ) discard;
	// adaptive step count: ~0.07 box units a step, 8 to 32 steps
	const int MAX_STEPS = 32;
	int steps = int( clamp( ceil( ( tb - ta ) / 0.07 ), 8.0, float( MAX_STEPS ) ) );
	float dt = ( tb - ta ) / float( steps );
	float jitter = fract( 52.9829189 * fract( dot( gl_FragCoord.xy, vec2( 0.06711056, 0.00583715 ) ) ) );
	vec3 acc = vec3( 0.0 );
	float cover = 0.0;
	for ( int i = 0; i < MAX_STEPS; i ++ ) {
		if ( i >= steps ) break;
		vec3 p = ro + rd * ( ta + ( float( i ) + jitter ) * dt );
		// cheap reject outside the widest envelope the displaced lookup can reach
		if ( dot( p.xz, p.xz ) > 1.0 ) continue;
		vec2 f = takigiFlameField( p, height );
		if ( f.x <= 0.0 ) continue;
		float T = mix( T_TIP, T_CORE, f.y );
		acc += takigiBlackbodyRatio( T, uFireTempK ) * f.x * dt;
		cover += f.x * dt;
	}
	// acc ~ emission-weighted path length through the flame (box units)
	vec3 L = acc * EMIT_NORM * uFireRadiance * uFireSignal * uFireGain;
#ifdef TAKIGI_ID
	// ID pass (tests): the flame's visible footprint in pure blue
	if ( cover < 0.02 ) discard;
	gl_FragColor = vec4( 0.0, 0.0, 1.0, 1.0 );
	return;
#endif
	gl_FragColor = vec4( L, 1.0 );
	#include <tonemapping_fragment>
	#include <colorspace_fragment>
}
