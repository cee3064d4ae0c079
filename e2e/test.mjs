// Real-browser test of the stereodist page: Debian's chromium driven by playwright-core.
//
//   STEREODIST_URL=http://127.0.0.1:PORT/ node e2e/test.mjs
//
// Without STEREODIST_URL it starts `target/release/stereodist serve --port 0` itself
// (or $STEREODIST_BIN). On a failure it saves a screenshot to e2e/artifacts/<test>.png.
import { test, before, after } from "node:test";
import assert from "node:assert/strict";
import { spawn } from "node:child_process";
import { mkdirSync, mkdtempSync, writeFileSync, existsSync, readFileSync } from "node:fs";
import { tmpdir } from "node:os";
import { dirname, join, resolve } from "node:path";
import { fileURLToPath } from "node:url";
import { chromium } from "playwright-core";

const HERE = dirname(fileURLToPath(import.meta.url));
const REPO = resolve(HERE, "..");
const ARTIFACTS = join(HERE, "artifacts");
const CHROMIUM = process.env.CHROMIUM || "/usr/bin/chromium";
const CSV_COLUMNS = "x,y,label,status,x_right,y_right,vertical_offset_px,disparity_px,disparity_sigma_px,distance_m,uncertainty_m,range_m,X_m,Y_m,Z_m,confidence,window,method,camera_source,note";

let server = null;   // a server this script started
let base = process.env.STEREODIST_URL || "";
let context, page;
let truth = null;    // GET /api/pairs/0 → truth
let pair0 = null;
const pageErrors = [];
const figures = [];  // printed at the end: what the page showed against the truth

function startServer() {
  const bin = process.env.STEREODIST_BIN || join(REPO, "target/release/stereodist");
  return new Promise((ok, fail) => {
    const p = spawn(bin, ["serve", "--port", "0"], { stdio: ["ignore", "pipe", "inherit"] });
    let out = "";
    const timer = setTimeout(() => fail(new Error(`no 'serving … at http://…' line from ${bin} in 120 s: ${out}`)), 120000);
    p.stdout.on("data", (d) => {
      out += d;
      const m = out.match(/serving .* at (http:\/\/\S+)/);
      if (m) { clearTimeout(timer); ok({ proc: p, url: m[1] }); }
    });
    p.on("exit", (code) => { clearTimeout(timer); fail(new Error(`${bin} serve exited with ${code}: ${out}`)); });
  });
}

// Runs one test body; on failure saves a screenshot of the page first.
function step(name, body) {
  test(name, async (t) => {
    try {
      await body(t);
    } catch (err) {
      if (page) {
        mkdirSync(ARTIFACTS, { recursive: true });
        const file = join(ARTIFACTS, `${name.replace(/[^A-Za-z0-9_-]+/g, "_")}.png`);
        await page.screenshot({ path: file, fullPage: true }).catch(() => {});
        console.error(`# screenshot: ${file}`);
      }
      throw err;
    }
  });
}

const hook = (fn, arg) => page.evaluate(fn, arg);
const entries = () => hook(() => window.stereodist.entries().length);
const bannerText = async () => ((await page.locator("[data-testid=error-banner]").isVisible())
  ? (await page.locator("[data-testid=error-text]").textContent()) : null);

async function waitIdle() {
  await page.waitForFunction(() => window.stereodist && window.stereodist.busy() === 0, null, { timeout: 120000 });
}
// Waits for the list to reach n entries (or for the error banner) and fails on an error.
async function waitEntries(n) {
  await page.waitForFunction((n) => window.stereodist.busy() === 0 &&
    (window.stereodist.entries().length >= n || !document.getElementById("error-banner").hidden), n, { timeout: 120000 });
  const err = await bannerText();
  assert.equal(err, null, `the page shows an error: ${err}`);
  assert.equal(await entries(), n);
}
async function waitPair(id) {
  await page.waitForFunction((id) => window.stereodist && window.stereodist.loaded() &&
    window.stereodist.pair() && window.stereodist.pair().id === id && window.stereodist.busy() === 0, id, { timeout: 60000 });
}
const toClient = (x, y) => hook(([x, y]) => window.stereodist.imageToClient(x, y), [x, y]);

async function resetView() {
  await page.getByTestId("reset-view").click();
}
// Drags the left view so that picture pixel (x, y) comes to the canvas centre.
async function centreOn(x, y) {
  const p = await toClient(x, y);
  const c = await page.getByTestId("canvas-left").boundingBox();
  await page.mouse.move(p.x, p.y);
  await page.mouse.down();
  await page.mouse.move(c.x + c.width / 2, c.y + c.height / 2, { steps: 8 });
  await page.mouse.up();
}
// Centres picture pixel (x, y), then zooms with the mouse wheel about it until the scale reaches `scale`.
async function zoomAbout(x, y, scale) {
  await centreOn(x, y);
  for (let i = 0; i < 20; i++) {
    const s = (await hook(() => window.stereodist.view())).s;
    if (s >= scale) return;
    const p = await toClient(x, y);
    await page.mouse.move(p.x, p.y);
    await page.mouse.wheel(0, -120);
    await page.waitForFunction((s) => window.stereodist.view().s > s, s);
  }
}
async function clickImage(x, y) {
  const p = await toClient(x, y);
  await page.mouse.click(p.x, p.y);
}
// "9.984 m ± 0.019 m" → [9.984, 0.019]
function parseLength(text) {
  const m = text.match(/(-?\d+(?:\.\d+)?) m(?: ± (\d+(?:\.\d+)?) m)?/);
  assert.ok(m, `no length with a unit in '${text}'`);
  return [Number(m[1]), m[2] != null ? Number(m[2]) : null];
}
async function api(path, opts) {
  const r = await fetch(new URL(path, base), opts);
  return r;
}

before(async () => {
  if (!base) {
    server = await startServer();
    base = server.url;
  }
  if (!base.endsWith("/")) base += "/";
  pair0 = await (await api("api/pairs/0")).json();
  truth = pair0.truth;
  assert.ok(truth && truth.markers && truth.markers.length, "GET /api/pairs/0 has no truth.markers: is the server on the demo scene?");
  assert.ok(existsSync(CHROMIUM), `${CHROMIUM} is missing (apt-get install -y chromium)`);
  const profile = mkdtempSync(join(tmpdir(), "stereodist-e2e-profile-"));
  // a fresh profile (--user-data-dir) each run; the flags keep Chromium off the network
  context = await chromium.launchPersistentContext(profile, {
    executablePath: CHROMIUM,
    headless: true,
    args: ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
      "--disable-background-networking", "--disable-component-update", "--disable-sync"],
    viewport: { width: 1400, height: 900 },
    acceptDownloads: true,
  });
  page = context.pages()[0] || await context.newPage();
  page.on("pageerror", (e) => pageErrors.push(String(e)));
  // (a 4xx answer the test provokes is logged by Chromium as "Failed to load resource")
  page.on("console", (m) => { if (m.type() === "error" && !/Failed to load resource/.test(m.text())) pageErrors.push(`console: ${m.text()}`); });
  page.setDefaultTimeout(60000);
});

after(async () => {
  if (figures.length) console.log(figures.map((f) => `# ${f}`).join("\n"));
  if (context) await context.close().catch(() => {});
  if (server) server.proc.kill();
});

step("the page opens the demo pair", async () => {
  await page.goto(base);
  await waitPair("0");
  await assert.doesNotReject(page.getByTestId("pair-name").textContent());
  assert.match(await page.getByTestId("pair-name").textContent(), new RegExp(pair0.name.replace(/[()]/g, "\\$&")));
  assert.equal(await bannerText(), null);
  // the camera panel is prefilled from the pair, with units
  assert.equal(Number(await page.getByTestId("cam-baseline").inputValue()), pair0.camera.baseline_m);
  assert.ok(Math.abs(Number(await page.getByTestId("cam-hfov").inputValue()) - pair0.camera.hfov_deg) < 1e-6);
  // both canvases show the pictures (not just the dark background)
  const lit = await page.evaluate(() => ["canvas-left", "canvas-right"].map((id) => {
    const c = document.getElementById(id);
    const d = c.getContext("2d").getImageData(0, 0, c.width, c.height).data;
    let n = 0;
    for (let i = 0; i < d.length; i += 4 * 97) if (d[i] + d[i + 1] + d[i + 2] > 150) n++;
    return n;
  }));
  assert.ok(lit[0] > 100 && lit[1] > 100, `canvases look empty: ${lit}`);
});

step("drag pans without measuring; wheel zooms about the cursor", async () => {
  await resetView();
  const v0 = await hook(() => window.stereodist.view());
  const n0 = await entries();
  const p = await toClient(800, 500);
  await page.mouse.move(p.x, p.y);
  await page.mouse.down();
  await page.mouse.move(p.x + 40, p.y + 25, { steps: 5 });
  await page.mouse.up();
  const v1 = await hook(() => window.stereodist.view());
  assert.ok(Math.abs(v1.ox - v0.ox - 40) < 1 && Math.abs(v1.oy - v0.oy - 25) < 1, `pan: ${JSON.stringify([v0, v1])}`);
  await waitIdle();
  assert.equal(await entries(), n0, "a drag must not measure");
  // the picture point under the cursor stays under the cursor when zooming
  const m = truth.markers[0];
  const before = await toClient(m.x, m.y);
  await page.mouse.move(before.x, before.y);
  await page.mouse.wheel(0, -300);
  await page.waitForFunction((s) => window.stereodist.view().s > s, v1.s);
  const afterP = await toClient(m.x, m.y);
  assert.ok(Math.hypot(afterP.x - before.x, afterP.y - before.y) < 1.0, `zoom moved the point: ${JSON.stringify([before, afterP])}`);
  // the right view follows: the same picture pixel at the same place in both canvases
  const [l, r] = await page.evaluate(([x, y]) => [window.stereodist.imageToClient(x, y), window.stereodist.rightImageToClient(x, y)], [m.x, m.y]);
  const bl = await page.getByTestId("canvas-left").boundingBox(), br = await page.getByTestId("canvas-right").boundingBox();
  assert.ok(Math.abs((l.x - bl.x) - (r.x - br.x)) < 1e-6 && Math.abs((l.y - bl.y) - (r.y - br.y)) < 1e-6, "linked views");
  await resetView();
  const v2 = await hook(() => window.stereodist.view());
  assert.ok(Math.abs(v2.s - v0.s) < 1e-9 && Math.abs(v2.ox - v0.ox) < 1e-9, "reset view goes back to the fitted view");
});

step("a click on each marker shows its distance within 1 % of the truth", async () => {
  for (const m of truth.markers) {
    await resetView();
    await zoomAbout(m.x, m.y, 1.5);
    const n = await entries();
    await clickImage(m.x, m.y);
    await waitEntries(n + 1);
    // the exact pixel was measured (nearest pixel centre)
    assert.equal(await page.getByTestId("result-left").textContent(), `(${m.x}, ${m.y}) px`);
    const callout = page.getByTestId("callout");
    assert.ok(await callout.isVisible(), "the callout beside the point is shown");
    const text = await page.getByTestId("callout-distance").textContent();
    const [d, sigma] = parseLength(text);
    const err = (d - m.distance_m) / m.distance_m;
    figures.push(`marker ${m.label}: page shows '${text}' (${(100 * err).toFixed(2)} % off the truth ${m.distance_m} m)`);
    assert.ok(Math.abs(err) < 0.01, `marker ${m.label}: page shows ${text}, truth ${m.distance_m} m`);
    assert.ok(sigma != null && sigma > 0, "an uncertainty is shown");
    assert.match(await page.getByTestId("callout-range").textContent(), /^range \d+(\.\d+)? m$/);
    assert.match(await page.getByTestId("callout-disparity").textContent(), /^disparity \d+\.\d+ px/);
    const status = (await page.getByTestId("callout-status").textContent()).trim();
    assert.ok(status.length > 5, "the status in words");
    const right = await page.getByTestId("result-right").textContent();
    assert.match(right, /^\(\d+\.\d+, \d+\.\d+\) px$/, "the matched point in the right picture");
    // the two patches are drawn (not left black)
    const lit = await page.evaluate(() => ["patch-left", "patch-right"].map((id) => {
      const d = document.getElementById(id).getContext("2d").getImageData(0, 0, 150, 150).data;
      let n = 0;
      for (let i = 0; i < d.length; i += 4) if (d[i] > 40) n++;
      return n;
    }));
    assert.ok(lit[0] > 1000 && lit[1] > 1000, `patches: ${lit}`);
    // the row in the list carries the same distance
    const row = page.getByTestId("measurement-row").last();
    assert.equal(await row.getByTestId("row-distance").textContent(), text);
  }
  // the status colour: ok is green (no warn/bad class)
  const cls = await page.getByTestId("result-status").getAttribute("class");
  const last = await hook(() => window.stereodist.entries().at(-1).m.status);
  if (last === "ok") assert.ok(!/warn|bad/.test(cls), cls);
});

step("the ruler gives the size of a marker board within 3 %", async () => {
  await page.getByTestId("mode-ruler").click();
  {
    // Escape drops a first end: the next two clicks are a new ruler, not one ending there.
    const m = truth.markers[0];
    await resetView();
    const n = await entries();
    await clickImage(m.x - 100, m.y);
    assert.match(await page.getByTestId("mode-hint").textContent(), /first end/);
    await page.keyboard.press("Escape");
    assert.match(await page.getByTestId("mode-hint").textContent(), /click the two ends/);
    await clickImage(m.x - 0.35 * m.width_px, m.y);
    assert.equal(await entries(), n, "one click after Escape must not finish a ruler");
    await page.keyboard.press("Escape");
  }
  for (const m of truth.markers.slice(0, 2)) {
    await resetView();
    await zoomAbout(m.x, m.y, 1.2);
    const xa = m.x - 0.35 * m.width_px, xb = m.x + 0.35 * m.width_px;
    const n = await entries();
    await clickImage(xa, m.y);
    await clickImage(xb, m.y);
    await waitEntries(n + 1);
    const text = await page.getByTestId("callout-between").textContent();
    const [size, sigma] = parseLength(text);
    const want = 0.7 * m.width_m;
    const err = (size - want) / want;
    figures.push(`ruler on the ${m.label} board (±0.35·${m.width_px.toFixed(1)} px): page shows '${text}', truth ${want.toFixed(3)} m (${(100 * err).toFixed(2)} %)`);
    assert.ok(Math.abs(err) < 0.03, `ruler on ${m.label}: ${text}, want ${want} m`);
    assert.ok(sigma != null);
    assert.match(await page.getByTestId("result-between").textContent(), /^size \d+\.\d+ m ± \d+\.\d+ m$/);
  }
  await page.getByTestId("mode-point").click();
});

step("labels are editable; CSV and JSON export; delete", async () => {
  const n = await entries();
  const first = page.getByTestId("measurement-row").first().getByTestId("row-label");
  await first.fill("board, near");
  const json = await hook(() => window.stereodist.exportJSON());
  // JSON: the API's measurement objects (two points and a between object per ruler)
  assert.equal(json[0].label, "board, near");
  for (const k of ["x", "y", "status", "x_right", "distance_m", "uncertainty_m", "range_m", "point_m", "confidence", "window", "method", "camera_source", "note"]) {
    assert.ok(k in json[0], `JSON field ${k}`);
  }
  assert.ok(json.some((o) => "between_m" in o), "a ruler's between object");
  // CSV through the button: a real download
  const [dl] = await Promise.all([page.waitForEvent("download"), page.getByTestId("export-csv").click()]);
  const csv = readFileSync(await dl.path(), "utf8").split("\n");
  assert.equal(csv[0], CSV_COLUMNS);
  assert.ok(csv[1].startsWith(`${truth.markers[0].x},${truth.markers[0].y},"board, near",`), csv[1]);
  assert.ok(csv.some((l) => l.startsWith("# between_m,")), "the ruler's between line");
  const [dj] = await Promise.all([page.waitForEvent("download"), page.getByTestId("export-json").click()]);
  assert.deepEqual(JSON.parse(readFileSync(await dj.path(), "utf8")), json);
  // delete the last one
  await page.getByTestId("measurement-row").last().getByTestId("row-delete").click();
  assert.equal(await entries(), n - 1);
  assert.equal(await page.getByTestId("list-count").textContent(), String(n - 1));
});

// Waits until the first entry's distance is `want` (relative 1e-6), failing on an error banner.
async function waitFirstDistance(want) {
  await page.waitForFunction((d) => window.stereodist.busy() === 0 &&
    (Math.abs(window.stereodist.entries()[0].m.distance_m - d) < 1e-6 * d || !document.getElementById("error-banner").hidden), want, { timeout: 60000 });
  assert.equal(await bannerText(), null);
  const got = await hook(() => window.stereodist.entries()[0].m.distance_m);
  assert.ok(Math.abs(got - want) < 1e-6 * want, `first distance ${got}, want ${want}`);
}

step("a camera change re-measures the list", async () => {
  const before = await hook(() => window.stereodist.entries()[0].m.distance_m);
  const input = page.getByTestId("cam-baseline");
  await input.fill("0.4");
  await input.press("Tab");   // 'change'
  await waitFirstDistance(2 * before);
  figures.push(`baseline 0.2 m → 0.4 m: first point ${before.toFixed(3)} m → ${(await hook(() => window.stereodist.entries()[0].m.distance_m)).toFixed(3)} m`);
  await page.getByTestId("camera-reset").click();
  await waitFirstDistance(before);
  assert.equal(await bannerText(), null);
});

// Types a value into a camera-panel field and leaves it ('change'), then waits for the re-measure.
async function setField(testid, value) {
  const input = page.getByTestId(testid);
  await input.fill(value);
  await input.press("Tab");
  await waitIdle();
}

step("a bad search range shows the API's error and keeps the list", async () => {
  const n = await entries();
  assert.ok(n > 0, "the list has measurements");
  const kept = await hook(() => JSON.stringify(window.stereodist.exportJSON()));
  // prefilled from the pair
  assert.equal(Number(await page.getByTestId("cam-min-disp").inputValue()), pair0.min_disp_px);
  assert.equal(Number(await page.getByTestId("cam-max-disp").inputValue()), pair0.max_disp_px);
  // "to" first, so that no valid range is measured on the way to 10…0
  await setField("cam-max-disp", "0");
  await setField("cam-min-disp", "10");
  const msg = await bannerText();
  assert.ok(msg, "the banner shows an error");
  const m = truth.markers[0];
  const r = await api("api/pairs/0/measure", { method: "POST", headers: { "Content-Type": "application/json" },
    body: JSON.stringify({ points: [{ x: m.x, y: m.y }], min_disp_px: 10, max_disp_px: 0 }) });
  assert.equal(r.status, 422);
  assert.equal(msg.trim(), (await r.json()).error, "the banner shows the API's own error");
  figures.push(`search range 10 px … 0 px: banner says '${msg.trim()}'`);
  assert.equal(await entries(), n, "the list stays");
  assert.equal(await hook(() => JSON.stringify(window.stereodist.exportJSON())), kept, "the measurements stay as they were");
  assert.equal(await page.getByTestId("cam-min-disp").inputValue(), "10", "the range typed stays shown");
  // back to the pair's range: measuring works again
  await page.getByTestId("camera-reset").click();
  await waitIdle();
  assert.equal(await bannerText(), null);
  assert.equal(Number(await page.getByTestId("cam-min-disp").inputValue()), pair0.min_disp_px);
  assert.equal(Number(await page.getByTestId("cam-max-disp").inputValue()), pair0.max_disp_px);
  assert.equal(await hook(() => JSON.stringify(window.stereodist.exportJSON())), kept);
});

step("upload a pair and measure it", async () => {
  const dir = mkdtempSync(join(tmpdir(), "stereodist-e2e-"));
  const files = [];
  for (const side of ["left", "right"]) {
    const r = await api(pair0[`${side}_url`]);
    assert.equal(r.status, 200);
    const f = join(dir, `demo_${side}.png`);
    writeFileSync(f, Buffer.from(await r.arrayBuffer()));
    files.push(f);
  }
  // plain PNGs carry no camera constants: give the demo's in the "open another pair" panel
  await page.getByTestId("upload-baseline").fill(String(pair0.camera.baseline_m));
  await page.getByTestId("upload-hfov").fill(String(pair0.camera.hfov_deg));
  // given in the wrong order: the page orders them by name
  await page.getByTestId("file-input").setInputFiles([files[1], files[0]]);
  await page.waitForFunction(() => (window.stereodist.pair().id !== "0" && window.stereodist.loaded()) ||
    !document.getElementById("error-banner").hidden, null, { timeout: 60000 });
  assert.equal(await bannerText(), null);
  const p = await hook(() => window.stereodist.pair());
  await waitPair(p.id);
  assert.equal(p.width, pair0.width);
  assert.equal(await entries(), 0, "a new pair starts with an empty list");
  assert.match(await page.getByTestId("pair-name").textContent(), new RegExp(`${p.width} × ${p.height} px`));
  // the camera panel shows the new pair's constants
  assert.equal(Number(await page.getByTestId("cam-baseline").inputValue()), pair0.camera.baseline_m);
  assert.ok(Math.abs(Number(await page.getByTestId("cam-hfov").inputValue()) - pair0.camera.hfov_deg) < 1e-6);
  const m = truth.markers[0];
  await zoomAbout(m.x, m.y, 1.5);
  await clickImage(m.x, m.y);
  await waitEntries(1);
  const text = await page.getByTestId("callout-distance").textContent();
  const [d] = parseLength(text);
  figures.push(`uploaded pair ${p.id}: marker ${m.label} shows '${text}'`);
  assert.ok(Math.abs(d - m.distance_m) / m.distance_m < 0.01, `uploaded pair: ${text}, truth ${m.distance_m} m`);
});

step("drag and drop of two pictures opens a pair", async () => {
  const before = await hook(() => window.stereodist.pair().id);
  await page.evaluate(async ([l, r]) => {
    const dt = new DataTransfer();
    for (const [u, n] of [[r, "drop_right.png"], [l, "drop_left.png"]]) {
      const b = await (await fetch(u)).blob();
      dt.items.add(new File([b], n, { type: "image/png" }));
    }
    for (const type of ["dragenter", "dragover", "drop"]) {
      document.body.dispatchEvent(new DragEvent(type, { bubbles: true, cancelable: true, dataTransfer: dt }));
    }
  }, [pair0.left_url, pair0.right_url]);
  await page.waitForFunction((id) => (window.stereodist.pair().id !== id && window.stereodist.loaded()) ||
    !document.getElementById("error-banner").hidden, before, { timeout: 60000 });
  assert.equal(await bannerText(), null);
  const p = await hook(() => window.stereodist.pair());
  await waitPair(p.id);
  assert.match(p.name, /drop_left/, `the left file is the left picture: ${p.name}`);
  assert.equal(await page.getByTestId("pair-select").inputValue(), p.id);
});

step("upload one MPO stereo photograph", async (t) => {
  const mpo = resolve(REPO, "../shared/data/mpo/frozenpond.mpo");
  if (!existsSync(mpo)) { t.skip(`${mpo} is missing`); return; }
  // a Nintendo 3DS file: two 640×480 frames, no baseline or focal length in it
  await page.getByTestId("upload-baseline").fill("0.035");
  await page.getByTestId("upload-hfov").fill("60");
  const before = await hook(() => window.stereodist.pair().id);
  await page.getByTestId("file-input-2").setInputFiles([mpo]);
  await page.waitForFunction((id) => (window.stereodist.pair().id !== id && window.stereodist.loaded()) ||
    !document.getElementById("error-banner").hidden, before, { timeout: 60000 });
  assert.equal(await bannerText(), null);
  const p = await hook(() => window.stereodist.pair());
  await waitPair(p.id);
  assert.deepEqual([p.width, p.height], [640, 480]);
  await clickImage(320, 240);
  await waitEntries(1);
  const st = await hook(() => window.stereodist.entries()[0].m.status);
  figures.push(`MPO ${p.name}: pair ${p.id} ${p.width}×${p.height} px, search ${p.min_disp_px}…${p.max_disp_px} px, a click at (320, 240) gives status ${st}: '${(await page.getByTestId("callout-status").textContent()).trim()}'`);
  // the 3DS cameras converge: search −128…0 px (each change re-measures the list)
  assert.equal(Number(await page.getByTestId("cam-min-disp").inputValue()), p.min_disp_px, "prefilled from the pair");
  assert.equal(Number(await page.getByTestId("cam-max-disp").inputValue()), p.max_disp_px);
  await setField("cam-min-disp", "-128");
  await setField("cam-max-disp", "0");
  assert.equal(await bannerText(), null);
  const [req] = await Promise.all([
    page.waitForRequest((q) => q.method() === "POST" && /\/measure$/.test(q.url())),
    clickImage(320, 240),
  ]);
  const sent = req.postDataJSON();
  assert.deepEqual([sent.min_disp_px, sent.max_disp_px], [-128, 0], "the range is sent with the measure request");
  await waitEntries(2);
  const m2 = await hook(() => window.stereodist.entries()[1].m);
  const dispText = await page.getByTestId("callout-disparity").textContent();
  const dm = dispText.match(/^disparity (-?\d+\.\d+) px/);
  assert.ok(dm, `no disparity in '${dispText}'`);
  const disp = Number(dm[1]);
  figures.push(`MPO with search −128…0 px: a click at (320, 240) gives status ${m2.status}, '${dispText}', '${await page.getByTestId("callout-distance").textContent()}'`);
  assert.notEqual(m2.status, "inconsistent");
  assert.ok(disp >= -110 && disp <= -85, `disparity ${disp} px, want −110…−85 px`);
  // the first point was re-measured with the new range too
  assert.notEqual(await hook(() => window.stereodist.entries()[0].m.status), "inconsistent");
  // again with the right picture aligned: the notes bar says what was found
  await page.getByTestId("upload-baseline").fill("0.035");
  await page.getByTestId("upload-hfov").fill("60");
  await page.getByTestId("upload-align").check();
  await page.getByTestId("file-input-2").setInputFiles([mpo]);
  await page.waitForFunction((id) => (window.stereodist.pair().id !== id && window.stereodist.loaded()) ||
    !document.getElementById("error-banner").hidden, p.id, { timeout: 120000 });
  assert.equal(await bannerText(), null);
  const pa = await hook(() => window.stereodist.pair());
  await waitPair(pa.id);
  const notes = page.getByTestId("notes");
  assert.ok(await notes.isVisible(), "the notes bar is shown");
  const nt = (await notes.textContent()).trim();
  figures.push(`MPO uploaded with align: notes bar '${nt}'`);
  assert.match(nt, /right picture aligned/);
  await page.getByTestId("upload-align").uncheck();
  for (const id of ["upload-baseline", "upload-hfov"]) await page.getByTestId(id).fill("");
});

step("a broken upload shows the server's error", async () => {
  const dir = mkdtempSync(join(tmpdir(), "stereodist-e2e-"));
  const bad = join(dir, "left.png");
  writeFileSync(bad, "this is a text file, not a picture\n");
  const good = join(dir, "right.png");
  writeFileSync(good, Buffer.from(await (await api(pair0.right_url)).arrayBuffer()));
  const before = await hook(() => window.stereodist.pair().id);
  await page.getByTestId("file-input").setInputFiles([bad, good]);
  await page.getByTestId("error-banner").waitFor({ state: "visible", timeout: 60000 });
  const msg = (await page.getByTestId("error-text").textContent()).trim();
  figures.push(`broken upload: banner says '${msg}'`);
  // the banner shows the API's own `error` text
  const form = new FormData();
  form.append("left", new Blob([readFileSync(bad)]), "left.png");
  form.append("right", new Blob([readFileSync(good)]), "right.png");
  const r = await api("api/pairs", { method: "POST", body: form });
  assert.ok(r.status >= 400 && r.status < 500, `status ${r.status}`);
  assert.equal(msg, (await r.json()).error);
  assert.equal(await hook(() => window.stereodist.pair().id), before, "the pair shown stays");
  await page.getByTestId("error-close").click();
  assert.equal(await bannerText(), null);
  // one broken picture on its own (as a stereo photo)
  await page.getByTestId("file-input").setInputFiles([bad]);
  await page.getByTestId("error-banner").waitFor({ state: "visible", timeout: 60000 });
  assert.ok((await page.getByTestId("error-text").textContent()).trim().length > 0);
  await page.getByTestId("error-close").click();
});

step("depth overlay with a hover readout", async (t) => {
  await page.getByTestId("pair-select").selectOption("0");
  await waitPair("0");
  const probe = await api("api/pairs/0/depth");
  if (probe.status === 404 || probe.status === 501) {
    t.skip(`the server has no depth map yet (${probe.status})`);
    return;
  }
  await page.getByTestId("depth-toggle").check();
  await page.getByTestId("colorbar").waitFor({ state: "visible", timeout: 180000 });
  const m = truth.markers[0];
  await resetView();
  await zoomAbout(m.x, m.y, 1.5);
  const p = await toClient(m.x, m.y);
  await page.mouse.move(p.x, p.y);
  const text = await page.getByTestId("hover").textContent();
  assert.match(text, new RegExp(`x ${m.x} px, y ${m.y} px`));
  const dm = text.match(/depth (\d+(?:\.\d+)?) m/);
  assert.ok(dm, `no depth in '${text}'`);
  figures.push(`depth overlay at marker ${m.label}: hover shows '${text}'`);
  assert.ok(Math.abs(Number(dm[1]) - m.distance_m) / m.distance_m < 0.05, text);
  await page.getByTestId("depth-toggle").uncheck();
});

step("no script errors on the page", async () => {
  // a narrower window re-lays the views out
  await page.setViewportSize({ width: 1000, height: 760 });
  await page.waitForTimeout(300);
  await page.setViewportSize({ width: 1400, height: 900 });
  await page.waitForTimeout(300);
  assert.deepEqual(pageErrors, []);
});
