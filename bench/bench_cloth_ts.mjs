// The TypeScript cloth step's CPU time in node (V8), several builds of solver.ts in
// interleaved rounds over the same exported case (bench/bench_cloth_ts.py drives it):
//   node bench/bench_cloth_ts.mjs case.json ROUNDS out.json solverA.mjs [solverB.mjs ...]
// case.json: takigi.cloth.session.export_case. Each round builds a fresh solver from the
// case's start and steps it over every step of the case, timed by process.cpuUsage (user +
// system CPU of this process: less sensitive to other processes than wall time); a first
// round of each build warms the JIT and is not counted. out.json: per build, the ms a step of
// each round and the final positions (which must be the same bits for every build).
import { readFileSync, writeFileSync } from "node:fs";
import { pathToFileURL } from "node:url";
import { caseModel } from "../tests/cloth/case_model.mjs";

const [casePath, roundsArg, outPath, ...builds] = process.argv.slice(2);
const c = JSON.parse(readFileSync(casePath, "utf8"));
const model = caseModel(c.model);
const pins = c.pins.map((a) => Float64Array.from(a)), caps = c.caps.map((a) => Float64Array.from(a));
const solvers = [];
for (const b of builds) solvers.push((await import(pathToFileURL(b).href)).ClothSolver);
const out = builds.map((b) => ({ build: b, ms: [], positions: null }));
const rounds = Number(roundsArg);
for (let r = -1; r < rounds; r++) {
  solvers.forEach((Solver, i) => {
    const s = new Solver(model, c.settings, pins[0], caps[0]);
    const u0 = process.cpuUsage();
    for (let k = 1; k < pins.length; k++) s.step(pins[k], caps[k]);
    const u = process.cpuUsage(u0);
    if (r >= 0) out[i].ms.push((u.user + u.system) / 1000 / (pins.length - 1));
    out[i].positions = Array.from(s.x);
  });
}
writeFileSync(outPath, JSON.stringify(out));
