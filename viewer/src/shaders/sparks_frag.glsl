// sparks_frag: one ember, a soft round dot of its blackbody colour, added to the frame.
uniform vec3 uSparkGain;        // radiance of an ember at the reference temperature (linear RGB, display units)
varying vec3 vSparkColor;
#include <common>
#include <logdepthbuf_pars_fragment>
void main() {
	#include <logdepthbuf_fragment>
	vec2 d = gl_PointCoord * 2.0 - 1.0;
	float r2 = dot( d, d );
	if ( r2 > 1.0 ) discard;
	float a = 1.0 - r2 * r2;
#ifdef TAKIGI_ID
	if ( dot( vSparkColor, vec3( 1.0 ) ) <= 0.0 ) discard;
	gl_FragColor = vec4( 1.0, 0.0, 1.0, 1.0 );   // ID pass: sparks magenta
	return;
#endif
	gl_FragColor = vec4( vSparkColor * uSparkGain * a, 1.0 );
	#include <tonemapping_fragment>
	#include <colorspace_fragment>
}
