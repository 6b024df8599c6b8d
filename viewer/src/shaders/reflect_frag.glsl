// reflect_frag: planar reflection of performer and stage in the polished floor (METHOD.md
// section 7). Injected into the floor's MeshStandardMaterial (src/reflection.ts) before
// three.js's opaque/tone-mapping chunks, so it adds linear radiance to the lit floor.
// The mirror image comes from three.js's Reflector (a render of the mirrored camera).
// Approximations: the blur is a 16-tap Vogel disk of radius ~ roughness^2 in the reflection
// texture (the width of a GGX-like lobe; the growth with distance to the mirror image is
// ignored); Fresnel is Schlick's with F0 = 0.04 (lacquered wood) on the floor's normal (+Y).
uniform sampler2D tReflection;
uniform float uReflRoughness;
uniform float uReflStrength;
varying vec4 vReflUv;
varying vec3 vReflWorld;

vec3 takigiFloorReflection() {
	vec2 uv = vReflUv.xy / vReflUv.w;
	float radius = 0.06 * uReflRoughness * uReflRoughness + 0.0015;
	float phi = fract( 52.9829189 * fract( dot( gl_FragCoord.xy, vec2( 0.06711056, 0.00583715 ) ) ) ) * 6.2831853;
	vec3 acc = vec3( 0.0 );
	for ( int i = 0; i < 16; i ++ ) {
		float r = sqrt( ( float( i ) + 0.5 ) / 16.0 );
		float th = float( i ) * 2.399963229728653 + phi;
		acc += texture2D( tReflection, uv + vec2( cos( th ), sin( th ) ) * r * radius ).rgb;
	}
	acc /= 16.0;
	float cosv = clamp( normalize( cameraPosition - vReflWorld ).y, 0.0, 1.0 );
	float F = 0.04 + 0.96 * pow( 1.0 - cosv, 5.0 );
	return acc * F * uReflStrength;
}
