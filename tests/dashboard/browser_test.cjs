// The dashboard in a real browser: starts wentwrongd on free ports (its
// default --dashboard-dir, <bin>/../dashboard), opens the page in Debian's
// chromium (headless, driven by playwright-core), streams one recorded
// episode with `wentwrong replay --realtime`, picks it in the list of
// running episodes and checks that every chart fills and the verdict
// appears. Saves a screenshot (its path is printed) into --out.
//
// node browser_test.cjs --bin B --modules M --models D --episode E --out O
'use strict';

const { spawn } = require('child_process');
const fs = require('fs');
const os = require('os');
const path = require('path');

function parseArgs(argv) {
  const args = {};
  for (let i = 0; i < argv.length; i += 2) {
    if (!argv[i].startsWith('--') || i + 1 >= argv.length) {
      throw new Error('usage: --bin B --modules M --models D --episode E --out O');
    }
    args[argv[i].slice(2)] = argv[i + 1];
  }
  for (const name of ['bin', 'modules', 'models', 'episode', 'out']) {
    if (!args[name]) throw new Error('--' + name + ' is required');
  }
  return args;
}

const started = Date.now();
const note = (what) => console.log('dashboard: ' + ((Date.now() - started) / 1000).toFixed(1) + ' s: ' + what);
const sleep = (ms) => new Promise((resolve) => setTimeout(resolve, ms));

async function waitFor(what, test, timeoutMs) {
  const deadline = Date.now() + timeoutMs;
  for (;;) {
    const value = await test();
    if (value) return value;
    if (Date.now() > deadline) throw new Error('timed out waiting for ' + what);
    await sleep(50);
  }
}

function run(program, args, log) {
  const child = spawn(program, args, { stdio: ['ignore', 'pipe', 'pipe'] });
  child.output = '';
  const keep = (chunk) => {
    child.output += chunk;
    if (log) process.stdout.write(chunk);
  };
  child.stdout.on('data', keep);
  child.stderr.on('data', keep);
  child.exited = new Promise((resolve) => child.on('exit', (code) => resolve(code)));
  return child;
}

async function main() {
  const args = parseArgs(process.argv.slice(2));
  const chromium = process.env.CHROMIUM || '/usr/bin/chromium';
  if (!fs.existsSync(chromium)) {
    throw new Error(chromium + ' is missing: scripts/install-deps.sh installs chromium');
  }
  const { chromium: launcher } = require(path.join(args.modules, 'playwright-core'));
  fs.mkdirSync(args.out, { recursive: true });
  const tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'dashboard-test-'));
  const readyFile = path.join(tmp, 'ready.json');
  const episodeId = path.basename(args.episode, '.jsonl');

  const daemon = run(path.join(args.bin, 'wentwrongd'), [
    '--models=' + args.models, '--grpc-address=127.0.0.1:0',
    '--http-address=127.0.0.1:0', '--ready-file=' + readyFile, '--threads=2',
  ]);
  let browser = null;
  let replay = null;
  try {
    await waitFor('wentwrongd to get ready', () => fs.existsSync(readyFile), 30000);
    const ports = JSON.parse(fs.readFileSync(readyFile, 'utf8'));
    note('wentwrongd ready');
    const base = 'http://127.0.0.1:' + ports.http_port;

    browser = await launcher.launch({
      executablePath: chromium,
      headless: true,
      args: ['--no-sandbox', '--disable-gpu', '--disable-dev-shm-usage'],
    });
    const page = await browser.newPage({ viewport: { width: 1400, height: 1500 } });
    const problems = [];
    page.on('pageerror', (error) => problems.push('page error: ' + error.message));
    page.on('console', (message) => {
      if (message.type() === 'error') {
        problems.push('console: ' + message.text() + ' (' + message.location().url + ')');
      }
    });
    note('chromium started');
    await page.goto(base + '/', { waitUntil: 'load' });
    const title = await page.title();
    if (!title.includes('wentwrong')) throw new Error('unexpected page title ' + title);

    // About 6 s of stream: 124 steps at 10 Hz, twice as fast (time for a
    // loaded machine to list the episode and for the click).
    replay = run(path.join(args.bin, 'wentwrong'), [
      'replay', '--server=127.0.0.1:' + ports.grpc_port, '--realtime', '--speed=2',
      args.episode,
    ]);
    const row = page.locator('#episodes tbody tr[data-episode="' + episodeId + '"]');
    await row.waitFor({ timeout: 15000 });
    await row.click();
    note('episode chosen');

    // Every chart gets points, the engines' charts one per engine.
    await page.waitForFunction(() => {
      const charts = [...document.querySelectorAll('.chart')];
      return charts.length >= 4 && charts.every((c) => Number(c.dataset.points) > 5);
    }, null, { timeout: 20000 });
    // The verdict at the end of the episode.
    await page.waitForFunction(
      () => document.getElementById('verdict').dataset.trigger === 'TRIGGER_END',
      null, { timeout: 20000 });
    note('charts filled, verdict shown');
    const code = await replay.exited;
    if (code !== 0) throw new Error('wentwrong replay exited ' + code + ':\n' + replay.output);

    const verdict = await page.locator('#verdict').getAttribute('data-cause');
    const charts = await page.$$eval('.chart', (cs) => cs.map((c) => ({
      engine: c.dataset.engine || c.id, points: Number(c.dataset.points),
      canvas: !!c.querySelector('canvas'),
    })));
    const engines = charts.filter((c) => !c.engine.startsWith('chart-'));
    if (engines.length < 1) throw new Error('no engine chart: ' + JSON.stringify(charts));
    for (const c of charts) {
      if (!c.canvas) throw new Error('chart without a canvas: ' + c.engine);
    }
    if (!verdict) throw new Error('no cause in the verdict');
    // The fleet list gets the final identification too.
    await page.locator('#recent tbody tr[data-episode="' + episodeId + '"][data-trigger="END"]')
      .first().waitFor({ timeout: 10000 });
    if (problems.length) throw new Error(problems.join('\n'));

    const screenshot = path.join(args.out, 'dashboard.png');
    await page.screenshot({ path: screenshot, fullPage: true });
    console.log('dashboard: ' + charts.map((c) => c.engine + ' ' + c.points).join(', '));
    console.log('dashboard: verdict ' + verdict + ' for ' + episodeId);
    console.log('dashboard: screenshot ' + screenshot);
    console.log('1 passed, 0 failed');
  } finally {
    if (browser) await browser.close();
    note('chromium closed');
    if (replay && replay.exitCode === null) replay.kill('SIGKILL');
    daemon.kill('SIGTERM');
    let timer = null;
    const timeout = new Promise((resolve) => { timer = setTimeout(() => resolve('timeout'), 10000); });
    const code = await Promise.race([daemon.exited, timeout]);
    clearTimeout(timer);
    if (code === 'timeout') daemon.kill('SIGKILL');
    else if (code !== 0) {
      console.error('wentwrongd exited ' + code + ' on SIGTERM:\n' + daemon.output);
      process.exitCode = 1;
    }
    note('wentwrongd stopped');
    fs.rmSync(tmp, { recursive: true, force: true });
  }
}

main().catch((error) => {
  console.error('dashboard browser test failed: ' + (error.stack || error));
  process.exit(1);
});
