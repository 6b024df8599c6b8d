// Runs the TypeScript cloth solver (viewer/src/cloth/solver.ts, bundled for node by the
// test) over an exported case: node replay.mjs solver.mjs case.json out.json
// case.json: {model: {...ClothModel arrays as lists}, settings, pins: [[...P*3] per step],
// caps: [[...C*7] per step]}; out.json: {positions: [...V*3]} after the last step.
import { readFileSync, writeFileSync } from "node:fs";
import { pathToFileURL } from "node:url";
import { caseModel } from "./case_model.mjs";

const [solverPath, casePath, outPath] = process.argv.slice(2);
const { ClothSolver } = await import(pathToFileURL(solverPath).href);
const c = JSON.parse(readFileSync(casePath, "utf8"));
const model = caseModel(c.model);
const solver = new ClothSolver(model, c.settings, Float64Array.from(c.pins[0]), Float64Array.from(c.caps[0]));
const t0 = process.hrtime.bigint();
for (let k = 1; k < c.pins.length; k++) solver.step(Float64Array.from(c.pins[k]), Float64Array.from(c.caps[k]));
const ms = Number(process.hrtime.bigint() - t0) / 1e6 / (c.pins.length - 1);
writeFileSync(outPath, JSON.stringify({ positions: Array.from(solver.x), step_ms: ms }));
