// btf_vert: the costume's vertex shader: three.js's skinning, morphs, shadows, fog and log
// depth chunks (the performer is a skinned glTF mesh), plus scene-frame position, normal, uv.

varying vec3 vBtfWorldPos;
varying vec3 vBtfWorldNormal;
varying vec2 vBtfUv;
varying vec3 vViewPosition;
#ifdef TAKIGI_REFLECTION
uniform mat4 uReflMatrix;   // Reflector's textureMatrix times the inverse of its world matrix
varying vec4 vReflUv;
varying vec3 vReflWorld;
#endif

#include <common>
#include <batching_pars_vertex>
#include <fog_pars_vertex>
#include <morphtarget_pars_vertex>
#include <skinning_pars_vertex>
#include <shadowmap_pars_vertex>
#include <logdepthbuf_pars_vertex>

void main() {
	vBtfUv = uv;
	#include <morphinstance_vertex>
	#include <batching_vertex>
	#include <beginnormal_vertex>
	#include <morphnormal_vertex>
	#include <skinbase_vertex>
	#include <skinnormal_vertex>
	#include <defaultnormal_vertex>
	#include <begin_vertex>
	#include <morphtarget_vertex>
	#include <skinning_vertex>
	#include <project_vertex>
	#include <logdepthbuf_vertex>
	vViewPosition = - mvPosition.xyz;
	#include <worldpos_vertex>
	#include <shadowmap_vertex>
	#include <fog_vertex>
	vec4 wp = modelMatrix * vec4( transformed, 1.0 );
	vBtfWorldPos = wp.xyz;
	vBtfWorldNormal = normalize( inverseTransformDirection( transformedNormal, viewMatrix ) );
#ifdef TAKIGI_REFLECTION
	vReflUv = uReflMatrix * wp;
	vReflWorld = wp.xyz;
#endif
}
