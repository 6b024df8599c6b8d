// fire_noise: seeded 3D value noise and turbulence for the flames. Integer hash (a PCG
// step, O'Neill 2014 / Jarzynski & Olano 2020 "Hash functions for GPU rendering") so the
// pattern depends only on (position, seed), not on a GPU's sin() precision.

// The ray's entry and exit parameters (ta >= 0, tb) in the box [bmin, bmax] by the slab
// method (Kay and Kajiya 1986); tb <= ta: it misses. Shared by the flame and smoke volumes.
vec2 takigiRayBox( vec3 ro, vec3 rd, vec3 bmin, vec3 bmax ) {
	vec3 inv = 1.0 / rd;
	vec3 t0 = ( bmin - ro ) * inv, t1 = ( bmax - ro ) * inv;
	vec3 tmn = min( t0, t1 ), tmx = max( t0, t1 );
	return vec2( max( max( max( tmn.x, tmn.y ), tmn.z ), 0.0 ), min( min( tmx.x, tmx.y ), tmx.z ) );
}

uint takigiPcg( uint v ) {
	uint state = v * 747796405u + 2891336453u;
	uint word = ( ( state >> ( ( state >> 28u ) + 4u ) ) ^ state ) * 277803737u;
	return ( word >> 22u ) ^ word;
}

float takigiHash3( ivec3 p, uint seed ) {
	uint h = takigiPcg( uint( p.x ) + takigiPcg( uint( p.y ) + takigiPcg( uint( p.z ) + seed ) ) );
	return float( h ) * ( 1.0 / 4294967295.0 );
}

float takigiValueNoise( vec3 x, uint seed ) {
	vec3 i = floor( x );
	vec3 f = x - i;
	vec3 u = f * f * ( 3.0 - 2.0 * f );   // smoothstep interpolation
	ivec3 c = ivec3( i );
	float n000 = takigiHash3( c, seed ), n100 = takigiHash3( c + ivec3( 1, 0, 0 ), seed );
	float n010 = takigiHash3( c + ivec3( 0, 1, 0 ), seed ), n110 = takigiHash3( c + ivec3( 1, 1, 0 ), seed );
	float n001 = takigiHash3( c + ivec3( 0, 0, 1 ), seed ), n101 = takigiHash3( c + ivec3( 1, 0, 1 ), seed );
	float n011 = takigiHash3( c + ivec3( 0, 1, 1 ), seed ), n111 = takigiHash3( c + ivec3( 1, 1, 1 ), seed );
	return mix( mix( mix( n000, n100, u.x ), mix( n010, n110, u.x ), u.y ),
	            mix( mix( n001, n101, u.x ), mix( n011, n111, u.x ), u.y ), u.z );
}

// Perlin-style turbulence: sum of |2 n - 1| over octaves (Perlin 1985; Fuller et al. 2007
// displace the flame-shape lookup by it).
float takigiTurbulence( vec3 p, uint seed ) {
	float t = 0.0, a = 0.5;
	for ( int o = 0; o < 4; o ++ ) {
		t += a * abs( 2.0 * takigiValueNoise( p, seed + uint( o ) * 97u ) - 1.0 );
		p *= 2.03;
		a *= 0.5;
	}
	return t;
}

// Three octaves of the same turbulence (the flame body: the tongue noise adds the detail).
float takigiTurbulence3( vec3 p, uint seed ) {
	float t = 0.0, a = 0.5;
	for ( int o = 0; o < 3; o ++ ) {
		t += a * abs( 2.0 * takigiValueNoise( p, seed + uint( o ) * 97u ) - 1.0 );
		p *= 2.03;
		a *= 0.5;
	}
	return t / 0.875;
}
