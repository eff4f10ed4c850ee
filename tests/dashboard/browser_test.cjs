// The dashboard in a real browser: starts wentwrongd on free ports (its
// default --dashboard-dir, <bin>/../dashboard), opens the page in Debian's
// chromium (headless, driven by playwright-core), streams one recorded
// episode with `wentwrong replay --realtime`, picks it in the list of
// running episodes and checks that every chart fills and the verdict
// appears. The page reaches wentwrongd through a proxy of the test's that
// cuts the first event stream after a few steps: the page reconnects, and
// every step of the episode is then either before the page watched, drawn,
// or reported as missed, exactly once. Saves a screenshot (its path is
// printed) into --out.
//
// With --tokens on, wentwrongd checks bearer tokens (--tokens-file, made
// here): the page loads without one, asks for one, shows the server's
// message for a missing, an unknown and a token without the read scope,
// takes one from the #token= fragment (and takes it out of the URL),
// keeps it across a reload, and then does all of the above with it. A
// wentwrongd without --tokens-file makes it exit 77 (ctest: skipped).
//
// node browser_test.cjs --bin B --modules M --models D --episode E --out O
//                       [--tokens on|off]
'use strict';

const { spawnSync } = require('child_process');
const crypto = require('crypto');
const fs = require('fs');
const http = require('http');
const os = require('os');
const path = require('path');
const {
  parseArgs, note, sleep, run, serverRefusal, newPage, checkPageLoaded, waitForPrompt, startDaemon,
  stopDaemon, launchChromium,
} = require('./browser_util.cjs');

function testArgs(argv) {
  const args = parseArgs(argv, ['bin', 'modules', 'models', 'episode', 'out'],
    '--bin B --modules M --models D --episode E --out O [--tokens on|off]');
  args.tokens = args.tokens || 'off';
  if (!['on', 'off'].includes(args.tokens)) throw new Error('--tokens: want on or off');
  return args;
}

// The first event stream the proxy passes is cut after this many steps.
const CUT_AFTER_STEPS = 10;

// A proxy on a free loopback port to wentwrongd's HTTP port that passes
// everything as it is, but cuts the first event stream (both connections)
// after CUT_AFTER_STEPS step events: a network drop as the page sees it.
async function startProxy(targetPort) {
  const proxy = { streams: 0, cuts: 0 };
  proxy.server = http.createServer((req, res) => {
    // A connection of its own for every request, as nginx's proxy_pass
    // does by default: Node's keep-alive agent would send a request into a
    // connection the server is closing and fail it, where a browser retries.
    const up = http.request({
      host: '127.0.0.1', port: targetPort, path: req.url, method: req.method,
      headers: req.headers, agent: false,
    }, (answer) => {
      res.writeHead(answer.statusCode, answer.headers);
      const stream = answer.statusCode === 200 && /\/events$/.test(req.url.split('?')[0]);
      if (!stream || proxy.streams++ > 0) {
        answer.pipe(res);
        return;
      }
      let steps = 0;
      answer.on('data', (chunk) => {
        if (res.destroyed) return;
        res.write(chunk);
        steps += (chunk.toString().match(/^event: step$/gm) || []).length;
        if (steps >= CUT_AFTER_STEPS) {
          proxy.cuts++;
          res.destroy();
          up.destroy();
        }
      });
    });
    up.on('error', () => res.destroy());
    res.on('close', () => up.destroy());
    req.pipe(up);
  });
  await new Promise((resolve) => proxy.server.listen(0, '127.0.0.1', resolve));
  proxy.port = proxy.server.address().port;
  return proxy;
}

// The lists answered: the prompt gone and the status line updated.
async function waitForLists(page) {
  await page.waitForFunction(() => document.getElementById('auth').hidden &&
    /running · updated/.test(document.getElementById('status').textContent),
  null, { timeout: 10000 });
}

// Throws `error` with what the page shows: its status line, the episode's
// line and the token prompt's message.
async function pageState(page, error) {
  const state = await page.evaluate(() => {
    const text = (id) => document.getElementById(id).textContent;
    return 'status "' + text('status') + '", episode "' + text('episode-meta') + '"' +
      (document.getElementById('auth').hidden ? '' : ', prompt "' + text('auth-message') + '"');
  });
  throw new Error(error.message + '\npage: ' + state);
}

// The tokens part before streaming: returns the page, holding the viewer
// token, to stream with.
async function checkTokens(browser, base, pageBase, tokens) {
  // The server checks: no data without a token, static files served.
  const missing = await serverRefusal(base + '/v1/episodes', '', 401);
  const unknown = await serverRefusal(base + '/v1/episodes', 'not-a-token', 401);
  const noScope = await serverRefusal(base + '/v1/identifications', tokens.scraper, 403);
  await serverRefusal(base + '/v1/episodes/some-episode/events', '', 401);
  for (const file of ['/', '/app.js', '/common.js', '/record.js', '/sse.js', '/style.css',
    '/fleet.html', '/fleet.js', '/vendor/uPlot.iife.min.js']) {
    const response = await fetch(base + file);
    if (response.status !== 200) {
      throw new Error(file + ' without a token: HTTP ' + response.status + ', want 200');
    }
  }

  // No token: the page asks; one no header can hold is not sent; an
  // unknown one and one without the read scope are refused with the
  // server's words; the prompt's good token works.
  const first = await newPage(browser);
  first.refusalsExpected = true;
  await first.goto(pageBase + '/', { waitUntil: 'load' });
  await checkPageLoaded(first);
  await waitForPrompt(first, missing, 401);
  await first.fill('#auth-token', 'two words \u2713');  // no header holds it
  await first.press('#auth-token', 'Enter');
  await waitForPrompt(first, 'printable ASCII', 'invalid');
  await first.fill('#auth-token', 'not-a-token');
  await first.press('#auth-token', 'Enter');
  await waitForPrompt(first, unknown, 401);
  await first.fill('#auth-token', tokens.scraper);
  await first.click('#auth button[type=submit]');
  await waitForPrompt(first, noScope, 403);
  await first.fill('#auth-token', tokens.viewer);
  await first.click('#auth button[type=submit]');
  await waitForLists(first);
  first.refusalsExpected = false;
  await sleep(1500);  // a poll or two with the token: no refusal
  if (!(await first.locator('#auth').isHidden())) throw new Error('the prompt came back');
  if (first.problems.length) throw new Error(first.problems.join('\n'));
  await first.close();
  note('prompt: unknown and scope-less tokens refused, the read token taken');

  // A fragment without the read scope: the server's message.
  const scoped = await newPage(browser);
  scoped.refusalsExpected = true;
  await scoped.goto(pageBase + '/#token=' + encodeURIComponent(tokens.scraper), { waitUntil: 'load' });
  await waitForPrompt(scoped, noScope, 403);
  // Another token in the fragment of the open page: taken at once.
  await scoped.evaluate((token) => { location.hash = 'token=' + encodeURIComponent(token); },
    tokens.viewer);
  await waitForLists(scoped);
  if (scoped.url() !== pageBase + '/') throw new Error('the token stayed in the URL: ' + scoped.url());
  await scoped.close();
  note('fragment: a token without read refused, another one in the fragment taken');

  // The token in the fragment: taken out of the URL, kept in the tab's
  // sessionStorage, still there after a reload; no refusal at all.
  const page = await newPage(browser);
  await page.goto(pageBase + '/?x=1#token=' + encodeURIComponent(tokens.viewer) + '&keep=2',
    { waitUntil: 'load' });
  await checkPageLoaded(page);
  await waitForLists(page);
  const url = page.url();
  if (url.includes('token') || url.includes(tokens.viewer)) {
    throw new Error('the token stayed in the URL: ' + url);
  }
  if (url !== pageBase + '/?x=1#keep=2') throw new Error('the URL lost more than the token: ' + url);
  const stored = await page.evaluate(() => sessionStorage.getItem('wentwrong.token'));
  if (stored !== tokens.viewer) throw new Error('sessionStorage holds ' + stored);
  await page.reload({ waitUntil: 'load' });
  await waitForLists(page);
  note('fragment: token taken out of the URL (' + url + '), kept across a reload');
  return page;
}

async function main() {
  const args = testArgs(process.argv.slice(2));
  const daemonPath = path.join(args.bin, 'wentwrongd');
  const tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'dashboard-test-'));
  // The store in the test's folder, not under the working directory.
  const daemonArgs = ['--models=' + args.models, '--store=sqlite:' + path.join(tmp, 'episodes.db')];
  const replayArgs = [];
  let tokens = null;
  if (args.tokens === 'on') {
    const help = spawnSync(daemonPath, ['--help'], { encoding: 'utf8' });
    if (help.status !== 0) throw new Error('wentwrongd --help exited ' + help.status);
    if (!help.stdout.includes('--tokens-file')) {
      console.log('dashboard: skipped: this wentwrongd has no --tokens-file');
      fs.rmSync(tmp, { recursive: true, force: true });
      process.exit(77);
    }
    const secret = () => crypto.randomBytes(18).toString('base64url');
    tokens = { viewer: secret(), robot: secret(), scraper: secret() };
    const tokensFile = path.join(tmp, 'tokens');
    fs.writeFileSync(tokensFile, '# made by browser_test.cjs\n' +
      'viewer ' + tokens.viewer + ' read\n' +
      'robot ' + tokens.robot + ' stream\n' +
      'scraper ' + tokens.scraper + ' metrics\n', { mode: 0o600 });
    const robotFile = path.join(tmp, 'robot-token');
    fs.writeFileSync(robotFile, tokens.robot + '\n', { mode: 0o600 });
    daemonArgs.push('--tokens-file=' + tokensFile);
    replayArgs.push('--token-file=' + robotFile);
  }
  fs.mkdirSync(args.out, { recursive: true });
  const episodeId = path.basename(args.episode, '.jsonl');

  let daemon = null;
  let browser = null;
  let replay = null;
  let proxy = null;
  try {
    let ports;
    ({ daemon, ports } = await startDaemon(args.bin, daemonArgs, tmp));
    note('wentwrongd ready' + (tokens ? ', checking tokens' : ''));
    const base = 'http://127.0.0.1:' + ports.http_port;
    proxy = await startProxy(ports.http_port);
    const pageBase = 'http://127.0.0.1:' + proxy.port;

    browser = await launchChromium(args.modules);
    let page;
    if (tokens) {
      page = await checkTokens(browser, base, pageBase, tokens);
    } else {
      page = await newPage(browser);
      await page.goto(pageBase + '/', { waitUntil: 'load' });
      await checkPageLoaded(page);
      await waitForLists(page);
    }

    // About 6 s of stream: 124 steps at 10 Hz, twice as fast (time for a
    // loaded machine to list the episode and for the click).
    replay = run(path.join(args.bin, 'wentwrong'), [
      'replay', '--server=127.0.0.1:' + ports.grpc_port, '--realtime', '--speed=2',
    ].concat(replayArgs, [args.episode]));
    const row = page.locator('#episodes tbody tr[data-episode="' + episodeId + '"]');
    await row.waitFor({ timeout: 15000 }).catch((error) => {
      throw new Error(error.message + '\nreplay: ' + replay.output);
    });
    await row.click();
    note('episode chosen');

    // Every chart gets points, the engines' charts one per engine.
    await page.waitForFunction(() => {
      const charts = [...document.querySelectorAll('.chart')];
      return charts.length >= 4 && charts.every((c) => Number(c.dataset.points) > 5);
    }, null, { timeout: 20000 }).catch((error) => pageState(page, error));
    // The verdict at the end of the episode.
    await page.waitForFunction(
      () => document.getElementById('verdict').dataset.trigger === 'TRIGGER_END',
      null, { timeout: 20000 }).catch((error) => pageState(page, error));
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
    // The stream broke once, where the proxy cut it, and the page went on
    // (with the token again); each step counted once. No token was asked
    // for.
    await page.waitForFunction(() => document.getElementById('episode').dataset.endSteps !== '',
      null, { timeout: 10000 }).catch((error) => pageState(page, error));
    const steps = await page.$eval('#episode', (e) => ({
      reconnects: Number(e.dataset.reconnects), before: Number(e.dataset.stepsBefore),
      missed: Number(e.dataset.missed), end: Number(e.dataset.endSteps),
      shown: Number(document.getElementById('chart-gripper').dataset.points),
    }));
    if (proxy.cuts !== 1 || steps.reconnects !== 1 || page.cutStreams > 1) {
      throw new Error('the proxy cut ' + proxy.cuts + ' streams, the page reconnected ' +
        steps.reconnects + ' times; want 1 and 1');
    }
    if (steps.before + steps.shown + steps.missed !== steps.end) {
      throw new Error('steps do not add up: ' + JSON.stringify(steps));
    }
    if (!(await page.locator('#auth').isHidden())) throw new Error('the page asked for a token');
    if (page.problems.length) throw new Error(page.problems.join('\n'));

    const screenshot = path.join(args.out, tokens ? 'dashboard-tokens.png' : 'dashboard.png');
    await page.screenshot({ path: screenshot, fullPage: true });
    console.log('dashboard: ' + charts.map((c) => c.engine + ' ' + c.points).join(', '));
    console.log('dashboard: ' + steps.before + ' steps before watching + ' + steps.shown +
      ' shown + ' + steps.missed + ' missed at the reconnection = ' + steps.end);
    console.log('dashboard: verdict ' + verdict + ' for ' + episodeId +
      (tokens ? ' (with tokens)' : ''));
    console.log('dashboard: screenshot ' + screenshot);
    console.log('1 passed, 0 failed');
  } finally {
    if (browser) await browser.close();
    note('chromium closed');
    if (replay && replay.exitCode === null) replay.kill('SIGKILL');
    if (proxy) {
      proxy.server.closeAllConnections();
      proxy.server.close();
    }
    if (daemon) await stopDaemon(daemon);
    fs.rmSync(tmp, { recursive: true, force: true });
  }
}

main().catch((error) => {
  console.error('dashboard browser test failed: ' + (error.stack || error));
  process.exit(1);
});
