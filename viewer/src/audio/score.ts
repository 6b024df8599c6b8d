// A score's events in seconds, for live playback (docs/music.md, "Live playback"): the port of
// takigi.music.score.beat_time / timed_events (a piecewise-constant tempo map on the
// eight-beat grid, beat time = sum of 60 / bpm over the beats before it). The live viewer plays
// the bundle's score.json where it has one, else the default score (default_score.json, written
// from takigi.music.default; tests/music/test_live_score.py checks both against Python).
import type { TimedEvent } from './schedule';

export const BEATS_PER_BAR = 8;

export interface Score {
  format: string; bars: number; tempo: { bar: number; bpm: number }[];
  events: { instrument: string; stroke: string; bar: number; beat: number; duration_beats?: number; velocity?: number }[];
}

/** Seconds from the start to `beat` (0 = beat 1 of bar 0) under the tempo map. */
export function beatTime(s: Score, beat: number): number {
  let t = 0;
  for (let i = 0; i < s.tempo.length; i++) {
    const b0 = s.tempo[i].bar * BEATS_PER_BAR;
    const b1 = i + 1 < s.tempo.length ? s.tempo[i + 1].bar * BEATS_PER_BAR : Infinity;
    if (beat <= b0) break;
    t += (Math.min(beat, b1) - b0) * 60 / s.tempo[i].bpm;
  }
  return t;
}

export function scoreDuration(s: Score): number { return beatTime(s, s.bars * BEATS_PER_BAR); }

/** The events with t and dur (s), in time order (then by instrument), as Python's timed_events. */
export function timedEvents(s: Score): TimedEvent[] {
  if (s?.format !== 'takigi-score' || !Array.isArray(s.events) || !Array.isArray(s.tempo) || !s.tempo.length) {
    throw new Error('score.json: not a takigi-score (docs/formats/score.md); `takigi render --audio --score` validates one');
  }
  const out = s.events.map((e) => {
    const b = e.bar * BEATS_PER_BAR + Number(e.beat) - 1;
    const t0 = beatTime(s, b), t1 = beatTime(s, b + Number(e.duration_beats ?? 0));
    return { instrument: e.instrument, stroke: e.stroke, t: t0, dur: t1 - t0, velocity: Number(e.velocity ?? 1) };
  });
  out.sort((a, b) => (a.t - b.t) || (a.instrument < b.instrument ? -1 : a.instrument > b.instrument ? 1 : 0));
  return out;
}
