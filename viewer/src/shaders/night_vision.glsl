// night_vision: the scotopic shift of night vision (docs/viewer.md "Night vision"), applied to
// every material's scene-linear colour just before three.js's tone mapping operator
// (adaptation.ts appends this chunk to tonemapping_pars_fragment and calls it from
// tonemapping_fragment; render targets, which three.js does not tone-map, are untouched).
//   local adaptation  log10 L = (1 - LOCAL) log10 L_a + LOCAL log10(K_m Y)        (cd/m^2)
//                     the eye's adaptation L_a pulled towards the pixel's own luminance, the
//                     local model of Ledda, Santos and Chalmers (Afrigraph 2004) that
//                     adaptation.ts uses for the sky, here per pixel and unblurred
//   cone share        s = smoothstep of t = (log10 L + 2) / 2.6, clamped to [0, 1]: photopic
//                     above 10^0.6 = 4 cd/m^2, scotopic below 0.01 cd/m^2 (the mesopic range
//                     of Jensen et al. 2001, below, after Durand and Dorsey, "Interactive tone
//                     mapping", EGWR 2000)
//   rod luminance     V = Y (1.33 (1 + (Y + Z) / X) - 1.68)  (Larson, Rushmeier and Piatko,
//                     IEEE TVCG 3(4) 1997), scaled by 1 / 2.5729 (V / Y of D65 white),
//                     so a white surface keeps its luminance and only its colour shifts
//   blue shift        Y' = s Y + (1 - s) V,  (x', y') = s (x, y) + (1 - s) (0.25, 0.25): the
//                     rods' percept drawn bluish-grey, as Jensen et al., "A physically-based
//                     night sky model", SIGGRAPH 2001, after Durand and Dorsey
// takigiNightVision = (log10 L_a [cd/m^2], on (1) or off (0), LOCAL, K_m [lm/W]); a material
// compiled without the uniform reads 0 and passes its colour through.
uniform vec4 takigiNightVision;

vec3 takigiNightShift( const in vec3 rgb ) {
	// linear Rec.709 <-> CIE 1931 XYZ (D65), IEC 61966-2-1 (column-major)
	const mat3 RGB_TO_XYZ = mat3( 0.4124, 0.2126, 0.0193, 0.3576, 0.7152, 0.1192, 0.1805, 0.0722, 0.9505 );
	const mat3 XYZ_TO_RGB = mat3( 3.2406, - 0.9689, 0.0557, - 1.5372, 1.8758, - 0.2040, - 0.4986, 0.0415, 1.0570 );
	vec3 xyz = RGB_TO_XYZ * max( rgb, vec3( 0.0 ) );
	float Y = xyz.y;
	float log10L = ( 1.0 - takigiNightVision.z ) * takigiNightVision.x
		+ takigiNightVision.z * 0.30103 * log2( max( takigiNightVision.w * Y, 1e-12 ) );
	float t = clamp( ( log10L + 2.0 ) / 2.6, 0.0, 1.0 );
	float s = takigiNightVision.y > 0.5 ? t * t * ( 3.0 - 2.0 * t ) : 1.0;
	float V = max( Y * ( 1.33 * ( 1.0 + ( Y + xyz.z ) / max( xyz.x, 1e-20 ) ) - 1.68 ), 0.0 ) / 2.5729;
	float Ys = s * Y + ( 1.0 - s ) * V;
	float sum = xyz.x + xyz.y + xyz.z;
	vec2 xy = sum > 1e-20 ? xyz.xy / sum : vec2( 0.3127, 0.3290 );
	vec2 xys = s * xy + ( 1.0 - s ) * vec2( 0.25 );
	vec3 shifted = max( XYZ_TO_RGB * ( vec3( xys, 1.0 - xys.x - xys.y ) * ( Ys / xys.y ) ), vec3( 0.0 ) );
	return s >= 1.0 ? rgb : shifted;   // photopic: the colour exactly as it was
}
