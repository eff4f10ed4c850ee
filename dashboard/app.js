// The live dashboard: polls /v1/episodes and /v1/identifications, and for
// the chosen episode follows /v1/episodes/{id}/events (server-sent events:
// snapshot, step, identification, missed, end), drawing the paper's
// picture with uPlot as the steps arrive. docs/dashboard.md describes the
// endpoints and the events.
'use strict';

(function () {
  const PALETTE = ['#1f6feb', '#c62828', '#2e7d32', '#ef6c00', '#6a1b9a',
    '#00838f', '#5d4037', '#ad1457', '#546e7a', '#9e9d24'];
  const SOUND_LEVEL = { NO_SOUND: 0, EGO_NOISE: 1, DROP: 2 };
  const SOUND_NAME = ['none', 'ego noise', 'drop'];
  const EXISTENCE_LEVEL = { YES: 0.8, UNKNOWN: 0.45, NO: 0.1 };
  const POLL_MS = 1000;

  let watched = null;  // the episode followed now

  function $(id) { return document.getElementById(id); }

  function el(tag, props, ...children) {
    const node = document.createElement(tag);
    Object.assign(node, props || {});
    for (const child of children) {
      node.append(child instanceof Node ? child : String(child));
    }
    return node;
  }

  async function getJson(path) {
    const response = await fetch(path, { cache: 'no-store' });
    if (!response.ok) throw new Error(path + ': HTTP ' + response.status);
    return response.json();
  }

  function isSafe(cause) { return /^safe$/i.test(cause || ''); }

  function causeSpan(cause) {
    if (!cause) return el('span', { className: 'muted' }, '–');
    return el('span', { className: 'cause ' + (isSafe(cause) ? 'safe' : 'anomaly') },
      cause);
  }

  function seconds(t) { return t == null ? '–' : t.toFixed(1) + ' s'; }

  // ---------------------------------------------------------------- lists

  async function refreshEpisodes() {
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
      $('status').textContent = 'server unreachable: ' + error.message;
    }
  }

  async function refreshRecent() {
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
    episode.snapshot = s;
    $('episode-title').textContent = s.episodeId;
    $('episode-meta').textContent = s.modelSet + '/' + s.modelVersion + ' · engines ' +
      s.engines.join(', ') + ' · ' + s.steps + ' steps before watching';
    episode.data.engines = s.engines.map(() => s.classes.map(() => []));
    makeCharts(episode);
    if (s.identification) onIdentification(episode, s.identification);
  }

  function onStep(episode, step) {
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
    const note = $('missed');
    note.hidden = false;
    note.textContent = episode.missed + ' steps were not shown: this page fell behind the stream.';
  }

  function onEnd(episode, end) {
    episode.source.close();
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

  function watch(id) {
    stopWatching();
    $('placeholder').hidden = true;
    $('episode').hidden = false;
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
    };
    episode.source = new EventSource('/v1/episodes/' + encodeURIComponent(id) + '/events');
    const on = (type, handler) => episode.source.addEventListener(type, (event) => {
      if (watched === episode) handler(episode, JSON.parse(event.data));
    });
    on('snapshot', onSnapshot);
    on('step', onStep);
    on('identification', onIdentification);
    on('missed', onMissed);
    on('end', onEnd);
    episode.source.onerror = () => {
      if (episode.source.readyState === EventSource.CLOSED && watched === episode) {
        $('episode-meta').textContent += ' · the stream closed';
      }
    };
    watched = episode;
    refreshEpisodes();
  }

  window.addEventListener('resize', () => {
    if (!watched) return;
    const width = chartWidth();
    for (const chart of [watched.charts.gripper, watched.charts.sound, watched.charts.objects]
      .concat(watched.charts.engines || [])) {
      if (chart) chart.setSize({ width, height: chart.height });
    }
  });

  refreshEpisodes();
  refreshRecent();
  setInterval(refreshEpisodes, POLL_MS);
  setInterval(refreshRecent, 2 * POLL_MS);
  const wanted = new URLSearchParams(location.search).get('episode');
  if (wanted) watch(wanted);
}());
