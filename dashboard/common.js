// What every page of the dashboard shares (docs/dashboard.md, "Tokens"):
// the bearer token (from the URL's #token=... fragment or the prompt, kept
// in the tab's sessionStorage, sent as `Authorization: Bearer` with every
// data request), the prompt that asks for it with the server's refusal,
// and small helpers to fetch JSON and make elements. A page calls
// Wentwrong.start({ onToken }) once; onToken runs when a new token is
// taken, for the page to ask for its data again.
'use strict';

(function () {
  const TOKEN_KEY = 'wentwrong.token';

  // The page's hooks (Wentwrong.start).
  const page = { onToken: () => {} };

  function $(id) { return document.getElementById(id); }

  // ---------------------------------------------------------------- token

  // The token sent with every data request ('' : none), and whether the
  // page waits for one from the prompt (polling pauses meanwhile).
  const auth = { token: '', waiting: false };

  function storeToken(token) {
    auth.token = token;
    try {
      if (token) sessionStorage.setItem(TOKEN_KEY, token);
      else sessionStorage.removeItem(TOKEN_KEY);
    } catch (error) {
      // Storage refused (a private window's policy): the token lasts as
      // long as the page.
    }
  }

  function loadToken() {
    try {
      auth.token = sessionStorage.getItem(TOKEN_KEY) || '';
    } catch (error) {
      auth.token = '';
    }
  }

  // Takes `token=...` out of the URL's fragment (which the browser never
  // sends) into sessionStorage and the address bar's URL without it.
  // Returns whether the fragment had one.
  function takeTokenFromFragment() {
    const parts = location.hash.replace(/^#/, '').split('&').filter((p) => p !== '');
    const at = parts.findIndex((p) => p.startsWith('token='));
    if (at < 0) return false;
    let token = parts[at].slice('token='.length);
    try {
      token = decodeURIComponent(token);
    } catch (error) {
      // Not percent-encoded text: taken as it is.
    }
    parts.splice(at, 1);
    history.replaceState(history.state, '', location.pathname + location.search +
      (parts.length ? '#' + parts.join('&') : ''));
    storeToken(token.trim());
    return true;
  }

  // Whether a header can carry `token`: a tokens file's tokens are
  // printable ASCII without spaces.
  function sendable(token) { return /^[\x21-\x7e]*$/.test(token); }

  function authHeaders() {
    return auth.token ? { Authorization: 'Bearer ' + auth.token } : {};
  }

  // The message of the service's JSON error body, else `fallback`.
  function errorMessage(body, fallback) {
    try {
      const message = JSON.parse(body).error.message;
      if (message) return String(message);
    } catch (error) {
      // Not the service's error shape.
    }
    return fallback;
  }

  // A 401 or 403 answer to a request made with `sentToken`: asks for a
  // token, saying what the server said. An answer to a token already
  // replaced is ignored.
  function refused(status, body, sentToken) {
    if (sentToken !== auth.token) return;
    const said = errorMessage(body, 'HTTP ' + status);
    let text;
    if (status === 401) {
      text = auth.token ? 'The server refused the token: ' + said + '.'
        : 'This server needs a token with the read scope (' + said + ').';
      if (auth.token) storeToken('');
    } else {
      text = 'The server refused this token: ' + said + '.';
    }
    askForToken(text, String(status));
    if (status === 403) $('status').textContent = 'token refused';
    const input = $('auth-token');
    if (document.activeElement !== input) {
      input.value = '';
      input.focus();
    }
  }

  // Asks for a token saying `text` (e.g. why the last one was not sent).
  function askForToken(text, status) {
    auth.waiting = true;
    $('auth-message').textContent = text;
    $('auth').dataset.status = status;
    $('auth').hidden = false;
    $('status').textContent = 'token needed';
  }

  // A new token (from the prompt or the fragment): every view asks again.
  // A token no header can carry is not sent.
  function tokenChanged() {
    if (!sendable(auth.token)) {
      storeToken('');
      askForToken('A token is printable ASCII without spaces; that one is not.', 'invalid');
      return;
    }
    auth.waiting = false;
    $('auth').hidden = true;
    $('auth').dataset.status = '';
    page.onToken();
  }

  class HttpError extends Error {
    constructor(path, status, body) {
      super(path + ': ' + errorMessage(body, 'HTTP ' + status));
      this.status = status;
    }
  }

  function el(tag, props, ...children) {
    const node = document.createElement(tag);
    Object.assign(node, props || {});
    for (const child of children) {
      node.append(child instanceof Node ? child : String(child));
    }
    return node;
  }

  async function getJson(path) {
    const sentToken = auth.token;
    const response = await fetch(path, { cache: 'no-store', headers: authHeaders() });
    if (!response.ok) {
      const body = await response.text();
      if (response.status === 401 || response.status === 403) {
        refused(response.status, body, sentToken);
      }
      throw new HttpError(path, response.status, body);
    }
    return response.json();
  }

  // POSTs `body` as JSON; resolves to { status, body } whatever the
  // status (the caller shows the server's refusal where it belongs).
  async function postJson(path, body) {
    const response = await fetch(path, {
      method: 'POST', cache: 'no-store', body: JSON.stringify(body),
      headers: Object.assign({ 'Content-Type': 'application/json' }, authHeaders()),
    });
    return { status: response.status, body: await response.text() };
  }

  function isSafe(cause) { return /^safe$/i.test(cause || ''); }

  function causeSpan(cause) {
    if (!cause) return el('span', { className: 'muted' }, '–');
    return el('span', { className: 'cause ' + (isSafe(cause) ? 'safe' : 'anomaly') },
      cause);
  }

  function seconds(t) { return t == null ? '–' : t.toFixed(1) + ' s'; }

  // The prompt's content, the same on every page.
  function fillPrompt() {
    const input = el('input', { id: 'auth-token', type: 'password', spellcheck: false, size: 40 });
    const hint = el('p', { className: 'muted' }, 'Kept in this tab only (sessionStorage). ' +
      'A link can carry it as ', el('code', {}, '#token=…'),
      ', which the browser never sends to the server.');
    $('auth').replaceChildren(el('p', { id: 'auth-message' }),
      el('label', { htmlFor: 'auth-token' }, 'Token'), ' ', input, ' ',
      el('button', { type: 'submit' }, 'Use this token'), hint);
  }

  // Reads the kept token and the fragment's, and listens for a new one in
  // the fragment or the prompt.
  function start(hooks) {
    Object.assign(page, hooks);
    fillPrompt();
    loadToken();
    if (takeTokenFromFragment() && !sendable(auth.token)) tokenChanged();
    window.addEventListener('hashchange', () => {
      if (takeTokenFromFragment()) tokenChanged();
    });
    $('auth').addEventListener('submit', (event) => {
      event.preventDefault();
      const token = $('auth-token').value.trim();
      $('auth-token').value = '';
      storeToken(token);
      tokenChanged();
    });
  }

  window.Wentwrong = {
    $, el, auth, authHeaders, errorMessage, refused, askForToken, HttpError,
    getJson, postJson, isSafe, causeSpan, seconds, start,
  };
}());
