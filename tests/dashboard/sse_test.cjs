// The page's event stream reader (dashboard/sse.js) under node: the parser
// against the event stream format (every way of ending a line, comments,
// fields, chunks split anywhere), and openEventStream against a real HTTP
// server of node's: the Authorization header asked again for every
// connection, reconnection after a drop (an event the drop cut is not
// dispatched; Last-Event-ID and the server's retry: delay are used),
// doubling delays while connecting fails, a stalled connection dropped,
// refusals (403, a wrong content type) ending the stream for good, and no
// event delivered after close().
//
// node sse_test.cjs --sse <dashboard/sse.js>
'use strict';

const assert = require('assert');
const http = require('http');

function parseArgs(argv) {
  if (argv.length !== 2 || argv[0] !== '--sse') throw new Error('usage: --sse <sse.js>');
  return { sse: argv[1] };
}

const { SseParser, openEventStream } = require(parseArgs(process.argv.slice(2)).sse);

let passed = 0;
let failed = 0;
async function test(name, body) {
  try {
    await body();
    passed++;
    console.log('ok   ' + name);
  } catch (error) {
    failed++;
    console.log('FAIL ' + name + '\n' + (error.stack || error));
  }
}

// Everything the parser reports for `pieces` fed one after another.
function parse(pieces) {
  const out = [];
  const parser = new SseParser(
    (e) => out.push(['event', e.type, e.data, e.lastEventId]),
    (c) => out.push(['comment', c]));
  for (const piece of pieces) parser.push(piece);
  return { out, parser };
}

// Every line ending, comments, a field without a colon, data without a
// space, several data lines, unknown fields, an event without data (not
// dispatched: its type does not carry over), ids (one with NUL ignored),
// retry (a bad one ignored), non-ASCII text, and an event the text ends
// inside (never dispatched).
const MIXED = 'event: snapshot\r\ndata: {"a":1}\r\n\r\n' +
  ': keepalive\n\n' +
  'event: step\rdata:{"b":2}\rid: 5\r\r' +
  'data: first\ndata\ndata:  two spaces\nfoo: bar\n\n' +
  'event: lonely\n\n' +
  'id: x\u0000y\nretry: 12a\ndata: café ✓\n\n' +
  'retry: 250\nevent: end\ndata: {}\n\n' +
  'event: step\ndata: {"cut":';
const MIXED_EXPECTED = [
  ['event', 'snapshot', '{"a":1}', ''],
  ['comment', ' keepalive'],
  ['event', 'step', '{"b":2}', '5'],
  ['event', 'message', 'first\n\n two spaces', '5'],
  ['event', 'message', 'café ✓', '5'],
  ['event', 'end', '{}', '5'],
];

async function parserTests() {
  await test('parser: the format, whole', () => {
    const { out, parser } = parse([MIXED]);
    assert.deepStrictEqual(out, MIXED_EXPECTED);
    assert.strictEqual(parser.retryMs, 250);
  });
  await test('parser: split in two at every position', () => {
    for (let i = 0; i <= MIXED.length; i++) {
      const { out } = parse([MIXED.slice(0, i), MIXED.slice(i)]);
      assert.deepStrictEqual(out, MIXED_EXPECTED, 'split at ' + i);
    }
  });
  await test('parser: one character at a time', () => {
    const { out } = parse([...MIXED]);
    assert.deepStrictEqual(out, MIXED_EXPECTED);
  });
  await test('parser: CR at a piece end, LF next, is one line end', () => {
    const { out } = parse(['data: a\r', '\n', '\r', '\ndata: b\r', '\r']);
    assert.deepStrictEqual(out, [['event', 'message', 'a', ''], ['event', 'message', 'b', '']]);
  });
  await test('parser: what wentwrongd sends', () => {
    const { out } = parse(['event: step\ndata: {"step":20,"t":2.0}\n\n: keepalive\n\n' +
      'event: end\ndata: {"reason":"closed","steps":124}\n\n']);
    assert.deepStrictEqual(out, [
      ['event', 'step', '{"step":20,"t":2.0}', ''],
      ['comment', ' keepalive'],
      ['event', 'end', '{"reason":"closed","steps":124}', ''],
    ]);
  });
}

// A node HTTP server whose nth request (0-based) `handlers[n]` answers.
async function serve(handlers) {
  const seen = [];
  const server = http.createServer((req, res) => {
    const n = seen.length;
    seen.push({ authorization: req.headers.authorization,
      lastEventId: req.headers['last-event-id'], accept: req.headers.accept });
    const handler = handlers[n];
    if (!handler) {
      res.writeHead(500);
      res.end('no handler for request ' + n);
      return;
    }
    handler(req, res);
  });
  await new Promise((resolve) => server.listen(0, '127.0.0.1', resolve));
  return { url: 'http://127.0.0.1:' + server.address().port + '/events', seen, server };
}

function sse(res) {
  res.writeHead(200, { 'Content-Type': 'text/event-stream', 'Cache-Control': 'no-cache' });
  res.flushHeaders();
}

// Opens a stream with `options` and resolves once `until(record)` holds
// after a callback; fails if it does not within a minute (a hang guard).
function record(url, options, until) {
  return new Promise((resolve, reject) => {
    const r = { events: [], comments: [], drops: [], refused: [], opens: 0 };
    let stream = null;
    const guard = setTimeout(() => {
      if (stream) stream.close();
      reject(new Error('no end in sight: ' + JSON.stringify(r)));
    }, 60000);
    const check = () => {
      if (!until(r)) return;
      clearTimeout(guard);
      r.stream = stream;
      resolve(r);
    };
    stream = openEventStream(url, Object.assign({
      onOpen: () => { r.opens++; check(); },
      onEvent: (e) => {
        r.events.push([e.type, e.data, e.lastEventId]);
        if (options.onEventThen) options.onEventThen(e, stream);
        check();
      },
      onComment: (c) => { r.comments.push(c); check(); },
      onDrop: (reason, ms) => { r.drops.push([reason, ms]); check(); },
      onRefused: (status, body) => { r.refused.push([status, body]); check(); },
    }, options));
  });
}

async function streamTests() {
  await test('stream: token per connection, reconnect after a drop, no event after close', async () => {
    let token = 'one';
    const { url, seen, server } = await serve([
      (req, res) => {
        sse(res);
        res.write('retry: 20\nid: 7\nevent: step\ndata: {"step":1}\n\n: keepalive\n\n');
        // Cut inside an event: it must not be dispatched.
        setTimeout(() => {
          res.write('event: step\ndata: {"st');
          setTimeout(() => req.socket.destroy(), 50);
        }, 50);
      },
      (req, res) => {
        sse(res);
        // A character whose UTF-8 bytes arrive in two writes.
        const e = Buffer.from('é');
        res.write(Buffer.concat([Buffer.from('event: note\ndata: caf'), e.subarray(0, 1)]));
        setTimeout(() => {
          res.write(Buffer.concat([e.subarray(1),
            Buffer.from('\n\nevent: end\ndata: {}\n\nevent: step\ndata: {"after":1}\n\n')]));
        }, 50);
      },
    ]);
    try {
      const r = await record(url, {
        headers: () => ({ Authorization: 'Bearer ' + token }),
        retryMs: 5000,  // replaced by the server's retry: 20
        onEventThen: (e, stream) => {
          if (e.type === 'step') token = 'two';
          if (e.type === 'end') stream.close();
        },
      }, (r) => r.events.some((e) => e[0] === 'end'));
      assert.deepStrictEqual(r.events, [
        ['step', '{"step":1}', '7'], ['note', 'café', '7'], ['end', '{}', '7']]);
      assert.deepStrictEqual(r.comments, [' keepalive']);
      assert.strictEqual(r.drops.length, 1, JSON.stringify(r.drops));
      assert.strictEqual(r.drops[0][1], 20);
      assert.strictEqual(r.opens, 2);
      assert.deepStrictEqual(seen.map((s) => s.authorization), ['Bearer one', 'Bearer two']);
      assert.deepStrictEqual(seen.map((s) => s.lastEventId), [undefined, '7']);
      assert.strictEqual(seen[0].accept, 'text/event-stream');
      assert.strictEqual(r.stream.state(), 'closed');
      assert.deepStrictEqual(r.refused, []);
    } finally {
      server.closeAllConnections();
      server.close();
    }
  });

  await test('stream: failed connections are tried again with doubling delays', async () => {
    const drop = (req) => req.socket.destroy();
    const { url, seen, server } = await serve([drop, drop, (req, res) => {
      sse(res);
      res.write('event: end\ndata: {}\n\n');
    }]);
    try {
      const r = await record(url, {
        retryMs: 10,
        onEventThen: (e, stream) => stream.close(),
      }, (r) => r.events.length === 1);
      assert.deepStrictEqual(r.drops.map((d) => d[1]), [10, 20]);
      assert.strictEqual(seen.length, 3);
      assert.strictEqual(r.opens, 1);
    } finally {
      server.closeAllConnections();
      server.close();
    }
  });

  await test('stream: a silent connection is dropped and tried again', async () => {
    const { url, server } = await serve([
      (req, res) => { sse(res); res.write(': hello\n\n'); },  // then nothing
      (req, res) => { sse(res); res.write('event: end\ndata: {}\n\n'); },
    ]);
    try {
      const r = await record(url, {
        retryMs: 10,
        stallMs: 300,
        onEventThen: (e, stream) => stream.close(),
      }, (r) => r.events.length === 1);
      assert.strictEqual(r.drops.length, 1);
      assert.match(r.drops[0][0], /nothing received for 300 ms/);
      assert.deepStrictEqual(r.comments, [' hello']);
    } finally {
      server.closeAllConnections();
      server.close();
    }
  });

  await test('stream: a refusal ends it for good, with the body', async () => {
    const body = '{"error":{"code":"PERMISSION_DENIED","message":"token \'m\' lacks scope \'read\'"}}';
    const { url, seen, server } = await serve([(req, res) => {
      res.writeHead(403, { 'Content-Type': 'application/json' });
      res.end(body);
    }]);
    try {
      const r = await record(url, {}, (r) => r.refused.length === 1);
      assert.deepStrictEqual(r.refused, [[403, body]]);
      assert.strictEqual(r.stream.state(), 'closed');
      assert.deepStrictEqual(r.drops, []);
      assert.strictEqual(seen.length, 1);
    } finally {
      server.closeAllConnections();
      server.close();
    }
  });

  await test('stream: 200 that is not an event stream is a refusal', async () => {
    const { url, server } = await serve([(req, res) => {
      res.writeHead(200, { 'Content-Type': 'text/html' });
      res.end('<html>');
    }]);
    try {
      const r = await record(url, {}, (r) => r.refused.length === 1);
      assert.deepStrictEqual(r.refused, [[200, '<html>']]);
      assert.strictEqual(r.stream.state(), 'closed');
    } finally {
      server.closeAllConnections();
      server.close();
    }
  });

  await test('stream: a token a header cannot hold is refused without a request', async () => {
    const { url, seen, server } = await serve([]);
    try {
      const r = await record(url, { headers: () => ({ Authorization: 'Bearer \u2603' }) },
        (r) => r.refused.length === 1);
      assert.strictEqual(r.refused[0][0], 0);
      assert.strictEqual(r.stream.state(), 'closed');
      assert.strictEqual(seen.length, 0);
    } finally {
      server.close();
    }
  });
}

(async () => {
  await parserTests();
  await streamTests();
  console.log(passed + ' passed, ' + failed + ' failed');
  process.exit(failed ? 1 : 0);
})();
