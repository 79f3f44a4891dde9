// Opens a recon report page in headless Chromium (Debian's, through puppeteer-core: nothing is
// downloaded), waits for the 3D view to settle, takes screenshots and prints what happened as JSON:
//   {"console_errors": [...], "page_errors": [...], "external_requests": [...], "viewer_status": "ready"|...|null,
//    "shots": {"PATH": {"width": W, "height": H}}}
// Used by tests/report (headless browser test) and to make the screenshots in docs/.
//
//   node screenshot.mjs PAGE.html [--out PNG] [--full-page] [--width 1280] [--height 2000]
//                      [--element SELECTOR PNG]... [--timeout MS]
// Chromium: $CHROMIUM, else chromium or chromium-browser on the PATH.
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { pathToFileURL } from 'node:url';
import puppeteer from 'puppeteer-core';

function parseArgs(argv) {
  const args = { page: null, out: null, fullPage: false, width: 1280, height: 2000, elements: [], timeout: 30000 };
  for (let i = 0; i < argv.length; ++i) {
    const a = argv[i];
    if (a === '--out') args.out = argv[++i];
    else if (a === '--full-page') args.fullPage = true;
    else if (a === '--width') args.width = Number(argv[++i]);
    else if (a === '--height') args.height = Number(argv[++i]);
    else if (a === '--timeout') args.timeout = Number(argv[++i]);
    else if (a === '--element') args.elements.push({ selector: argv[++i], file: argv[++i] });
    else if (!a.startsWith('--') && args.page === null) args.page = a;
    else throw new Error(`unknown argument ${a}`);
  }
  if (!args.page) throw new Error('usage: node screenshot.mjs PAGE.html [--out PNG] [--element SELECTOR PNG]...');
  return args;
}

function findChromium() {
  if (process.env.CHROMIUM) return process.env.CHROMIUM;
  for (const dir of (process.env.PATH || '').split(path.delimiter)) {
    for (const name of ['chromium', 'chromium-browser']) {
      const candidate = path.join(dir, name);
      if (fs.existsSync(candidate)) return candidate;
    }
  }
  throw new Error('chromium not found (install the Debian package chromium: scripts/install-node-tools, or set CHROMIUM)');
}

async function main() {
  const args = parseArgs(process.argv.slice(2));
  const profile = fs.mkdtempSync(path.join(os.tmpdir(), 'recon-chromium-'));
  const browser = await puppeteer.launch({
    executablePath: findChromium(),
    headless: true,
    userDataDir: profile,
    defaultViewport: { width: args.width, height: args.height },
    // Software WebGL (SwiftShader) so that the 3D view renders without a GPU.
    args: ['--no-sandbox', '--disable-gpu', '--use-angle=swiftshader', '--enable-unsafe-swiftshader', '--disable-quic',
      '--no-first-run', '--disable-background-networking', '--disable-component-update', '--disable-sync',
      `--window-size=${args.width},${args.height}`],
  });
  const result = { console_errors: [], page_errors: [], external_requests: [], viewer_status: null, shots: {} };
  try {
    const page = await browser.newPage();
    page.on('console', (m) => { if (m.type() === 'error') result.console_errors.push(m.text()); });
    page.on('pageerror', (e) => result.page_errors.push(String(e.message || e)));
    page.on('request', (r) => {
      const url = r.url();
      if (!url.startsWith('file:') && !url.startsWith('data:') && !url.startsWith('blob:')) {
        result.external_requests.push(url);
      }
    });
    await page.goto(pathToFileURL(path.resolve(args.page)).href, { waitUntil: 'load', timeout: args.timeout });
    result.viewer_status = await page.evaluate(async (timeout) => {
      const viewer = document.getElementById('viewer');
      if (!viewer) return null;
      const start = performance.now();
      while (viewer.dataset.status === 'loading' && performance.now() - start < timeout) {
        await new Promise((resolve) => setTimeout(resolve, 50));
      }
      await new Promise((resolve) => requestAnimationFrame(() => requestAnimationFrame(resolve)));
      return viewer.dataset.status;
    }, args.timeout);
    for (const { selector, file } of args.elements) {
      const element = await page.$(selector);
      if (!element) throw new Error(`no element matches ${selector}`);
      await element.scrollIntoView();
      await element.screenshot({ path: file });
      const box = await element.boundingBox();
      result.shots[file] = { width: Math.round(box.width), height: Math.round(box.height) };
    }
    if (args.out) {
      await page.evaluate(() => window.scrollTo(0, 0));
      await page.screenshot({ path: args.out, fullPage: args.fullPage });
      result.shots[args.out] = { width: args.width, height: args.height };
    }
  } finally {
    await browser.close();
    fs.rmSync(profile, { recursive: true, force: true });
  }
  process.stdout.write(`${JSON.stringify(result)}\n`);
}

main().catch((error) => {
  process.stderr.write(`screenshot.mjs: ${error.stack || error}\n`);
  process.exit(1);
});
