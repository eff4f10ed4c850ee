// The fleet view and the episode page in a real browser, over a real
// episode store: wentwrongd with an SQLite store in a temporary folder and
// a tokens file (viewer: read; operator: read and label; robot: stream);
// `wentwrong replay` streams the sample episodes as robot arm-1 at lab-a
// and one more as arm-2 at lab-b. Then, in Debian's chromium (headless,
// playwright-core):
//   - the fleet view without a token asks for one with the server's 401;
//     with the viewer's it counts every recorded episode (totals, chart,
//     worst robots) and lists them as waiting for a label;
//   - arm-2's episode page (a click in the waiting list) replays the
//     recorded charts and the verdict; a correction sent with the viewer's
//     token shows the server's 403 (the label scope is needed) and stores
//     nothing; with the operator's token an onset outside the episode
//     shows the server's 400, and then the correction is saved;
//   - another episode's verdict is confirmed with the Confirm button;
//   - the listing (GET /v1/history) has both labels, and the fleet view
//     shows two fewer waiting, one corrected, the new cause in the chart
//     and both episodes among the labelled.
// Screenshots go to --out.
//
// node fleet_test.cjs --bin B --modules M --models D --data S --out O
'use strict';

const crypto = require('crypto');
const fs = require('fs');
const os = require('os');
const path = require('path');
const {
  parseArgs, note, waitFor, run, serverRefusal, newPage, checkPageLoaded, waitForPrompt, startDaemon,
  stopDaemon, launchChromium,
} = require('./browser_util.cjs');

// The second robot's episode: its recording is the one corrected.
const CORRECTED_EPISODE = 'ep004-dis-pick';
const NEW_CAUSE = 'SLIP';

async function api(base, token, url, options = {}) {
  const response = await fetch(base + url, Object.assign({}, options, {
    headers: Object.assign({ Authorization: 'Bearer ' + token }, options.headers || {}),
  }));
  const body = await response.text();
  if (!response.ok && !options.refusal) {
    throw new Error(url + ': HTTP ' + response.status + ' ' + body);
  }
  return options.refusal ? { status: response.status, body } : JSON.parse(body);
}

async function replay(bin, ports, tokenFile, what, robot, site) {
  const child = run(path.join(bin, 'wentwrong'), [
    'replay', '--server=127.0.0.1:' + ports.grpc_port, '--token-file=' + tokenFile,
    '--robot-id=' + robot, '--site=' + site, what,
  ]);
  const code = await child.exited;
  if (code !== 0) throw new Error('wentwrong replay ' + what + ' exited ' + code + ':\n' + child.output);
}

// The fleet view's totals once they show `episodes` episodes.
async function fleetTotals(page, episodes) {
  await page.waitForFunction((n) => document.getElementById('totals').dataset.episodes === String(n),
    episodes, { timeout: 15000 }).catch(async (error) => {
    const shown = await page.locator('#status').textContent();
    throw new Error(error.message + '\nstatus: ' + shown + '\n' + page.problems.join('\n'));
  });
  return page.$eval('#totals', (t) => Object.fromEntries(Object.entries(t.dataset)
    .map(([k, v]) => [k, Number(v)])));
}

// The episode page's feedback line once it shows the answer's `status`.
async function feedbackResult(page, status) {
  await page.waitForFunction((want) => {
    const line = document.getElementById('feedback-result');
    return !line.hidden && line.dataset.status === String(want);
  }, status, { timeout: 10000 }).catch(async (error) => {
    const line = page.locator('#feedback-result');
    throw new Error(error.message + '\nthe form says (' + await line.getAttribute('data-status') +
      '): ' + await line.textContent());
  });
  return page.locator('#feedback-result').textContent();
}

// Fills the correction: a new cause name, an onset, a note; sends it.
async function sendCorrection(page, onset) {
  await page.selectOption('#feedback-cause', '');
  await page.fill('#feedback-new', NEW_CAUSE);
  await page.fill('#feedback-onset', String(onset));
  await page.fill('#feedback-note', 'it slid out of the gripper');
  await page.click('#feedback-send');
}

// The episode page of `record`, loaded and drawn.
async function waitForEpisodePage(page, record) {
  await page.waitForFunction((id) => {
    const episode = document.getElementById('episode');
    const charts = [...document.querySelectorAll('#episode .chart')];
    return episode.dataset.record === String(id) && !document.getElementById('feedback').hidden &&
      charts.length >= 4 && charts.every((c) => Number(c.dataset.points) > 5) &&
      document.getElementById('verdict').dataset.trigger === 'TRIGGER_END';
  }, record, { timeout: 15000 }).catch(async (error) => {
    const meta = await page.locator('#episode-meta').textContent();
    throw new Error(error.message + '\nepisode: ' + meta + '\n' + page.problems.join('\n'));
  });
}

async function main() {
  const args = parseArgs(process.argv.slice(2), ['bin', 'modules', 'models', 'data', 'out'],
    '--bin B --modules M --models D --data S --out O');
  const tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'fleet-test-'));
  const secret = () => crypto.randomBytes(18).toString('base64url');
  const tokens = { viewer: secret(), operator: secret(), robot: secret() };
  fs.writeFileSync(path.join(tmp, 'tokens'), '# made by fleet_test.cjs\n' +
    'viewer ' + tokens.viewer + ' read\n' +
    'operator ' + tokens.operator + ' read,label\n' +
    'robot ' + tokens.robot + ' stream\n', { mode: 0o600 });
  const robotFile = path.join(tmp, 'robot-token');
  fs.writeFileSync(robotFile, tokens.robot + '\n', { mode: 0o600 });
  fs.mkdirSync(args.out, { recursive: true });

  let daemon = null;
  let browser = null;
  try {
    let ports;
    ({ daemon, ports } = await startDaemon(args.bin, [
      '--models=' + args.models, '--store=sqlite:' + path.join(tmp, 'episodes.db'),
      '--tokens-file=' + path.join(tmp, 'tokens'),
    ], tmp));
    const base = 'http://127.0.0.1:' + ports.http_port;
    await replay(args.bin, ports, robotFile, args.data, 'arm-1', 'lab-a');
    await replay(args.bin, ports, robotFile,
      path.join(args.data, 'episodes', CORRECTED_EPISODE + '.jsonl'), 'arm-2', 'lab-b');
    const recorded = fs.readdirSync(path.join(args.data, 'episodes')).length + 1;
    // The recorder writes each episode after its stream ends.
    await waitFor(recorded + ' episodes recorded', async () =>
      (await api(base, tokens.viewer, '/v1/history/summary')).episodes === recorded, 20000);
    const arm2 = (await api(base, tokens.viewer, '/v1/history?robot=arm-2')).episodes[0];
    // An episode served with a cause (not UNKNOWN) to confirm.
    const confirmed = (await api(base, tokens.viewer, '/v1/history?robot=arm-1')).episodes
      .find((e) => !e.unknown && e.cause);
    if (!confirmed) throw new Error('every arm-1 episode was served UNKNOWN');
    note(recorded + ' episodes recorded; arm-2\'s is #' + arm2.recordId + ', served ' +
      (arm2.unknown ? 'UNKNOWN' : arm2.cause));
    browser = await launchChromium(args.modules);

    // The fleet view: no token, the server's 401; then the viewer's.
    const missing = await serverRefusal(base + '/v1/history/summary', '', 401);
    const page = await newPage(browser);
    page.refusalsExpected = true;
    page.refusalPattern = /status of 40[013]/;
    await page.goto(base + '/fleet.html', { waitUntil: 'load' });
    await checkPageLoaded(page, ['Wentwrong']);
    await waitForPrompt(page, missing, 401);
    await page.evaluate((token) => { location.hash = 'token=' + encodeURIComponent(token); },
      tokens.viewer);
    const before = await fleetTotals(page, recorded);
    if (before.waiting !== recorded || before.labelled !== 0) {
      throw new Error('before any feedback: ' + JSON.stringify(before));
    }
    const chart = await page.$eval('#fleet-chart', (c) => ({
      total: Number(c.dataset.total), keys: c.dataset.keys, canvas: !!c.querySelector('canvas'),
    }));
    if (chart.total !== recorded || !chart.canvas) throw new Error('the chart: ' + JSON.stringify(chart));
    const robots = await page.$$eval('#fleet-robots tbody tr', (rows) => rows.map((r) => r.dataset.robot));
    if (robots.sort().join() !== 'arm-1,arm-2') throw new Error('worst robots: ' + robots);
    await page.locator('#fleet-waiting tbody tr[data-record="' + arm2.recordId + '"]').waitFor();
    await page.screenshot({ path: path.join(args.out, 'fleet.png'), fullPage: true });
    note('fleet view: ' + JSON.stringify(before) + ', chart keys ' + chart.keys);

    // arm-2's episode page, from the waiting list.
    await page.click('#fleet-waiting tbody tr[data-record="' + arm2.recordId + '"] a');
    await waitForEpisodePage(page, arm2.recordId);
    const steps = await page.$eval('#chart-gripper', (c) => Number(c.dataset.points));
    if (steps !== arm2.steps) throw new Error('replayed ' + steps + ' steps of ' + arm2.steps);
    note('episode page: ' + steps + ' steps replayed, verdict ' +
      await page.locator('#verdict').getAttribute('data-cause'));

    // The viewer may not label: the server's 403, nothing stored.
    const noLabel = JSON.parse((await api(base, tokens.viewer,
      '/v1/history/' + encodeURIComponent('#' + arm2.recordId) + '/feedback', {
        method: 'POST', body: '{"cause":"' + NEW_CAUSE + '"}', refusal: true,
        headers: { 'Content-Type': 'application/json' },
      })).body).error.message;
    await sendCorrection(page, 2.5);
    const said403 = await feedbackResult(page, 403);
    if (!said403.includes(noLabel)) throw new Error('403 shown as "' + said403 + '", want "' + noLabel + '"');
    note('viewer: ' + said403);

    // The operator: an onset past the end is the server's 400; then saved.
    // A new token redraws the page: wait for that drawing.
    const drawn = await page.$eval('#episode', (e) => Number(e.dataset.replays));
    await page.evaluate((token) => { location.hash = 'token=' + encodeURIComponent(token); },
      tokens.operator);
    await page.waitForFunction((n) => Number(document.getElementById('episode').dataset.replays) > n,
      drawn);
    await waitForEpisodePage(page, arm2.recordId);
    await sendCorrection(page, 9999);
    const said400 = await feedbackResult(page, 400);
    if (!said400.includes('onset_seconds 9999')) throw new Error('400 shown as "' + said400 + '"');
    note('operator, bad onset: ' + said400);
    await sendCorrection(page, 2.5);
    const saved = await feedbackResult(page, 200);
    const label = await page.locator('#feedback-label').getAttribute('data-cause');
    if (label !== NEW_CAUSE) throw new Error('the label line shows ' + label);
    await page.screenshot({ path: path.join(args.out, 'episode.png'), fullPage: true });
    note('operator: ' + saved);

    // Another episode confirmed as served.
    await page.goto(base + '/?record=' + encodeURIComponent('#' + confirmed.recordId),
      { waitUntil: 'load' });
    await waitForEpisodePage(page, confirmed.recordId);
    await page.click('#feedback-confirm');
    await feedbackResult(page, 200);
    note('confirmed #' + confirmed.recordId + ' as ' + confirmed.cause);

    // The listing has both labels; the first one was never stored.
    const listed = (await api(base, tokens.viewer, '/v1/history?labelled=true')).episodes;
    const byId = Object.fromEntries(listed.map((e) => [e.recordId, e]));
    const corrected = byId[arm2.recordId];
    if (listed.length !== 2 || !corrected || corrected.label.cause !== NEW_CAUSE ||
        corrected.label.principal !== 'operator' || corrected.label.onsetSeconds !== 2.5 ||
        corrected.feedbackCount !== 1 || byId[confirmed.recordId].label.cause !== confirmed.cause) {
      throw new Error('the labelled listing: ' + JSON.stringify(listed));
    }

    // The fleet view: two fewer waiting, one corrected, the new cause.
    await page.goto(base + '/fleet.html', { waitUntil: 'load' });
    const after = await fleetTotals(page, recorded);
    if (after.waiting !== recorded - 2 || after.labelled !== 2 || after.corrected !== 1) {
      throw new Error('after the feedback: ' + JSON.stringify(after));
    }
    await page.waitForFunction((cause) =>
      document.getElementById('fleet-chart').dataset.keys.split(',').includes(cause), NEW_CAUSE);
    await page.locator('#fleet-labelled tbody tr[data-record="' + arm2.recordId + '"]').waitFor();
    if (await page.locator('#fleet-waiting tbody tr[data-record="' + arm2.recordId + '"]').count()) {
      throw new Error('the corrected episode is still waiting for a label');
    }
    await page.screenshot({ path: path.join(args.out, 'fleet-after.png'), fullPage: true });
    if (page.problems.length) throw new Error(page.problems.join('\n'));
    console.log('fleet: before ' + JSON.stringify(before) + ', after ' + JSON.stringify(after));
    console.log('fleet: screenshots ' + args.out + '/{fleet,episode,fleet-after}.png');
    console.log('1 passed, 0 failed');
  } finally {
    if (browser) await browser.close();
    if (daemon) await stopDaemon(daemon);
    fs.rmSync(tmp, { recursive: true, force: true });
  }
}

main().catch((error) => {
  console.error('fleet browser test failed: ' + (error.stack || error));
  process.exit(1);
});
