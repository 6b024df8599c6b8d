// smoke_vert: the smoke column's bounding box; smoke_frag ray-marches inside it.
varying vec3 vSmokeObjPos;
#include <common>
#include <logdepthbuf_pars_vertex>
void main() {
	vSmokeObjPos = position;
	gl_Position = projectionMatrix * modelViewMatrix * vec4( position, 1.0 );
	#include <logdepthbuf_vertex>
}
