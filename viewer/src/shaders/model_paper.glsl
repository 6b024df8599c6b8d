// model_paper: eq. (1) of Tanaka et al. (METHOD.md section 2), as src/takigi/models/paper.py:
//   R = rho_d cos(theta_i) + rho_s D / (max(cos theta_i, COS_MIN) max(cos theta_r, COS_MIN))
//   D = exp(-(hx^2 / sigma_x^2 + hy^2 / sigma_y^2) / hz^2)   (h in the lobe frame T, B, N)
// R = 0 where l.N <= 0 or v.N <= 0; COS_MIN = 0.05 (paper.py's grazing guard).

#define BTF_PAPER_COS_MIN 0.05

float paperDiffuse( const in vec3 l, const in vec3 v, const in vec3 N ) {
	float ci = dot( l, N );
	float co = dot( v, N );
	return ( ci > 0.0 && co > 0.0 ) ? ci : 0.0;
}

// The specular lobe in the shared form of btf_lights's btfLobeSpecular,
//   R = rho_s exp(-x) kv m / sqrt(s2x s2y),  x = (hx^2 / s2x + hy^2 / s2y) / hz^2,  s2 = sigma^2 + spread^2 / 2:
// `spread` widens the lobe for an area light (docs/formats/lights.md, "How a renderer uses a
// light set"), and D is scaled by sigma_x sigma_y / sqrt(s2x s2y) so the unnormalised lobe
// keeps its energy (1 for the paper's point light, spread = 0). Hence
//   kv = sigma_x sigma_y / max(cos theta_r, COS_MIN)   (per lobe and view),
//   m  = 1 / max(cos theta_i, COS_MIN)                  (per light).
float paperViewFactor( const in float co, const in vec2 sigma ) {
	return sigma.x * sigma.y / max( co, BTF_PAPER_COS_MIN );
}

float paperLightFactor( const in float ci ) {
	return 1.0 / max( ci, BTF_PAPER_COS_MIN );
}
