// fire_vert: the flame's bounding box; the fragment shader ray-marches inside it.
varying vec3 vFireObjPos;
#include <common>
#include <logdepthbuf_pars_vertex>
void main() {
	vFireObjPos = position;
	gl_Position = projectionMatrix * modelViewMatrix * vec4( position, 1.0 );
	#include <logdepthbuf_vertex>
}
