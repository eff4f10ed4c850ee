// The live dashboard: polls /v1/episodes and /v1/identifications, and for
// the chosen episode follows /v1/episodes/{id}/events (server-sent events:
// snapshot, step, identification, missed, end; read by sse.js), drawing
// the paper's picture with uPlot as the steps arrive; with ?record=<id>
// it draws a recorded episode the same way, all at once, with the form
// that confirms or corrects its verdict (record.js). docs/dashboard.md
// describes the endpoints, the events and the token (common.js): when the
// server checks tokens, every data request carries `Authorization:
// Bearer` with the token the URL's #token=... fragment or the prompt gave,
// kept in sessionStorage.
'use strict';

(function () {
  const PALETTE = ['#1f6feb', '#c62828', '#2e7d32', '#ef6c00', '#6a1b9a',
    '#00838f', '#5d4037', '#ad1457', '#546e7a', '#9e9d24'];
  const SOUND_LEVEL = { NO_SOUND: 0, EGO_NOISE: 1, DROP: 2 };
  const SOUND_NAME = ['none', 'ego noise', 'drop'];
  const EXISTENCE_LEVEL = { YES: 0.8, UNKNOWN: 0.45, NO: 0.1 };
  const POLL_MS = 1000;

  const {
    $, el, auth, authHeaders, errorMessage, refused, getJson, isSafe, causeSpan, seconds,
  } = Wentwrong;

  let watched = null;  // the episode followed now

  // ---------------------------------------------------------------- lists

  async function refreshEpisodes() {
    if (auth.waiting) return;
    const body = $('episodes').tBodies[0];
    try {
      const { episodes } = await getJson('/v1/episodes');
      body.replaceChildren(...episodes.map((e) => {
        const row = el('tr', { title: 'model ' + e.modelSet + '/' + e.modelVersion },
          el('td', {}, e.episodeId),
          el('td', {}, e.modelSet),
          el('td', {}, e.steps),
          el('td', {}, e.cause ? causeSpan(e.cause)
            : e.detected ? el('span', { className: 'cause anomaly' }, 'detected')
              : el('span', { className: 'muted' }, 'running')));
        row.dataset.episode = e.episodeId;
        if (watched && watched.id === e.episodeId) row.classList.add('chosen');
        row.addEventListener('click', () => watch(e.episodeId));
        return row;
      }));
      $('no-episodes').hidden = episodes.length > 0;
      $('status').textContent = episodes.length + ' running · updated ' +
        new Date().toLocaleTimeString();
    } catch (error) {
      if (error.status === 401 || error.status === 403) return;  // the prompt tells
      $('status').textContent = (error.status ? 'server error: '
        : 'server unreachable: ') + error.message;
    }
  }

  async function refreshRecent() {
    if (auth.waiting) return;
    try {
      const { identifications } = await getJson('/v1/identifications');
      $('recent').tBodies[0].replaceChildren(...identifications.map((r) => {
        const row = el('tr', { title: r.verdicts.map((v) => v.engine + ': ' + v.cause).join(', ') },
          el('td', {}, r.episodeId),
          el('td', {}, causeSpan(r.unknown ? 'UNKNOWN' : r.cause),
            r.trigger === 'DETECTION' ? el('span', { className: 'muted' }, ' (at detection)') : ''),
          el('td', {}, seconds(r.onsetT)),
          el('td', {}, new Date(r.unixMs).toLocaleTimeString()));
        row.dataset.episode = r.episodeId;
        row.dataset.trigger = r.trigger;
        return row;
      }));
      $('no-recent').hidden = identifications.length > 0;
    } catch (error) {
      // refreshEpisodes reports the server's state
    }
  }

  // --------------------------------------------------------------- charts

  function chartWidth() {
    return Math.max(300, $('episode').clientWidth - 32);
  }

  // Vertical lines at the detection and the identified onset.
  function markers(episode) {
    return {
      hooks: {
        draw: [(u) => {
          const ctx = u.ctx;
          const lines = [
            [episode.detectionT, '#ef6c00', 'detected'],
            [episode.onsetT, '#c62828', 'onset'],
          ];
          for (const [t, color, label] of lines) {
            if (t == null) continue;
            const x = u.valToPos(t, 'x', true);
            ctx.save();
            ctx.strokeStyle = color;
            ctx.fillStyle = color;
            ctx.lineWidth = 2 * devicePixelRatio;
            ctx.setLineDash([6 * devicePixelRatio, 4 * devicePixelRatio]);
            ctx.beginPath();
            ctx.moveTo(x, u.bbox.top);
            ctx.lineTo(x, u.bbox.top + u.bbox.height);
            ctx.stroke();
            ctx.font = (11 * devicePixelRatio) + 'px sans-serif';
            ctx.fillText(label, x + 4 * devicePixelRatio, u.bbox.top + 12 * devicePixelRatio);
            ctx.restore();
          }
        }],
      },
    };
  }

  function makeChart(episode, container, height, series, axes, scales) {
    const opts = {
      width: chartWidth(),
      height,
      plugins: [markers(episode)],
      scales: Object.assign({ x: { time: false } }, scales || {}),
      legend: { live: true },
      cursor: { sync: { key: 'episode' } },
      series: [{ label: 't (s)', value: (u, v) => (v == null ? '–' : v.toFixed(1)) }]
        .concat(series),
      axes: [{ label: 't (s)' }].concat(axes || [{}]),
    };
    const chart = new uPlot(opts, [[]].concat(series.map(() => [])), container);
    chart.container = container;
    return chart;
  }

  function stepped() { return uPlot.paths.stepped({ align: 1 }); }

  function makeObjectChart(episode) {
    if (episode.charts.objects) episode.charts.objects.destroy();
    const ids = episode.objectIds;
    const container = $('chart-objects');
    container.replaceChildren();
    episode.charts.objects = makeChart(episode, container, 40 + 34 * Math.max(1, ids.length),
      ids.map((id, i) => ({
        label: id,
        stroke: PALETTE[i % PALETTE.length],
        fill: PALETTE[i % PALETTE.length] + '40',
        fillTo: i,
        width: 2,
        paths: stepped(),
        value: (u, v) => (v == null ? '–'
          : Object.keys(EXISTENCE_LEVEL).find((k) => Math.abs(i + EXISTENCE_LEVEL[k] - v) < 1e-6) || '–'),
      })),
      [{
        splits: () => ids.map((_, i) => i + 0.5),
        values: (u, splits) => splits.map((s) => ids[Math.floor(s)] || ''),
        size: 90,
      }],
      { y: { range: [0, Math.max(1, ids.length)] } });
  }

  function makeCharts(episode) {
    const s = episode.snapshot;
    episode.charts.gripper = makeChart(episode, $('chart-gripper'), 180, [
      { label: 'gripper force', stroke: PALETTE[1], width: 2 },
      { label: 'finger position', stroke: PALETTE[0], width: 2 },
    ], [{ label: '0..100' }], { y: { range: [0, 100] } });
    episode.charts.sound = makeChart(episode, $('chart-sound'), 150, [
      { label: 'sound', stroke: PALETTE[3], fill: PALETTE[3] + '33', width: 2,
        paths: stepped(), value: (u, v) => (v == null ? '–' : SOUND_NAME[v]) },
    ], [{
      splits: () => [0, 1, 2],
      values: (u, splits) => splits.map((v) => SOUND_NAME[v] || ''),
      size: 90,
    }], { y: { range: [-0.2, 2.2] } });
    makeObjectChart(episode);
    const holder = $('engine-charts');
    holder.replaceChildren();
    episode.charts.engines = s.engines.map((engine) => {
      const container = el('div', { className: 'chart' });
      container.dataset.points = '0';
      container.dataset.engine = engine;
      holder.append(el('div', { className: 'chart-block' },
        el('h3', {}, engine + ': P(class | steps so far)'), container));
      return makeChart(episode, container, 170, s.classes.map((c, i) => ({
        label: c,
        stroke: PALETTE[i % PALETTE.length],
        width: isSafe(c) ? 1 : 2,
        value: (u, v) => (v == null ? '–' : v.toFixed(2)),
      })), [{ label: 'P' }], { y: { range: [0, 1] } });
    });
  }

  function drawSoon(episode) {
    if (episode.drawPending) return;
    episode.drawPending = true;
    requestAnimationFrame(() => {
      episode.drawPending = false;
      if (watched !== episode) return;
      const d = episode.data;
      const n = d.t.length;
      const put = (chart, columns) => {
        chart.setData([d.t].concat(columns));
        chart.container.dataset.points = String(n);
      };
      put(episode.charts.gripper, [d.force, d.finger]);
      put(episode.charts.sound, [d.sound]);
      if (episode.objectsChanged) {
        episode.objectsChanged = false;
        makeObjectChart(episode);
      }
      put(episode.charts.objects, episode.objectIds.map((id) => d.objects[id]));
      episode.charts.engines.forEach((chart, e) => put(chart, d.engines[e]));
    });
  }

  // --------------------------------------------------------------- events

  function onSnapshot(episode, s) {
    if (episode.snapshot) {
      // Again after a reconnection: the same session goes on where it was
      // (the steps in between are reported as missed); another session of
      // the episode starts afresh.
      if (episode.snapshot.session === s.session) {
        const gap = s.steps - episode.nextStep;
        if (gap > 0) onMissed(episode, { missed: gap });
        if (s.identification) onIdentification(episode, s.identification);
        return;
      }
      watch(episode.id);
      return;
    }
    episode.snapshot = s;
    episode.nextStep = s.steps;
    $('episode').dataset.stepsBefore = String(s.steps);
    $('episode-title').textContent = s.episodeId;
    $('episode-meta').textContent = s.modelSet + '/' + s.modelVersion + ' · engines ' +
      s.engines.join(', ') + ' · ' + s.steps + ' steps before watching';
    episode.data.engines = s.engines.map(() => s.classes.map(() => []));
    makeCharts(episode);
    if (s.identification) onIdentification(episode, s.identification);
  }

  function onStep(episode, step) {
    if (step.step != null && step.step < episode.nextStep) return;  // seen before
    episode.nextStep = (step.step != null ? step.step : episode.nextStep) + 1;
    const d = episode.data;
    d.t.push(step.t);
    d.force.push(step.force ?? null);
    d.finger.push(step.finger ?? null);
    d.sound.push(step.sound in SOUND_LEVEL ? SOUND_LEVEL[step.sound] : null);
    const seen = new Set();
    (step.objects || []).forEach((o) => {
      if (!(o.id in d.objects)) {
        episode.objectIds.push(o.id);
        d.objects[o.id] = new Array(d.t.length - 1).fill(null);
        episode.objectsChanged = true;
      }
      const i = episode.objectIds.indexOf(o.id);
      const level = EXISTENCE_LEVEL[o.existence];
      d.objects[o.id].push(level == null ? null : i + level);
      seen.add(o.id);
    });
    for (const id of episode.objectIds) if (!seen.has(id)) d.objects[id].push(null);
    step.engines.forEach((engine, e) => {
      engine.p.forEach((p, c) => d.engines[e][c].push(p));
    });
    if (step.detected && episode.detectionT == null) episode.detectionT = step.t;
    drawSoon(episode);
  }

  function onIdentification(episode, id) {
    const final = id.trigger === 'TRIGGER_END';
    const cause = id.unknown ? 'UNKNOWN' : id.cause;
    episode.onsetT = id.onsetT;
    if (id.detection && id.detection.t != null) episode.detectionT = id.detection.t;
    const box = $('verdict');
    box.className = 'verdict ' + (isSafe(cause) ? 'safe' : 'anomaly');
    box.dataset.cause = cause;
    box.dataset.trigger = id.trigger;
    const detection = id.detection
      ? el('p', {}, 'Detected at ' + seconds(id.detection.t) + ' (step ' + id.detection.step +
        ') by ' + String(id.detection.source).replace('SOURCE_', '').toLowerCase() +
        (id.detection.reason ? ': ' + id.detection.reason : ''))
      : el('p', { className: 'muted' }, 'Nothing was detected.');
    const verdicts = el('ul', {}, ...id.verdicts.map((v) => el('li', {},
      v.engine + ': ', causeSpan(v.cause),
      v.onsetT != null ? ' from ' + seconds(v.onsetT) +
        (v.onsetAction && v.onsetAction.type ? ' (' + v.onsetAction.type.replace('ACTION_TYPE_', '').toLowerCase() + ')' : '') : '',
      ' · confidence ' + Number(v.confidence).toFixed(2))));
    const evidence = el('ul', {}, ...(id.evidence || []).map((e) => el('li', {},
      seconds(e.t) + ' · ' + String(e.kind).replace('KIND_', '').toLowerCase() +
      (e.object ? ' · ' + e.object : '') + ': ' + e.text)));
    box.replaceChildren(
      el('p', { className: 'headline' }, final ? 'Identified: ' : 'At detection: ',
        causeSpan(cause), id.onsetT != null ? ' · onset ' + seconds(id.onsetT) : '',
        ' · ' + id.steps + ' steps'),
      detection,
      el('h3', {}, 'Every engine'), verdicts,
      el('h3', {}, 'Evidence'),
      (id.evidence || []).length ? evidence : el('p', { className: 'muted' }, 'none'));
    if (episode.charts.gripper) drawSoon(episode);
  }

  function onMissed(episode, m) {
    episode.missed += m.missed;
    $('episode').dataset.missed = String(episode.missed);
    const note = $('missed');
    note.hidden = false;
    note.textContent = episode.missed + ' steps were not shown: this page fell behind ' +
      'the stream' + (Number($('episode').dataset.reconnects) > 0 ? ' or lost it for a while.' : '.');
  }

  function onEnd(episode, end) {
    episode.ended = true;
    episode.source.close();
    if (end.steps != null) $('episode').dataset.endSteps = String(end.steps);
    $('episode-meta').textContent += ' · ended' + (end.steps != null ? ' after ' + end.steps + ' steps' : '');
  }

  function stopWatching() {
    if (!watched) return;
    watched.source.close();
    for (const chart of [watched.charts.gripper, watched.charts.sound, watched.charts.objects]
      .concat(watched.charts.engines || [])) {
      if (chart) chart.destroy();
    }
    watched = null;
  }

  // Shows episode `id` afresh, charts empty, and returns its state.
  function showEpisode(id) {
    stopWatching();
    $('feedback').hidden = true;
    $('placeholder').hidden = true;
    $('episode').hidden = false;
    // Every step is one of: before watching, shown (a chart's
    // data-points), missed; the browser test checks they add up.
    Object.assign($('episode').dataset,
      { reconnects: '0', stepsBefore: '', missed: '0', endSteps: '', record: '' });
    $('episode-title').textContent = id;
    $('episode-meta').textContent = '';
    $('missed').hidden = true;
    const box = $('verdict');
    box.className = 'verdict';
    box.dataset.cause = '';
    box.replaceChildren(el('p', { className: 'muted' }, 'No identification yet.'));
    for (const c of ['chart-gripper', 'chart-sound', 'chart-objects']) {
      $(c).replaceChildren();
      $(c).dataset.points = '0';
    }
    const episode = {
      id,
      charts: {},
      data: { t: [], force: [], finger: [], sound: [], objects: {}, engines: [] },
      objectIds: [],
      objectsChanged: false,
      detectionT: null,
      onsetT: null,
      missed: 0,
      drawPending: false,
      snapshot: null,
      nextStep: 0,  // the step event expected next
      ended: false,
    };
    watched = episode;
    return episode;
  }

  function watch(id) {
    const episode = showEpisode(id);
    const handlers = {
      snapshot: onSnapshot,
      step: onStep,
      identification: onIdentification,
      missed: onMissed,
      end: onEnd,
    };
    const sentToken = auth.token;
    const meta = (text) => {
      if (watched === episode) $('episode-meta').textContent += ' · ' + text;
    };
    episode.source = WentwrongSse.openEventStream(
      '/v1/episodes/' + encodeURIComponent(id) + '/events', {
        headers: authHeaders,
        onEvent: (event) => {
          if (watched !== episode || !(event.type in handlers)) return;
          handlers[event.type](episode, JSON.parse(event.data));
        },
        onDrop: (reason, ms) => {
          $('episode').dataset.reconnects = String(Number($('episode').dataset.reconnects || 0) + 1);
          meta('the stream broke (' + reason + '), again in ' + (ms / 1000).toFixed(1) + ' s');
        },
        onRefused: (status, body) => {
          if (status === 401 || status === 403) {
            refused(status, body, sentToken);
          } else if (status === 404 && episode.snapshot) {
            meta('the episode no longer runs');
          } else {
            if (!episode.snapshot) $('episode-title').textContent = id;
            meta('the stream closed: ' + errorMessage(body, status ? 'HTTP ' + status : body));
          }
        },
      });
    refreshEpisodes();
  }

  // A recorded episode (GET /v1/history/{id}; id is an episode id or
  // #<record id>): its charts drawn at once from the record, through the
  // live events' handlers, and the form to confirm or correct its verdict
  // (record.js).
  async function replay(id) {
    const episode = showEpisode(id);
    episode.recorded = true;
    episode.source = { close() {} };
    let answer;
    try {
      answer = await getJson('/v1/history/' + encodeURIComponent(id));
    } catch (error) {
      if (watched === episode) {
        $('episode-meta').textContent = error.status === 401 || error.status === 403
          ? 'a token is needed' : error.message;
      }
      return;
    }
    if (watched !== episode) return;
    const events = WentwrongRecord.toEvents(answer);
    onSnapshot(episode, events.snapshot);
    for (const step of events.steps) onStep(episode, step);
    for (const found of events.identifications) onIdentification(episode, found);
    episode.ended = true;
    $('episode').dataset.endSteps = String(events.steps.length);
    $('episode').dataset.record = String(answer.entry.recordId);
    $('episode-meta').textContent = WentwrongRecord.describe(answer);
    document.querySelector('h1 span').textContent = 'episode';
    document.title = 'wentwrong: episode ' + id;
    WentwrongRecord.showFeedback(answer, events);
    // Counts the records drawn (the browser test waits for a new one).
    $('episode').dataset.replays = String(Number($('episode').dataset.replays || 0) + 1);
  }

  window.addEventListener('resize', () => {
    if (!watched) return;
    const width = chartWidth();
    for (const chart of [watched.charts.gripper, watched.charts.sound, watched.charts.objects]
      .concat(watched.charts.engines || [])) {
      if (chart) chart.setSize({ width, height: chart.height });
    }
  });

  Wentwrong.start({
    onToken: () => {
      refreshEpisodes();
      refreshRecent();
      if (watched) (watched.recorded ? replay : watch)(watched.id);
    },
  });

  refreshEpisodes();
  refreshRecent();
  setInterval(refreshEpisodes, POLL_MS);
  setInterval(refreshRecent, 2 * POLL_MS);
  const query = new URLSearchParams(location.search);
  if (query.get('record')) replay(query.get('record'));
  else if (query.get('episode')) watch(query.get('episode'));
}());
