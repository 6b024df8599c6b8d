// Bit-exact mixing (docs/music.md, "Determinism"). Chromium sums the connections into one
// node input in an order that varies from run to run (a set of outputs), so three or more
// signals summed at one input differ by an ulp between runs. A sum of two is exact whatever
// the order (IEEE addition commutes), so a Mixer sums any number of signals as a chain of
// two-input unity GainNodes: ((a + b) + c) + ... — the same floats on every run.

/** Where a voice's strokes go: a Mixer (offline, bit-exact) or a DirectSum (live). */
export interface Sum { add(node: AudioNode): void }

/** Live playback's sum: every node straight into `dest` (an ulp of order does not matter
 *  there, and a Mixer's chain would grow with every stroke of a long performance). */
export class DirectSum implements Sum {
  constructor(private dest: AudioNode) {}
  add(node: AudioNode): void { node.connect(this.dest); }
}

export class Mixer implements Sum {
  private last: AudioNode | null = null;
  constructor(private ctx: BaseAudioContext, private dest: AudioNode) {}

  /** Add a signal: `node` must not be connected anywhere else. */
  add(node: AudioNode): void {
    if (!this.last) { this.last = node; return; }
    const s = this.ctx.createGain();      // gain 1: x * 1 is exact
    this.last.connect(s);
    node.connect(s);
    this.last = s;
  }

  /** Connect the sum to the destination (once, after the last add). */
  finish(): void { if (this.last) this.last.connect(this.dest); this.last = null; }
}
