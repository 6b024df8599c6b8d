// sparks_vert: embers thrown up by a bonfire, a pure function of (spark index, t, seed).
// Each of the N sparks repeats a cycle of period P (from a hash of its index); in cycle k a
// hash of (index, k, seed) gives its birth point in the flame, its velocity and lifetime. The
// ember is carried by the plume: velocity relaxes exponentially (time constant TAU, Stokes
// drag of a small particle) towards the rising plume velocity plus a little lateral drift, so
// p(a) = p0 + w a + (v0 - w) TAU (1 - exp(-a / TAU)). No CPU state, no frame history.
// Colour: a cooling ember, blackbody (fire_blackbody.glsl) at T(a) = T_AMB + (T0 - T_AMB) exp(-a / COOL).
uniform float uSparkTime;
uniform uint uSparkSeed;
uniform vec3 uSparkBase;        // world position of the flame foot (basket rim centre), m
uniform float uSparkRadius;     // basket radius, m
uniform float uSparkHeight;     // flame height, m
uniform float uSparkSize;       // ember diameter drawn, m
uniform float uSparkPixels;     // drawing-buffer height / 2, pixels
uniform float uSparkSignal;     // s(t): brighter embers when the fire flares
uniform float uSparkTempK;      // the fire light's colour temperature (reference of the map)
attribute float aSparkIndex;
varying vec3 vSparkColor;
#include <common>
#include <logdepthbuf_pars_vertex>
#include <fire_noise>
#include <fire_blackbody>

float takigiU( uint a, uint b, uint c ) {   // uniform [0, 1) from three integers
	return float( takigiPcg( a + takigiPcg( b + takigiPcg( c ) ) ) ) * ( 1.0 / 4294967296.0 );
}

void main() {
	uint id = uint( aSparkIndex );
	float period = 1.1 + 1.6 * takigiU( id, 11u, uSparkSeed );
	float phase = period * takigiU( id, 23u, uSparkSeed );
	float tc = uSparkTime + phase;
	float cyc = floor( tc / period );
	float age = tc - cyc * period;
	uint k = uint( int( cyc ) + 100000 );
	float h1 = takigiU( id, k * 7u + 1u, uSparkSeed ), h2 = takigiU( id, k * 7u + 2u, uSparkSeed );
	float h3 = takigiU( id, k * 7u + 3u, uSparkSeed ), h4 = takigiU( id, k * 7u + 4u, uSparkSeed );
	float h5 = takigiU( id, k * 7u + 5u, uSparkSeed ), h6 = takigiU( id, k * 7u + 6u, uSparkSeed );
	float life = period * ( 0.45 + 0.45 * h1 );
	// born inside the flame, in its upper half
	float ang = 6.2831853 * h2, rr = uSparkRadius * 0.6 * sqrt( h3 );
	vec3 p0 = uSparkBase + vec3( rr * cos( ang ), uSparkHeight * ( 0.35 + 0.5 * h4 ), rr * sin( ang ) );
	// thrown: 0.5-2.5 m/s upward and up to 0.9 m/s sideways; the plume carries it at w
	float ang2 = 6.2831853 * h5;
	vec3 v0 = vec3( 0.9 * h6 * cos( ang2 ), 0.5 + 2.0 * h1, 0.9 * h6 * sin( ang2 ) );
	vec3 w = vec3( 0.15 * cos( ang2 + 1.3 ), 0.8, 0.15 * sin( ang2 + 1.3 ) );
	const float TAU = 0.35, COOL = 0.7, T0 = 1900.0, T_AMB = 700.0;
	vec3 p = p0 + w * age + ( v0 - w ) * TAU * ( 1.0 - exp( -age / TAU ) );
	// a flutter: small embers tumble
	p.x += 0.03 * sin( 9.0 * age + 6.2831853 * h2 );
	p.z += 0.03 * cos( 7.0 * age + 6.2831853 * h3 );
	float T = T_AMB + ( T0 - T_AMB ) * exp( -age / COOL );
	float alive = step( age, life ) * step( 1e-4, uSparkSignal );   // no embers from a fire that is off
	vec3 c = takigiBlackbodyRatio( T, uSparkTempK ) * ( 0.6 + 0.4 * uSparkSignal );
	vSparkColor = c * alive * smoothstep( life, life * 0.8, age );
	vec4 mv = viewMatrix * vec4( p, 1.0 );
	gl_Position = projectionMatrix * mv;
	// a point of uSparkSize metres, at least 1.5 px (a far ember stays a visible dot)
	float px = uSparkSize * projectionMatrix[ 1 ][ 1 ] * uSparkPixels / max( -mv.z, 0.05 );
	gl_PointSize = alive > 0.5 ? clamp( px, 1.5, 12.0 ) : 0.0;
	if ( alive < 0.5 ) gl_Position = vec4( 2.0, 2.0, 2.0, 1.0 );   // outside the clip volume
	#include <logdepthbuf_vertex>
}
