// The bonfire flicker signal s(t), exactly as docs/formats/lights.md section 3 binds it:
//   x = (t mod loop_s) * sample_rate_hz; i = floor(x); f = x - i;
//   s = (1 - f) signal[i] + f signal[(i + 1) mod n_samples]
// The samples come from the bundle (numpy PCG64 with the file's seed); the viewer never
// re-runs a generator, so flames and lights agree with the Python side at every t.

export interface FlickerSignal { sampleRateHz: number; loopS: number; samples: Float64Array }

export function flickerAt(sig: FlickerSignal, t: number): number {
  const n = sig.samples.length;
  const tm = ((t % sig.loopS) + sig.loopS) % sig.loopS;
  const x = tm * sig.sampleRateHz;
  const i = Math.floor(x) % n;
  const f = x - Math.floor(x);
  return (1 - f) * sig.samples[i] + f * sig.samples[(i + 1) % n];
}
