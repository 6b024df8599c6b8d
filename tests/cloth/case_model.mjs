// An exported cloth case's model (takigi.cloth.session.export_case: arrays as JSON lists)
// as the typed arrays viewer/src/cloth/solver.ts's ClothModel holds. Shared by replay.mjs
// and bench/bench_cloth_ts.mjs.
export function caseModel(m) {
  return {
    positions: Float64Array.from(m.positions), invMass: Float64Array.from(m.invMass),
    pairs: Int32Array.from(m.pairs), rest: Float64Array.from(m.rest), compliance: Float64Array.from(m.compliance),
    tetherVertex: Int32Array.from(m.tetherVertex), tetherAnchor: Int32Array.from(m.tetherAnchor),
    tetherLength: Float64Array.from(m.tetherLength), group: Int32Array.from(m.group),
    capsuleMask: Int32Array.from(m.capsuleMask), pinIndex: Int32Array.from(m.pinIndex),
    softRange: m.softRange ? Int32Array.from(m.softRange) : undefined,
    threadRange: m.threadRange ? Int32Array.from(m.threadRange) : undefined,
    lineStart: m.lineStart ? Int32Array.from(m.lineStart) : undefined,
    lineK: m.lineK ? Int32Array.from(m.lineK) : undefined,
  };
}
