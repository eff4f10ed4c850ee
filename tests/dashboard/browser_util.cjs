// What the dashboard's browser tests share: child processes, waiting,
// wentwrongd on free loopback ports (stopped with SIGTERM, which must exit
// 0), Debian's chromium through playwright-core, pages that collect their
// errors, and the service's refusals.
'use strict';

const { spawn } = require('child_process');
const fs = require('fs');
const path = require('path');

// `--name value` pairs into { name: value }; each of `required` must be
// there (`usage` says how).
function parseArgs(argv, required, usage) {
  const args = {};
  for (let i = 0; i < argv.length; i += 2) {
    if (!argv[i].startsWith('--') || i + 1 >= argv.length) throw new Error('usage: ' + usage);
    args[argv[i].slice(2)] = argv[i + 1];
  }
  for (const name of required) {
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

// The service's error message for a request to `url` with `token` ('':
// none), checking the status (and, for 401, the challenge).
async function serverRefusal(url, token, status) {
  const response = await fetch(url, { headers: token ? { Authorization: 'Bearer ' + token } : {} });
  const body = await response.text();
  if (response.status !== status) {
    throw new Error(url + ' with ' + (token ? 'a token' : 'no token') + ': want HTTP ' + status +
      ', got ' + response.status + ' ' + body);
  }
  if (status === 401 && !/^Bearer/i.test(response.headers.get('WWW-Authenticate') || '')) {
    throw new Error(url + ': 401 without WWW-Authenticate: Bearer');
  }
  return JSON.parse(body).error.message;
}

// A page that records its errors into page.problems. Answers of 401 and
// 403 (page.refusalPattern) are expected while `page.refusalsExpected`
// holds, and an event
// stream cut short is counted in page.cutStreams (the proxy's cut); any
// other error fails the test.
async function newPage(browser) {
  const page = await browser.newPage({ viewport: { width: 1400, height: 1500 } });
  page.problems = [];
  page.refusalsExpected = false;
  page.refusalPattern = /status of 40[13]/;
  page.cutStreams = 0;
  page.on('pageerror', (error) => page.problems.push('page error: ' + error.message));
  page.on('console', (message) => {
    if (message.type() !== 'error') return;
    if (page.refusalsExpected && page.refusalPattern.test(message.text())) return;
    if (/ERR_INCOMPLETE_CHUNKED_ENCODING/.test(message.text()) &&
        /\/events$/.test(message.location().url)) {
      page.cutStreams++;
      return;
    }
    page.problems.push('console: ' + message.text() + ' (' + message.location().url + ')');
  });
  return page;
}

// The page's scripts ran: uPlot and each of the `globals` its own files
// define (they need no token).
async function checkPageLoaded(page, globals = ['Wentwrong', 'WentwrongSse']) {
  const title = await page.title();
  if (!title.includes('wentwrong')) throw new Error('unexpected page title ' + title);
  await page.waitForFunction((names) => typeof uPlot === 'function' &&
    names.every((name) => typeof window[name] === 'object'), globals,
  { timeout: 10000 }).catch((error) => {
    throw new Error(error.message + '\nthe page\'s scripts did not run; its errors:\n' +
      (page.problems.join('\n') || 'none'));
  });
}

// Waits for the token prompt to show `message` (the server's).
async function waitForPrompt(page, message, status) {
  await page.locator('#auth').waitFor({ state: 'visible', timeout: 10000 });
  await page.waitForFunction(([want, code]) => {
    const auth = document.getElementById('auth');
    return auth.dataset.status === code &&
      document.getElementById('auth-message').textContent.includes(want);
  }, [message, String(status)], { timeout: 10000 }).catch(async () => {
    const shown = await page.locator('#auth-message').textContent();
    throw new Error('the prompt shows "' + shown + '", want HTTP ' + status +
      ' with the server\'s "' + message + '"');
  });
  note('prompt: ' + await page.locator('#auth-message').textContent());
}

// wentwrongd with `args` (and its ports on 127.0.0.1, written to a ready
// file in `tmp`); resolves to { daemon, ports } once it serves.
async function startDaemon(bin, args, tmp) {
  const readyFile = path.join(tmp, 'ready.json');
  const daemon = run(path.join(bin, 'wentwrongd'), [
    '--grpc-address=127.0.0.1:0', '--http-address=127.0.0.1:0',
    '--ready-file=' + readyFile, '--threads=2',
  ].concat(args));
  await waitFor('wentwrongd to get ready', () => daemon.exitCode === null
    ? fs.existsSync(readyFile)
    : Promise.reject(new Error('wentwrongd exited ' + daemon.exitCode + ':\n' + daemon.output)),
  30000);
  return { daemon, ports: JSON.parse(fs.readFileSync(readyFile, 'utf8')) };
}

// SIGTERM, then SIGKILL after 10 s; an exit other than 0 fails the test.
async function stopDaemon(daemon) {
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
}

// Debian's chromium (or $CHROMIUM), headless, through the playwright-core
// in `modules`.
async function launchChromium(modules) {
  const chromium = process.env.CHROMIUM || '/usr/bin/chromium';
  if (!fs.existsSync(chromium)) {
    throw new Error(chromium + ' is missing: scripts/install-deps.sh installs chromium');
  }
  const { chromium: launcher } = require(path.join(modules, 'playwright-core'));
  const browser = await launcher.launch({
    executablePath: chromium,
    headless: true,
    args: ['--no-sandbox', '--disable-gpu', '--disable-dev-shm-usage'],
  });
  note('chromium started');
  return browser;
}

module.exports = {
  parseArgs, note, sleep, waitFor, run, serverRefusal, newPage, checkPageLoaded, waitForPrompt, startDaemon,
  stopDaemon, launchChromium,
};
