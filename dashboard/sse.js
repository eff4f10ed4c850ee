// Server-sent events read with fetch() instead of EventSource, so that a
// request can carry an Authorization header (EventSource cannot set one).
//
// SseParser turns the text of a text/event-stream body, in chunks of any
// size, into events as the HTML standard's event stream interpretation
// does: lines end with CRLF, LF or CR; `event:` names the type (default
// "message"), `data:` lines are joined with "\n", `id:` sets the last
// event id, `retry:` the reconnection delay, a line starting with ":" is a
// comment (the server's keepalive), a blank line dispatches; an event
// without data is not dispatched, nor one the body ends inside.
//
// openEventStream(url, options) reads a stream and reconnects when the
// connection drops (a network error, the body ending, or nothing at all,
// not even a keepalive, for options.stallMs); an answer other than 200
// with text/event-stream ends it for good, as it does an EventSource.
//
// In the page the two are window.WentwrongSse; under node, the module's
// exports (tests/dashboard/sse_test.cjs).
'use strict';

(function (root) {
  class SseParser {
    // onEvent({type, data, lastEventId}) for each event; onComment(text)
    // for each comment line (without its ":"). Both may be null.
    constructor(onEvent, onComment) {
      this.onEvent = onEvent;
      this.onComment = onComment;
      this.rest = '';        // the unterminated end of the text so far
      this.afterCr = false;  // the text so far ended with CR: skip one LF
      this.type = '';
      this.data = '';
      this.lastEventId = '';
      this.retryMs = null;   // the last valid `retry:` field, if any
    }

    // Takes the next piece of the decoded body.
    push(text) {
      if (this.afterCr && text.length > 0) {
        this.afterCr = false;
        if (text.charCodeAt(0) === 10) text = text.slice(1);
      }
      const buffer = this.rest + text;
      let start = 0;
      // this.rest holds no line end: scan only what is new.
      for (let i = this.rest.length; i < buffer.length; i++) {
        const c = buffer.charCodeAt(i);
        if (c !== 10 && c !== 13) continue;
        const line = buffer.slice(start, i);
        if (c === 13) {
          if (i + 1 === buffer.length) {
            this.afterCr = true;
          } else if (buffer.charCodeAt(i + 1) === 10) {
            i++;
          }
        }
        start = i + 1;
        this.line(line);
      }
      this.rest = buffer.slice(start);
    }

    line(line) {
      if (line === '') {
        this.dispatch();
        return;
      }
      if (line.charCodeAt(0) === 58) {  // ':'
        if (this.onComment) this.onComment(line.slice(1));
        return;
      }
      const colon = line.indexOf(':');
      const field = colon < 0 ? line : line.slice(0, colon);
      let value = colon < 0 ? '' : line.slice(colon + 1);
      if (value.charCodeAt(0) === 32) value = value.slice(1);
      if (field === 'event') {
        this.type = value;
      } else if (field === 'data') {
        this.data += value + '\n';
      } else if (field === 'id') {
        if (!value.includes('\0')) this.lastEventId = value;
      } else if (field === 'retry') {
        if (/^[0-9]+$/.test(value)) this.retryMs = Number(value);
      }
      // Other fields are ignored.
    }

    dispatch() {
      const { type, data } = this;
      this.type = '';
      this.data = '';
      if (data === '') return;
      if (this.onEvent) {
        this.onEvent({ type: type || 'message', data: data.slice(0, -1),
          lastEventId: this.lastEventId });
      }
    }
  }

  // Reads the event stream at `url` until close() is called or the server
  // refuses it. Options (all optional):
  //   headers()            the request's headers, asked again for every
  //                        connection (a token can change between them);
  //   onOpen()             a connection got 200 and text/event-stream;
  //   onEvent(event)       {type, data, lastEventId} for each event;
  //   onComment(text)      each comment line;
  //   onDrop(reason, ms)   the connection dropped; the next try is in ms;
  //   onRefused(status, body)  an answer other than 200 with
  //                        text/event-stream (status 0: the request could
  //                        not be made, e.g. a header value a request
  //                        cannot hold); the stream is closed and not
  //                        tried again;
  //   retryMs              first delay before a reconnection (default
  //                        1000; the server's `retry:` field replaces it);
  //                        it doubles with each failed try in a row, up to
  //   maxRetryMs           (default 30000);
  //   stallMs              a connection silent this long is dropped and
  //                        tried again (default 15000; the server sends a
  //                        keepalive every second).
  // Returns {close(), state()}: state is 'connecting', 'open', 'waiting'
  // (for a reconnection) or 'closed'. No handler is called after close().
  function openEventStream(url, options) {
    const o = Object.assign({ retryMs: 1000, maxRetryMs: 30000, stallMs: 15000 }, options);
    let state = 'connecting';
    let controller = null;
    let timer = null;
    let retryMs = o.retryMs;
    let lastEventId = '';
    let failures = 0;  // failed tries since the last open connection

    const closed = () => state === 'closed';

    async function connect() {
      if (closed()) return;
      state = 'connecting';
      controller = new AbortController();
      const mine = controller;
      let stalled = false;
      let stallTimer = null;
      const arm = () => {
        clearTimeout(stallTimer);
        stallTimer = setTimeout(() => { stalled = true; mine.abort(); }, o.stallMs);
      };
      let reason = 'the stream ended';
      try {
        let headers;
        try {
          headers = new Headers(Object.assign({ Accept: 'text/event-stream' },
            o.headers ? o.headers() : {}));
        } catch (error) {
          // A header value a request cannot hold: trying again would fail
          // the same way.
          state = 'closed';
          if (o.onRefused) o.onRefused(0, error.message);
          return;
        }
        if (lastEventId) headers.set('Last-Event-ID', lastEventId);
        arm();
        const response = await fetch(url, { headers, cache: 'no-store', signal: mine.signal });
        const type = response.headers.get('Content-Type') || '';
        if (response.status !== 200 || !/^text\/event-stream/i.test(type)) {
          let body = '';
          try { body = await response.text(); } catch (error) { /* the status tells */ }
          clearTimeout(stallTimer);
          if (closed()) return;
          state = 'closed';
          if (o.onRefused) o.onRefused(response.status, body);
          return;
        }
        if (closed()) return;
        state = 'open';
        failures = 0;
        if (o.onOpen) o.onOpen();
        const parser = new SseParser(
          (event) => { if (!closed() && o.onEvent) o.onEvent(event); },
          (text) => { if (!closed() && o.onComment) o.onComment(text); });
        parser.lastEventId = lastEventId;  // the id lasts across connections
        const reader = response.body.getReader();
        const decoder = new TextDecoder('utf-8');  // drops a leading BOM
        try {
          for (;;) {
            const { value, done } = await reader.read();
            if (done || closed()) break;
            arm();
            parser.push(decoder.decode(value, { stream: true }));
            lastEventId = parser.lastEventId;
            if (parser.retryMs != null) retryMs = parser.retryMs;
          }
        } finally {
          if (closed()) reader.cancel().catch(() => {});
        }
      } catch (error) {
        reason = stalled ? 'nothing received for ' + o.stallMs + ' ms'
          : (error && error.message) || String(error);
      }
      clearTimeout(stallTimer);
      if (closed()) return;
      failures++;
      const delay = Math.min(o.maxRetryMs, retryMs * 2 ** Math.min(failures - 1, 20));
      state = 'waiting';
      timer = setTimeout(connect, delay);
      if (o.onDrop) o.onDrop(reason, delay);
    }

    // Never a handler call before this function returns.
    Promise.resolve().then(connect);
    return {
      close() {
        if (closed()) return;
        state = 'closed';
        clearTimeout(timer);
        if (controller) controller.abort();
      },
      state() { return state; },
    };
  }

  const api = { SseParser, openEventStream };
  if (typeof module === 'object' && module.exports) {
    module.exports = api;
  } else {
    root.WentwrongSse = api;
  }
}(typeof self !== 'undefined' ? self : this));
