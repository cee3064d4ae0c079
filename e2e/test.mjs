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
  await page.getByTestId("canvas-left").scrollIntoViewIfNeeded();
  const p = await toClient(x, y);
  await page.mouse.click(p.x, p.y);
}
// "9.984 m ± 0.019 m" → [9.984, 0.019]
function parseLength(text) {
  const m = text.match(/(-?\d+(?:\.\d+)?) m(?: ± (\d+(?:\.\d+)?) m)?/);
  assert.ok(m, `no length with a unit in '${text}'`);
  return [Number(m[1]), m[2] != null ? Number(m[2]) : null];
}
// The run's API token, read from the page as its script reads it: every /api/ request
// carries it.
let token = "";
async function api(path, opts = {}) {
  const headers = { ...(opts.headers || {}), "X-Stereodist-Token": token };
  const r = await fetch(new URL(path, base), { ...opts, headers });
  return r;
}

before(async () => {
  if (!base) {
    server = await startServer();
    base = server.url;
  }
  if (!base.endsWith("/")) base += "/";
  const html = await (await fetch(base)).text();
  token = (html.match(/<meta name="stereodist-token" content="([0-9a-f]+)">/) || [])[1] || "";
  assert.ok(token, "the page holds no API token");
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
  assert.equal(await page.getByTestId("cam-baseline").inputValue(), `${pair0.camera.baseline_m} m`);
  assert.ok(Math.abs(parseFloat(await page.getByTestId("cam-hfov").inputValue()) - pair0.camera.hfov_deg) < 1e-6);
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
  await input.fill("0.4m");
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
  await page.getByTestId("upload-baseline").fill(`${pair0.camera.baseline_m}m`);
  await page.getByTestId("upload-hfov").fill(`${pair0.camera.hfov_deg}deg`);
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
  assert.equal(await page.getByTestId("cam-baseline").inputValue(), `${pair0.camera.baseline_m} m`);
  assert.ok(Math.abs(parseFloat(await page.getByTestId("cam-hfov").inputValue()) - pair0.camera.hfov_deg) < 1e-6);
  // the form is cleared for the next pair
  assert.equal(await page.getByTestId("upload-baseline").inputValue(), "");
  assert.equal(await page.getByTestId("upload-hfov").inputValue(), "");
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
  await page.getByTestId("upload-baseline").fill("0.2m");
  await page.getByTestId("upload-hfov").fill("50deg");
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
  await page.getByTestId("upload-baseline").fill("3.5cm");
  await page.getByTestId("upload-hfov").fill("60deg");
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
  await page.getByTestId("upload-baseline").fill("3.5cm");
  await page.getByTestId("upload-hfov").fill("60deg");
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


// ---------- issue 14: units, fields, honesty, precision, session, phone, keyboard, axe ----------

const AXE = join(HERE, "node_modules/axe-core/axe.min.js");
// axe-core's serious and critical violations on the page as it is now
async function axeSerious(p = page) {
  if (!(await p.evaluate(() => !!window.axe))) await p.addScriptTag({ path: AXE });
  const r = await p.evaluate(async () => {
    const res = await window.axe.run(document, { resultTypes: ["violations"] });
    return res.violations.map((v) => ({ id: v.id, impact: v.impact, n: v.nodes.length, where: v.nodes.slice(0, 3).map((n) => n.target.join(" ")) }));
  });
  return { all: r, bad: r.filter((v) => v.impact === "serious" || v.impact === "critical") };
}
async function backToDemo() {
  await page.getByTestId("pair-select").selectOption("0");
  await waitPair("0");
}
async function measureAt(x, y) {
  const n = await entries();
  await clickImage(x, y);
  await waitEntries(n + 1);
  return hook(() => window.stereodist.entries().at(-1));
}
const isAttention = (testid) => page.getByTestId(testid).evaluate((el) => el.classList.contains("attention") && el.getAttribute("aria-invalid") === "true");

step("axe-core: no serious or critical violation on the demo, after a measurement, with the help open", async () => {
  await backToDemo();
  const a = await axeSerious();
  figures.push(`axe on the demo: ${a.all.length} violations (${a.all.map((v) => `${v.id}/${v.impact}`).join(", ") || "none"})`);
  assert.deepEqual(a.bad, [], JSON.stringify(a.bad));
  const m = truth.markers[1];
  await resetView();
  await measureAt(m.x, m.y);
  const b = await axeSerious();
  figures.push(`axe after a measurement: ${b.all.length} violations (${b.all.map((v) => `${v.id}/${v.impact}`).join(", ") || "none"})`);
  assert.deepEqual(b.bad, [], JSON.stringify(b.bad));
  await page.keyboard.press("Escape");
  await page.locator("body").press("?");
  assert.ok(await page.getByTestId("help").isVisible(), "? opens the help");
  assert.equal(await page.getByTestId("help-open").getAttribute("aria-expanded"), "true");
  const c = await axeSerious();
  figures.push(`axe with the help open: ${c.all.length} violations (${c.all.map((v) => `${v.id}/${v.impact}`).join(", ") || "none"})`);
  assert.deepEqual(c.bad, [], JSON.stringify(c.bad));
  assert.match(await page.getByTestId("help").textContent(), /one standard deviation/);
  await page.keyboard.press("Escape");
  assert.ok(!(await page.getByTestId("help").isVisible()), "Escape closes the help");
});

step("shortcuts and pressed state: P R B, + − 0, Delete and undo", async () => {
  await page.locator("body").click({ position: { x: 5, y: 5 } });
  for (const [key, id] of [["r", "mode-ruler"], ["b", "mode-box"], ["p", "mode-point"]]) {
    await page.keyboard.press(key);
    assert.equal(await page.getByTestId(id).getAttribute("aria-pressed"), "true", `${key} presses ${id}`);
  }
  assert.equal(await page.getByTestId("mode-ruler").getAttribute("aria-pressed"), "false");
  const s0 = (await hook(() => window.stereodist.view())).s;
  await page.keyboard.press("+");
  const s1 = (await hook(() => window.stereodist.view())).s;
  assert.ok(s1 > s0 * 1.2, `+ zooms in: ${s0} → ${s1}`);
  await page.keyboard.press("-");
  await page.keyboard.press("0");
  assert.ok(Math.abs((await hook(() => window.stereodist.view())).s - s0) < 1e-9, "0 fits");
  const n = await entries();
  assert.ok(n > 0);
  const sel = await hook(() => window.stereodist.selected().id);
  await page.keyboard.press("Delete");
  assert.equal(await entries(), n - 1, "Delete removes the selected measurement");
  assert.ok(!(await hook(() => window.stereodist.entries().map((e) => e.id))).includes(sel));
  await page.getByTestId("undo").click();
  assert.equal(await entries(), n, "undo brings it back");
  await page.getByTestId("clear-list").click();
  assert.equal(await entries(), 0);
  await page.keyboard.press("Control+z");
  assert.equal(await entries(), n, "undo after clear");
});

step("units as the CLI: 50cm is 0.5 m, a bare 3.5 is refused with the CLI's words and the field marked", async () => {
  await backToDemo();
  const m = truth.markers[0];
  if (!(await entries())) { await resetView(); await measureAt(m.x, m.y); }
  const before = await hook(() => window.stereodist.entries()[0].m.distance_m);
  const kept = await hook(() => JSON.stringify(window.stereodist.exportJSON()));
  await setField("cam-baseline", "3.5");
  const msg = await bannerText();
  figures.push(`baseline '3.5': banner says '${msg}'`);
  assert.ok(msg && /length '3\.5': a unit is required/.test(msg), `refused: ${msg}`);
  assert.ok(await isAttention("cam-baseline"), "the baseline field is marked from the answer's field");
  assert.equal(await hook(() => JSON.stringify(window.stereodist.exportJSON())), kept, "nothing re-measured");
  await setField("cam-baseline", "50cm");
  await waitFirstDistance(before * 2.5);
  assert.ok(!(await isAttention("cam-baseline")));
  const cam = await hook(() => window.stereodist.entries()[0].m.camera_source);
  assert.match(cam, /baseline_m 0\.5/, cam);
  figures.push(`baseline '50cm': first point ${before.toFixed(3)} m → ${(before * 2.5).toFixed(3)} m`);
  // an angle with its unit
  await setField("cam-hfov", "2.2deg");
  assert.equal(await bannerText(), null);
  assert.ok(Math.abs(Number(await page.getByTestId("cam-focal").inputValue()) - pair0.width / (2 * Math.tan(1.1 * Math.PI / 180))) < 0.01);
  await page.getByTestId("camera-reset").click();
  await waitFirstDistance(before);
  // display units: cm and ft in
  await page.getByTestId("unit-select").selectOption("cm");
  assert.match(await page.getByTestId("row-distance").first().textContent(), /^\d+(\.\d+)? cm ± \d+(\.\d+)? cm$/);
  await page.getByTestId("unit-select").selectOption("ftin");
  assert.match(await page.getByTestId("row-distance").first().textContent(), /^\d+ ft \d+\.\d in ± \d+\.\d+ in$/);
  await page.getByTestId("unit-select").selectOption("m");
});

step("an upload without constants names every missing field at once and keeps the files", async () => {
  const dir = mkdtempSync(join(tmpdir(), "stereodist-e2e-"));
  const files = [];
  for (const side of ["left", "right"]) {
    const f = join(dir, `nofields_${side}.png`);
    writeFileSync(f, Buffer.from(await (await api(pair0[`${side}_url`])).arrayBuffer()));
    files.push(f);
  }
  const before = await hook(() => window.stereodist.pair().id);
  await page.getByTestId("upload-hfov").fill("50");
  await page.getByTestId("file-input-2").setInputFiles(files);
  await page.getByTestId("error-banner").waitFor({ state: "visible", timeout: 60000 });
  const bare = await bannerText();
  assert.match(bare, /angle '50': a unit is required/);
  assert.ok(await isAttention("upload-hfov"));
  await page.getByTestId("upload-hfov").fill("");
  await page.getByTestId("retry-upload").click();
  await page.waitForFunction(() => /neither/.test(document.getElementById("error-text").textContent), null, { timeout: 60000 });
  const msg = await bannerText();
  figures.push(`upload without constants: '${msg}'`);
  assert.match(msg, /baseline/);
  assert.match(msg, /field of view/);
  assert.ok(await isAttention("upload-baseline") && await isAttention("upload-hfov"), "both fields marked");
  assert.match(await page.getByTestId("chosen-files").textContent(), /nofields_left\.png/);
  assert.equal(await hook(() => window.stereodist.pair().id), before);
  await page.getByTestId("upload-baseline").fill("20cm");
  await page.getByTestId("upload-hfov").fill("50deg");
  await page.getByTestId("retry-upload").click();
  await page.waitForFunction((id) => window.stereodist.pair().id !== id && window.stereodist.loaded(), before, { timeout: 60000 });
  assert.equal(await bannerText(), null);
  assert.equal((await hook(() => window.stereodist.pair())).camera.baseline_m, 0.2);
  assert.equal(await page.getByTestId("upload-baseline").inputValue(), "", "cleared for the next pair");
  assert.ok(await page.getByTestId("retry-upload").isHidden());
});

step("the overlay and the answers follow a baseline change", async (t) => {
  await backToDemo();
  const probe = await api("api/pairs/0/depth");
  if (probe.status !== 200) { t.skip(`no depth map (${probe.status})`); return; }
  await page.getByTestId("depth-toggle").check();
  await page.getByTestId("colorbar").waitFor({ state: "visible", timeout: 180000 });
  // the board's centre, or the nearest pixel beside it with a depth
  const m0 = truth.markers[2];
  const m = { ...m0 };
  for (const [dx, dy] of [[0, 0], [3, 0], [-3, 0], [0, 3], [0, -3], [6, 0], [-6, 0]]) {
    if (Number.isFinite(await hook(([x, y]) => window.stereodist.depth().at(x, y), [m0.x + dx, m0.y + dy]))) { m.x = m0.x + dx; m.y = m0.y + dy; break; }
  }
  const z0 = await hook(([x, y]) => window.stereodist.depth().at(x, y), [m.x, m.y]);
  assert.ok(Number.isFinite(z0), `a depth at the ${m.label} board`);
  const lo0 = Number(await page.getByTestId("colorbar").getAttribute("data-lo"));
  const hi0 = Number(await page.getByTestId("colorbar").getAttribute("data-hi"));
  assert.ok(lo0 > 0 && hi0 > lo0, `percentile range ${lo0}…${hi0}`);
  await resetView();
  const e0 = await measureAt(m.x, m.y);
  const n = await entries();
  await setField("cam-baseline", "0.3m");
  await page.waitForFunction(([x, y, z]) => Math.abs(window.stereodist.depth().at(x, y) - 1.5 * z) < 1e-3 * z, [m.x, m.y, z0]);
  await page.waitForFunction(([n, d]) => window.stereodist.busy() === 0 && Math.abs(window.stereodist.entries()[n - 1].m.distance_m - 1.5 * d) < 1e-6 * d, [n, e0.m.distance_m]);
  const z1 = await hook(([x, y]) => window.stereodist.depth().at(x, y), [m.x, m.y]);
  const d1 = await hook((n) => window.stereodist.entries()[n - 1].m.distance_m, n);
  figures.push(`baseline 0.2 → 0.3 m at the ${m.label} board: overlay ${z0.toFixed(2)} → ${z1.toFixed(2)} m, click ${e0.m.distance_m.toFixed(2)} → ${d1.toFixed(2)} m`);
  assert.ok(Math.abs(z1 - d1) / d1 < 0.05, `overlay ${z1} and click ${d1} agree`);
  assert.ok(Math.abs(Number(await page.getByTestId("colorbar").getAttribute("data-lo")) - 1.5 * lo0) < 1e-3 * lo0, "the colour bar follows");
  await page.getByTestId("canvas-left").scrollIntoViewIfNeeded();
  const p = await toClient(m.x, m.y);
  await page.mouse.move(p.x + 20, p.y + 20);
  await page.mouse.move(p.x, p.y);
  const hv = await page.getByTestId("hover").textContent();
  const hm = hv.match(/depth (\d+(?:\.\d+)?) m/);
  assert.ok(hm && Math.abs(Number(hm[1]) - z1) < 0.01 * z1, `hover: ${hv}`);
  // a principal point that puts the far board beyond infinity: its status changes
  const far = truth.markers.at(-1);
  await resetView();
  const ef = await measureAt(far.x, far.y);
  assert.equal(ef.m.status, "ok");
  const cxr = pair0.camera.cx_left_px - ef.m.disparity_px - 3;
  await setField("cam-cx-right", String(cxr));
  await page.waitForFunction((id) => window.stereodist.busy() === 0 && window.stereodist.entries().find((e) => e.id === id).m.distance_m == null, ef.id);
  const row = page.getByTestId("measurement-row").last();
  const st = (await row.getByTestId("row-status").textContent()).trim();
  figures.push(`cx_right ${cxr.toFixed(1)} px: the ${far.label} board's status ${ef.m.status} → ${st}, the row says '${await row.getByTestId("row-distance").textContent()}'`);
  assert.equal(await row.getByTestId("row-distance").textContent(), "no reliable distance");
  assert.notEqual(st, "ok", "the status shown follows the new camera");
  await page.getByTestId("camera-reset").click();
  await waitIdle();
  await page.getByTestId("depth-toggle").uncheck();
});

step("no reliable distance for a point that is not ok, and no size for an unsure ruler", async () => {
  await backToDemo();
  await resetView();
  // an older server may still send a distance with a non-ok status: the page must not show it
  await page.route("**/api/pairs/0/measure", async (route) => {
    const res = await route.fetch();
    const j = await res.json();
    const first = j.measurements[0];
    first.status = "ambiguous";
    j.status_text[0] = "ambiguous: a repeated pattern — try a larger area or another point";
    await route.fulfill({ response: res, json: j });
  });
  const m = truth.markers[0];
  try {
    const e = await measureAt(m.x, m.y);
    assert.equal(e.m.status, "ambiguous");
    assert.equal(await page.getByTestId("result-distance").textContent(), "no reliable distance");
    assert.equal(await page.getByTestId("callout-distance").textContent(), "no reliable distance");
    assert.match(await page.getByTestId("result-status").textContent(), /repeated pattern/);
    assert.equal(await page.getByTestId("measurement-row").last().getByTestId("row-distance").textContent(), "no reliable distance");
    assert.match(await page.getByTestId("announce").textContent(), /no reliable distance/);
    // a ruler whose first end is unsure shows no size
    await page.getByTestId("mode-ruler").click();
    const n = await entries();
    await clickImage(m.x - 0.35 * m.width_px, m.y);
    await clickImage(m.x + 0.35 * m.width_px, m.y);
    await waitEntries(n + 1);
    const between = await page.getByTestId("result-between").textContent();
    figures.push(`an unsure ruler end: '${between}'`);
    assert.match(between, /^no size: end a is ambiguous/);
    assert.doesNotMatch(await page.getByTestId("callout-between").textContent(), /\d m/);
  } finally {
    await page.unroute("**/api/pairs/0/measure");
    await page.getByTestId("mode-point").click();
  }
});

step("a dragged match re-fits from there and is marked by hand; the cost curve picks another minimum", async () => {
  await backToDemo();
  const m = truth.markers[0];
  await resetView();
  await zoomAbout(m.x, m.y, 1.5);
  const e = await measureAt(m.x, m.y);
  const r0 = await hook(([x, y]) => window.stereodist.rightImageToClient(x, y), [e.m.x_right, e.m.y_right]);
  const [req] = await Promise.all([
    page.waitForRequest((q) => q.method() === "POST" && /\/measure$/.test(q.url())),
    (async () => {
      await page.mouse.move(r0.x, r0.y);
      await page.mouse.down();
      await page.mouse.move(r0.x + 30, r0.y, { steps: 6 });
      await page.mouse.up();
    })(),
  ]);
  const sent = req.postDataJSON();
  const s = (await hook(() => window.stereodist.view())).s;
  const want = e.m.disparity_px - 30 / s;
  assert.ok(sent.min_disp_px <= want && sent.max_disp_px >= want && sent.max_disp_px - sent.min_disp_px <= 10, `narrow search about ${want}: ${JSON.stringify(sent)}`);
  await page.waitForFunction((id) => window.stereodist.busy() === 0 && window.stereodist.entries().find((x) => x.id === id).hand, e.id);
  const e1 = await hook((id) => window.stereodist.entries().find((x) => x.id === id), e.id);
  figures.push(`match dragged 30 px: disparity ${e.m.disparity_px.toFixed(2)} → ${e1.m.disparity_px != null ? e1.m.disparity_px.toFixed(2) : e1.m.candidate_disparity_px} px, status ${e1.m.status}`);
  assert.ok(await page.getByTestId("result-hand").isVisible(), "marked as corrected by hand");
  assert.notEqual(e1.m.disparity_px, e.m.disparity_px);
  // the curve: a click at its chosen minimum brings the first match back
  const chart = page.getByTestId("cost-chart");
  const box = await chart.boundingBox();
  const c = e.curve;
  const W = 320, L = 38, R = 8;
  const x = L + ((e.m.disparity_px - c.min_disp_px) / (c.cost.length - 1)) * (W - L - R);
  await chart.click({ position: { x: (x / W) * box.width, y: box.height / 2 } });
  await page.waitForFunction(([id, d]) => window.stereodist.busy() === 0 && Math.abs(window.stereodist.entries().find((x) => x.id === id).m.disparity_px - d) < 0.05, [e.id, e.m.disparity_px]);
});

step("box mode sends a box item (the server's answer or its error shown)", async () => {
  await backToDemo();
  await resetView();
  await page.keyboard.press("b");
  const m = truth.markers[0];
  const a = await toClient(m.x - 20, m.y - 15), b = await toClient(m.x + 20, m.y + 15);
  const n = await entries();
  const [req] = await Promise.all([
    page.waitForRequest((q) => q.method() === "POST" && /\/measure$/.test(q.url())),
    (async () => { await page.mouse.move(a.x, a.y); await page.mouse.down(); await page.mouse.move(b.x, b.y, { steps: 6 }); await page.mouse.up(); })(),
  ]);
  const item = req.postDataJSON().points[0];
  assert.ok(Array.isArray(item.box) && item.box.length === 4, JSON.stringify(item));
  assert.ok(Math.abs(item.box[0] - (m.x - 20)) <= 1 && Math.abs(item.box[3] - (m.y + 15)) <= 1, JSON.stringify(item.box));
  await page.waitForFunction((n) => window.stereodist.busy() === 0 && (window.stereodist.entries().length > n || !document.getElementById("error-banner").hidden), n);
  const err = await bannerText();
  if (err) {
    const r = await api("api/pairs/0/measure", { method: "POST", headers: { "Content-Type": "application/json" }, body: JSON.stringify({ points: [item] }) });
    assert.equal(err, (await r.json()).error, "the server's own error");
    figures.push(`box: the server refuses it: '${err}'`);
    await page.getByTestId("error-close").click();
  } else {
    const e = await hook(() => window.stereodist.entries().at(-1));
    figures.push(`box: ${e.m.status} ${e.m.distance_m} m`);
    assert.ok(e.m.box);
  }
  await page.keyboard.press("p");
});

step("the session survives a reload; JSON import and the annotated picture", async () => {
  await backToDemo();
  const first = page.getByTestId("measurement-row").first().getByTestId("row-label");
  await first.fill("kept across reloads");
  const before = await hook(() => window.stereodist.exportJSON());
  assert.ok(before.length > 0);
  await page.reload();
  await waitPair("0");
  await waitIdle();
  const after = await hook(() => window.stereodist.exportJSON());
  assert.equal(after.length, before.length, "the list is back");
  assert.equal(after[0].label, "kept across reloads");
  assert.deepEqual(after.map((o) => o.distance_m), before.map((o) => o.distance_m));
  // JSON export → clear → import gives the list back
  const [dj] = await Promise.all([page.waitForEvent("download"), page.getByTestId("export-json").click()]);
  const file = await dj.path();
  await page.getByTestId("clear-list").click();
  assert.equal(await entries(), 0);
  await page.getByTestId("import-json").setInputFiles(file);
  await page.waitForFunction((n) => window.stereodist.busy() === 0 && window.stereodist.entries().length > 0, null);
  await waitIdle();
  const imported = await hook(() => window.stereodist.exportJSON());
  assert.deepEqual(imported.map((o) => [o.x, o.y, o.label]), after.map((o) => [o.x, o.y, o.label]));
  // the annotated PNG: both pictures side by side and a legend
  const [dp] = await Promise.all([page.waitForEvent("download"), page.getByTestId("export-png").click()]);
  const png = readFileSync(await dp.path());
  assert.equal(png.subarray(1, 4).toString(), "PNG");
  const w = png.readUInt32BE(16), h = png.readUInt32BE(20);
  figures.push(`annotated PNG: ${w}×${h} px`);
  assert.ok(w >= 2 * pair0.width && h > pair0.height, `${w}×${h}`);
});

step("a known length sets the baseline", async () => {
  await backToDemo();
  await page.getByTestId("mode-ruler").click();
  const m = truth.markers[0];
  await resetView();
  await zoomAbout(m.x, m.y, 1.2);
  const n = await entries();
  await clickImage(m.x - 0.35 * m.width_px, m.y);
  await clickImage(m.x + 0.35 * m.width_px, m.y);
  await waitEntries(n + 1);
  await page.getByTestId("mode-point").click();
  await page.getByTestId("known-length").fill("1.05");
  await page.getByTestId("set-scale").click();
  await page.getByTestId("error-banner").waitFor({ state: "visible" });
  assert.match(await bannerText(), /a unit is required/);
  assert.ok(await isAttention("known-length"));
  const s0 = await hook(() => window.stereodist.entries().at(-1).between.between_m);
  const b0 = parseFloat(await page.getByTestId("cam-baseline").inputValue());
  await page.getByTestId("known-length").fill("105cm");
  await page.getByTestId("set-scale").click();
  await page.waitForFunction(() => window.stereodist.busy() === 0 && /changed here: baseline/.test(document.getElementById("camera-edited").textContent));
  await waitIdle();
  const b = parseFloat(await page.getByTestId("cam-baseline").inputValue());
  const size = await hook(() => window.stereodist.entries().at(-1).between.between_m);
  figures.push(`known length 105 cm on the 10 m board: baseline ${b.toFixed(4)} m (true 0.2 m), the ruler now ${size.toFixed(4)} m`);
  assert.ok(Math.abs(b - b0 * 1.05 / s0) < 1e-6 * b, `baseline ${b}, want ${b0} · 1.05 / ${s0}`);
  assert.ok(Math.abs(b - 0.2) / 0.2 < 0.03, `baseline ${b}`);
  assert.ok(Math.abs(size - 1.05) < 1e-3, `ruler ${size}`);
  await page.getByTestId("camera-reset").click();
  await waitIdle();
});

step("a pair with the baseline unknown shows no length until a known length sets it", async () => {
  const dir = mkdtempSync(join(tmpdir(), "stereodist-e2e-"));
  const files = [];
  for (const side of ["left", "right"]) {
    const f = join(dir, `unscaled_${side}.png`);
    writeFileSync(f, Buffer.from(await (await api(pair0[`${side}_url`])).arrayBuffer()));
    files.push(f);
  }
  await page.getByTestId("upload-hfov").fill("50deg");
  await page.getByTestId("file-input-2").setInputFiles(files);
  await page.getByTestId("error-banner").waitFor({ state: "visible", timeout: 60000 });
  assert.ok(await isAttention("upload-baseline"));
  await page.getByTestId("open-unscaled").click();
  await page.waitForFunction(() => /unscaled_left/.test(window.stereodist.pair().name) && window.stereodist.loaded() && window.stereodist.busy() === 0, null, { timeout: 60000 });
  assert.match(await page.getByTestId("notes").textContent(), /baseline unknown/);
  const m = truth.markers[0];
  await resetView();
  const e = await measureAt(m.x, m.y);
  assert.equal(e.m.status, "ok");
  assert.match(await page.getByTestId("result-distance").textContent(), /^scale not set/);
  assert.doesNotMatch(await page.getByTestId("measurement-row").last().textContent(), /\d m\b/);
  await page.getByTestId("export-csv").click();
  assert.match(await bannerText(), /baseline is unknown/);
  await page.getByTestId("mode-ruler").click();
  await zoomAbout(m.x, m.y, 1.2);
  await clickImage(m.x - 0.35 * m.width_px, m.y);
  await clickImage(m.x + 0.35 * m.width_px, m.y);
  await waitEntries(2);
  await page.getByTestId("mode-point").click();
  assert.match(await page.getByTestId("result-between").textContent(), /scale not set/);
  await page.getByTestId("known-length").fill("1.05m");
  await page.getByTestId("set-scale").click();
  await page.waitForFunction(() => window.stereodist.busy() === 0 && /^\d+\.\d+ m ± /.test(document.querySelector("[data-testid=row-distance]").textContent));
  const b = parseFloat(await page.getByTestId("cam-baseline").inputValue());
  const d = parseLength(await page.getByTestId("row-distance").first().textContent())[0];
  figures.push(`baseline unknown, then 1.05 m across the 10 m board: baseline ${b.toFixed(4)} m, the board at ${d} m`);
  assert.ok(Math.abs(b - 0.2) / 0.2 < 0.03, `baseline ${b}`);
  assert.ok(Math.abs(d - m.distance_m) / m.distance_m < 0.03, `distance ${d}`);
  assert.ok(await page.getByTestId("notes").isHidden() || !/baseline unknown/.test(await page.getByTestId("notes").textContent()));
});

step("a point of known distance sets the baseline; every shown distance follows", async () => {
  // on the pair of the step before: uploaded without a baseline, now scaled by a ruler
  assert.match(await hook(() => window.stereodist.pair().name), /unscaled_left/);
  const m1 = truth.markers[1];
  await resetView();
  await zoomAbout(m1.x, m1.y, 1.5);
  const e = await measureAt(m1.x, m1.y);
  assert.equal(e.m.status, "ok");
  assert.ok(await page.getByTestId("distance-form").isVisible(), "the known-distance form shows for a sure point");
  await page.getByTestId("known-distance").fill(String(m1.distance_m));
  await page.getByTestId("set-scale-distance").click();
  await page.getByTestId("error-banner").waitFor({ state: "visible" });
  assert.match(await bannerText(), /^known distance: .*a unit is required/);
  assert.ok(await isAttention("known-distance"));
  const b0 = parseFloat(await page.getByTestId("cam-baseline").inputValue());
  // a wrong distance first (twice the truth), so the baseline must move
  await page.getByTestId("known-distance").fill(`${(2 * m1.distance_m * 100).toFixed(1)}cm`);
  await page.getByTestId("set-scale-distance").click();
  await page.waitForFunction((b0) => window.stereodist.busy() === 0 && Math.abs(window.stereodist.camera().baseline_m - b0) > 0.5 * b0, b0, { timeout: 60000 });
  await waitIdle();
  await page.getByTestId("known-distance").fill(`${m1.distance_m}m`);
  await page.getByTestId("set-scale-distance").click();
  await page.waitForFunction((b0) => window.stereodist.busy() === 0 && Math.abs(window.stereodist.camera().baseline_m - b0) < 0.5 * b0, b0, { timeout: 60000 });
  await waitIdle();
  const cam = await hook(() => window.stereodist.camera());
  const list = await hook(() => window.stereodist.entries());
  const last = list.at(-1);
  // B = D·(d + doffs) / f on the point's own (re-measured) disparity
  const want = (m1.distance_m * (last.m.disparity_px + cam.cx_right_px - cam.cx_left_px)) / cam.focal_px;
  assert.ok(Math.abs(cam.baseline_m - want) < 1e-6 * want, `baseline ${cam.baseline_m}, want ${want}`);
  assert.ok(Math.abs(last.m.distance_m - m1.distance_m) < 1e-6 * m1.distance_m, `the point itself: ${last.m.distance_m}`);
  assert.ok(Math.abs(parseFloat(await page.getByTestId("cam-baseline").inputValue()) - cam.baseline_m) < 1e-6, "the panel shows the baseline in use");
  // every other shown distance is re-measured with it: the other board within 1 %, the
  // rows show the entries' values, the ruler's size follows
  const m0 = truth.markers[0];
  const other = list.find((x) => x.kind !== "ruler" && x.m.x === m0.x && x.m.y === m0.y);
  assert.ok(other, "the point of the step before is still listed");
  const err0 = (other.m.distance_m - m0.distance_m) / m0.distance_m;
  const ruler = list.find((x) => x.kind === "ruler");
  figures.push(`known distance ${m1.distance_m} m on marker ${m1.label}: baseline ${cam.baseline_m.toFixed(4)} m (true 0.2 m); marker ${m0.label} at ${other.m.distance_m.toFixed(3)} m (${(100 * err0).toFixed(2)} % off ${m0.distance_m} m); ruler ${ruler.between.between_m.toFixed(4)} m (true 1.05 m)`);
  assert.ok(Math.abs(err0) < 0.01, `marker ${m0.label} at ${other.m.distance_m}, truth ${m0.distance_m}`);
  assert.ok(Math.abs(ruler.between.between_m - 1.05) / 1.05 < 0.02, `ruler ${ruler.between.between_m}`);
  const rows = await page.getByTestId("row-distance").allTextContents();
  const shown = rows.map((t) => (/\d m\b/.test(t) ? parseLength(t)[0] : null)).filter((v) => v != null);
  const values = list.map((x) => (x.kind === "ruler" ? x.between.between_m : x.m.distance_m));
  for (const v of shown) assert.ok(values.some((w) => Math.abs(w - v) <= 0.0051 * Math.max(1, w)), `row ${v} m matches no entry's value ${values}`);
  assert.ok(shown.some((v) => Math.abs(v - other.m.distance_m) < 0.01), `the rows show the re-measured ${other.m.distance_m}: ${rows}`);
  // a ruler selected: the form is for points only
  await page.getByTestId("measurement-row").nth(list.indexOf(ruler)).getByTestId("row-distance").click();
  assert.ok(await page.getByTestId("distance-form").isHidden(), "no known-distance form on a ruler");
});

// every element's right edge and the document's width, CSS px
const widths = (p) => p.evaluate(() => {
  let right = 0, who = "";
  for (const el of document.querySelectorAll("body *")) {
    const r = el.getBoundingClientRect();
    if (r.width === 0 || r.height === 0) continue;
    if (getComputedStyle(el).position === "fixed" && el.hidden) continue;
    if (r.right > right) { right = r.right; who = el.id || el.className || el.tagName; }
  }
  return { doc: document.documentElement.scrollWidth, right, who, inner: window.innerWidth };
});

step("a phone (390 × 844): nothing wider than the screen before and after a tap and a ruler; no re-fit", async () => {
  const phone = await context.newPage();
  phone.on("pageerror", (e) => pageErrors.push(String(e)));
  await phone.setViewportSize({ width: 390, height: 844 });
  await phone.goto(base);
  await phone.waitForFunction(() => window.stereodist && window.stereodist.loaded() && window.stereodist.busy() === 0);
  const w0 = await widths(phone);
  assert.ok(await phone.evaluate(() => window.stereodist.narrow()), "the narrow layout is on");
  const m = truth.markers[0];
  // a pinch zooms about the fingers and measures nothing
  {
    const cdp = await context.newCDPSession(phone);
    await cdp.send("Emulation.setTouchEmulationEnabled", { enabled: true, maxTouchPoints: 5 });
    const box = await phone.getByTestId("canvas-left").boundingBox();
    const cx = box.x + box.width / 2, cy = box.y + box.height / 2;
    const s0 = (await phone.evaluate(() => window.stereodist.view())).s;
    const n = await phone.evaluate(() => window.stereodist.entries().length);
    const touch = (type, pts) => cdp.send("Input.dispatchTouchEvent", { type, touchPoints: pts.map(([x, y], i) => ({ x, y, id: i })) });
    await touch("touchStart", [[cx - 20, cy], [cx + 20, cy]]);
    for (let k = 1; k <= 8; k++) await touch("touchMove", [[cx - 20 - 5 * k, cy], [cx + 20 + 5 * k, cy]]);
    await touch("touchEnd", []);
    const s1 = (await phone.evaluate(() => window.stereodist.view())).s;
    figures.push(`pinch on the phone: fingers 40 → 120 px apart, scale ${s0.toFixed(3)} → ${s1.toFixed(3)}`);
    assert.ok(Math.abs(s1 / s0 - 3) < 0.1, `pinch: ${s0} → ${s1}`);
    assert.equal(await phone.evaluate(() => window.stereodist.entries().length), n, "a pinch measures nothing");
    await phone.getByTestId("reset-view").click();
    await cdp.send("Emulation.setTouchEmulationEnabled", { enabled: false });
  }
  await phone.getByTestId("zoom-in").click();
  const v0 = await phone.evaluate(() => window.stereodist.view());
  let p = await phone.evaluate(([x, y]) => window.stereodist.imageToClient(x, y), [m.x, m.y]);
  const n0 = await phone.evaluate(() => window.stereodist.entries().length);
  await phone.mouse.click(p.x, p.y);
  await phone.waitForFunction((n) => window.stereodist.busy() === 0 && window.stereodist.entries().length > n, n0);
  const v1 = await phone.evaluate(() => window.stereodist.view());
  assert.deepEqual(v1, v0, "the view stays as it was after a tap");
  const w1 = await widths(phone);
  // the answer directly under the picture
  const views = await phone.locator("#views").boundingBox(), res = await phone.getByTestId("result-panel").boundingBox();
  assert.ok(res.y - (views.y + views.height) < 120, `the answer is ${res.y - views.y - views.height} px under the picture`);
  await phone.getByTestId("mode-ruler").click();
  p = await phone.evaluate(([x, y]) => window.stereodist.imageToClient(x, y), [m.x - 30, m.y]);
  await phone.mouse.click(p.x, p.y);
  p = await phone.evaluate(([x, y]) => window.stereodist.imageToClient(x, y), [m.x + 30, m.y]);
  await phone.mouse.click(p.x, p.y);
  await phone.waitForFunction((n) => window.stereodist.busy() === 0 && window.stereodist.entries().length > n + 1, n0);
  const w2 = await widths(phone);
  await phone.getByTestId("show-right").click();
  assert.ok(await phone.getByTestId("canvas-right").isVisible() && !(await phone.getByTestId("canvas-left").isVisible()), "one picture at a time");
  const w3 = await widths(phone);
  figures.push(`390 px phone: document ${w0.doc}/${w1.doc}/${w2.doc}/${w3.doc} px wide (load/tap/ruler/right picture), widest element right edge ${[w0, w1, w2, w3].map((w) => w.right.toFixed(0)).join("/")} px`);
  for (const w of [w0, w1, w2, w3]) {
    assert.ok(w.doc <= 390, `document ${w.doc} px wide`);
    assert.ok(w.right <= 390.5, `${w.who} reaches ${w.right} px`);
  }
  const a = await axeSerious(phone);
  figures.push(`axe on the phone: ${a.all.length} violations (${a.all.map((v) => `${v.id}/${v.impact}`).join(", ") || "none"})`);
  assert.deepEqual(a.bad, [], JSON.stringify(a.bad));
  mkdirSync(ARTIFACTS, { recursive: true });
  await phone.getByTestId("show-left").click();
  await phone.screenshot({ path: join(ARTIFACTS, "phone-390.png"), fullPage: true });
  await phone.close();
});

step("keyboard only: open a pair, measure a typed point, export the CSV", async () => {
  const kb = await context.newPage();
  kb.on("pageerror", (e) => pageErrors.push(String(e)));
  await kb.setViewportSize({ width: 1400, height: 900 });
  await kb.goto(base);
  await kb.waitForFunction(() => window.stereodist && window.stereodist.loaded() && window.stereodist.busy() === 0);
  const dir = mkdtempSync(join(tmpdir(), "stereodist-e2e-"));
  const files = [];
  for (const side of ["left", "right"]) {
    const f = join(dir, `keys_${side}.png`);
    writeFileSync(f, Buffer.from(await (await api(pair0[`${side}_url`])).arrayBuffer()));
    files.push(f);
  }
  const tabTo = async (id) => {
    for (let i = 0; i < 300; i++) {
      await kb.keyboard.press("Tab");
      if (await kb.evaluate((id) => document.activeElement && document.activeElement.id === id, id)) return;
    }
    throw new Error(`Tab never reaches #${id}`);
  };
  await tabTo("up-baseline");
  await kb.keyboard.type("0.2m");
  await kb.keyboard.press("Tab");
  await kb.keyboard.type("50deg");
  await tabTo("file-input-2");
  // Space on the focused file input opens the chooser; a loaded headless browser now
  // and then drops that first key press, so it is pressed again (up to three times).
  let chooser = null;
  for (let attempt = 0; attempt < 3 && !chooser; attempt++) {
    [chooser] = await Promise.all([
      kb.waitForEvent("filechooser", { timeout: 10000 }).catch(() => null),
      kb.keyboard.press("Space"),
    ]);
  }
  assert.ok(chooser, "Space on the focused file input never opened the file chooser");
  await chooser.setFiles(files);
  await kb.waitForFunction(() => window.stereodist.pair().id !== "0" && window.stereodist.loaded() && window.stereodist.busy() === 0, null, { timeout: 60000 });
  const m = truth.markers[0];
  await tabTo("typed-xy");
  await kb.keyboard.type(`${m.x}, ${m.y}`);
  await kb.keyboard.press("Enter");
  await kb.waitForFunction(() => window.stereodist.busy() === 0 && window.stereodist.entries().length === 1);
  assert.match(await kb.getByTestId("announce").textContent(), new RegExp(`\\(${m.x}, ${m.y}\\) px: \\d+\\.\\d+ m ± `));
  // arrow keys move the cursor on the focused picture; Enter measures there
  await tabTo("canvas-left");
  await kb.keyboard.press("ArrowRight");
  await kb.keyboard.press("Enter");
  await kb.waitForFunction(() => window.stereodist.busy() === 0 && window.stereodist.entries().length === 2);
  assert.deepEqual(await kb.evaluate(() => [window.stereodist.entries()[1].m.x, window.stereodist.entries()[1].m.y]), [m.x + 1, m.y]);
  await tabTo("export-csv");
  const [dl] = await Promise.all([kb.waitForEvent("download"), kb.keyboard.press("Enter")]);
  const csv = readFileSync(await dl.path(), "utf8").split("\n");
  assert.equal(csv[0], CSV_COLUMNS);
  assert.ok(csv[1].startsWith(`${m.x},${m.y},`), csv[1]);
  figures.push(`keyboard only: pair opened, typed point '${csv[1].slice(0, 60)}…' exported`);
  await kb.close();
});

step("screenshots at 1400 × 900", async () => {
  mkdirSync(ARTIFACTS, { recursive: true });
  await backToDemo();
  await page.screenshot({ path: join(ARTIFACTS, "desktop-1400.png") });
});

step("no script errors on the page", async () => {
  // a narrower window re-lays the views out
  await page.setViewportSize({ width: 1000, height: 760 });
  await page.waitForTimeout(300);
  await page.setViewportSize({ width: 1400, height: 900 });
  await page.waitForTimeout(300);
  assert.deepEqual(pageErrors, []);
});
