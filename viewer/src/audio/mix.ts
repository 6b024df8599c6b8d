// Bit-exact mixing (docs/music.md, "Determinism"). Chromium sums the connections into one
// node input in an order that varies from run to run (a set of outputs), so three or more
// signals summed at one input differ by an ulp between runs. A sum of two is exact whatever
// the order (IEEE addition commutes), so a Mixer sums any number of signals as a chain of
// two-input unity GainNodes: ((a + b) + c) + ... — the same floats on every run.

export class Mixer {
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
