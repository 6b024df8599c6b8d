// fire_blackbody: temperature (K) to linear RGB emission, Planck's law (Nguyen, Fedkiw and
// Jensen, "Physically based modeling and animation of fire", SIGGRAPH 2002, map a flame's
// temperature to blackbody radiation the same way) sampled at three representative wavelengths
// (0.610, 0.549, 0.468 um) and divided by its value at the fire's colour temperature
// (fire.json colour_temperature_K, 1850 K): the ratio scales the fire light's own RGB, so the
// flame at 1850 K has exactly its light's colour, cooler parts are darker and redder, hotter
// ones brighter and yellower.
const float TAKIGI_C2 = 14388.0;   // second radiation constant, um K
vec3 takigiPlanck3( float T ) {
	const vec3 lam = vec3( 0.610, 0.549, 0.468 );
	vec3 l5 = lam * lam * lam * lam * lam;
	return 1.0 / ( l5 * ( exp( TAKIGI_C2 / ( lam * max( T, 500.0 ) ) ) - 1.0 ) );
}
/** Emission at temperature T relative to the reference temperature Tref, per channel. */
vec3 takigiBlackbodyRatio( float T, float Tref ) {
	return takigiPlanck3( T ) / takigiPlanck3( Tref );
}
