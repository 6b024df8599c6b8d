// fire_frag: procedural volumetric flame after Fuller, Krishnan, Mahrous, Hamann, Joy,
// "Real-time procedural volumetric fire" (I3D 2007): a flame-shape profile looked up at a
// position displaced by rising turbulence, integrated along the view ray (here ray-marched
// in the box, 28 steps, instead of their slicing), emission only (flames are optically thin).
// The same flicker s(t) that drives the fire's light (docs/formats/lights.md, "signal(t)")
// scales its height and brightness.
//
// Box: object space x, z in [-1, 1] (basket radius), y in [0, 1] (flame height at s = 1).

varying vec3 vFireObjPos;
uniform float uFireTime;
uniform float uFireSignal;      // s(t), mean 1
uniform uint uFireSeed;
uniform vec3 uFireRadiance;     // mean emitted radiance at the core, linear RGB, W m^-2 sr^-1
uniform mat4 uFireInvModel;     // world -> object
uniform float uFirePuffHz;
uniform float uFireGain;       // display gain on the physical radiance (src/fire.ts: FLAME_GAIN)

#include <common>
#include <logdepthbuf_pars_fragment>
#include <fire_noise>

// Temperature ramp (normalised 0..1) to colour: deep red -> orange -> yellow-white, a
// blackbody-like ramp (Fuller et al. use a 1D colour texture of the same kind).
vec3 takigiFireColor( float T ) {
	vec3 c = mix( vec3( 0.35, 0.03, 0.0 ), vec3( 1.0, 0.32, 0.04 ), smoothstep( 0.0, 0.45, T ) );
	return mix( c, vec3( 1.0, 0.82, 0.5 ), smoothstep( 0.45, 1.0, T ) );
}

void main() {
	#include <logdepthbuf_fragment>
	vec3 ro = ( uFireInvModel * vec4( cameraPosition, 1.0 ) ).xyz;
	vec3 rd = normalize( vFireObjPos - ro );
	// ray / box [-1,1] x [0,1.6] x [-1,1] (the box leaves room for tall flicker peaks)
	vec3 bmin = vec3( -1.0, 0.0, -1.0 ), bmax = vec3( 1.0, 1.6, 1.0 );
	vec3 inv = 1.0 / rd;
	vec3 t0 = ( bmin - ro ) * inv, t1 = ( bmax - ro ) * inv;
	vec3 tmn = min( t0, t1 ), tmx = max( t0, t1 );
	float ta = max( max( max( tmn.x, tmn.y ), tmn.z ), 0.0 );
	float tb = min( min( tmx.x, tmx.y ), tmx.z );
	if ( tb <= ta ) discard;
	const int STEPS = 28;
	float dt = ( tb - ta ) / float( STEPS );
	float jitter = fract( 52.9829189 * fract( dot( gl_FragCoord.xy, vec2( 0.06711056, 0.00583715 ) ) ) );
	float height = clamp( uFireSignal, 0.3, 1.6 );
	vec3 acc = vec3( 0.0 );
	for ( int i = 0; i < STEPS; i ++ ) {
		vec3 p = ro + rd * ( ta + ( float( i ) + jitter ) * dt );
		float y = p.y / height;        // 0 at the basket, 1 at the tip of a mean flame
		// rising turbulence: the noise field moves up at ~1.6 heights/s, puffs at the basket's rate
		vec3 q = vec3( p.x * 2.2, p.y * 2.0 - uFireTime * 1.6, p.z * 2.2 );
		float turb = takigiTurbulence( q, uFireSeed );
		float wob = 0.12 * sin( 6.2831853 * uFirePuffHz * uFireTime + p.y * 3.0 ) * y;
		// Fuller et al.'s flame-shape lookup at a turbulence-displaced position: the
		// horizontal displacement grows with height, the vertical one makes the tip ragged
		vec2 xz = p.xz + vec2( wob, 0.0 ) + ( turb - 0.5 ) * 0.6 * y;
		float yd = y + ( turb - 0.5 ) * 0.45;
		float radius = 0.9 * sqrt( max( 1.0 - yd, 0.0 ) ) * ( 0.6 + 0.4 * ( 1.0 - yd ) );  // teardrop profile
		if ( radius <= 1e-3 ) continue;
		float r = length( xz );
		float dens = ( 1.0 - smoothstep( 0.3 * radius, radius, r ) ) * smoothstep( 0.0, 0.06, y );
		float T = clamp( dens * ( 1.2 - 0.9 * yd ), 0.0, 1.0 );
		acc += takigiFireColor( T ) * dens * dt;
	}
	// acc ~ path length through the flame; a ray through the core has ~1.0 (box units)
	vec3 L = acc * uFireRadiance * uFireSignal * uFireGain;
#ifdef TAKIGI_ID
	// ID pass (tests): the flame's visible footprint in pure blue
	if ( dot( acc, vec3( 0.2126, 0.7152, 0.0722 ) ) < 0.01 ) discard;
	gl_FragColor = vec4( 0.0, 0.0, 1.0, 1.0 );
	return;
#endif
	gl_FragColor = vec4( L, 1.0 );
	#include <tonemapping_fragment>
	#include <colorspace_fragment>
}
