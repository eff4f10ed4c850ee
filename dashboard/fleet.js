// The fleet view (fleet.html, docs/dashboard.md "The fleet view"): from the
// episode store, the recorded episodes counted over time and split by
// cause, robot or site (GET /v1/history/summary, drawn as stacked bars with
// uPlot), the worst robots, and the episodes waiting for a label and those
// labelled (GET /v1/history?labelled=...), each a link to its episode page
// (/?record=#<record id>). The range, split and filters are kept in the
// URL's query, so that a link shows the same view.
'use strict';

(function () {
  const PALETTE = ['#1f6feb', '#c62828', '#2e7d32', '#ef6c00', '#6a1b9a',
    '#00838f', '#5d4037', '#ad1457', '#546e7a', '#9e9d24'];
  const POLL_MS = 5000;
  const LISTED = 20;  // rows of each episode list

  const { $, el, auth, getJson, causeSpan } = Wentwrong;

  let chart = null;  // { plot, layout }

  // The view's settings, from the controls.
  function settings() {
    const [span, bucket] = $('fleet-range').value.split('/').map(Number);
    return {
      span, bucket, by: $('fleet-by').value,
      robot: $('fleet-robot').value.trim(), site: $('fleet-site').value.trim(),
    };
  }

  // The controls from the URL's query, and back.
  function readQuery() {
    const q = new URLSearchParams(location.search);
    if (q.get('range') && [...$('fleet-range').options].some((o) => o.value === q.get('range'))) {
      $('fleet-range').value = q.get('range');
    }
    if (['cause', 'robot', 'site'].includes(q.get('by'))) $('fleet-by').value = q.get('by');
    $('fleet-robot').value = q.get('robot') || '';
    $('fleet-site').value = q.get('site') || '';
  }

  function writeQuery() {
    const s = settings();
    const q = new URLSearchParams({ range: $('fleet-range').value, by: s.by });
    if (s.robot) q.set('robot', s.robot);
    if (s.site) q.set('site', s.site);
    history.replaceState(history.state, '', location.pathname + '?' + q + location.hash);
  }

  function query(params) {
    const q = new URLSearchParams();
    for (const [name, value] of Object.entries(params)) {
      if (value !== '' && value != null) q.set(name, String(value));
    }
    return q.toString();
  }

  function recordLink(entry) {
    return '/?record=' + encodeURIComponent('#' + entry.recordId);
  }

  function when(us) {
    return new Date(Number(us || 0) / 1000).toLocaleString([], { dateStyle: 'short', timeStyle: 'short' });
  }

  function served(entry) { return entry.unknown ? 'UNKNOWN' : entry.cause || ''; }

  // ------------------------------------------------------------- the chart

  // Counts per bucket for each key, keys by their total (most first); past
  // the palette the smallest keys are drawn together as "other".
  function series(summary, buckets) {
    const byKey = new Map();
    const since = Number(summary.sinceUs || 0);
    const step = Number(summary.bucketSeconds) * 1e6;
    for (const c of summary.counts || []) {
      const key = c.key || '(none)';
      if (!byKey.has(key)) byKey.set(key, new Array(buckets).fill(0));
      const i = Math.round((Number(c.bucketStartUs || 0) - since) / step);
      if (i >= 0 && i < buckets) byKey.get(key)[i] += c.episodes || 0;
    }
    const total = (values) => values.reduce((a, b) => a + b, 0);
    let keys = [...byKey.keys()].sort((a, b) => total(byKey.get(b)) - total(byKey.get(a)) ||
      a.localeCompare(b));
    if (keys.length > PALETTE.length) {
      const other = new Array(buckets).fill(0);
      for (const key of keys.slice(PALETTE.length - 1)) {
        byKey.get(key).forEach((v, i) => { other[i] += v; });
      }
      keys = keys.slice(0, PALETTE.length - 1).concat(['other']);
      byKey.set('other', other);
    }
    return keys.map((key) => ({ key, counts: byKey.get(key) }));
  }

  function drawChart(summary) {
    const step = Number(summary.bucketSeconds);
    const since = Number(summary.sinceUs || 0) / 1e6;
    const buckets = Math.max(1, Math.ceil((Number(summary.untilUs) / 1e6 - since) / step));
    const x = Array.from({ length: buckets }, (_, i) => since + i * step);
    const parts = series(summary, buckets);
    // Stacked: each key's bar reaches the sum of it and the keys before
    // it; the tallest is drawn first, so that every key shows its part.
    const sums = [];
    parts.forEach((p, k) => {
      sums.push(p.counts.map((v, i) => v + (k > 0 ? sums[k - 1][i] : 0)));
    });
    const order = parts.map((_, k) => k).reverse();
    const layout = order.map((k) => parts[k].key).join('|') + '@' + buckets + '/' + step;
    // Nothing in a bucket draws no bar (a zero would draw a flat line).
    const data = [x].concat(order.map((k) => sums[k].map((v) => (v > 0 ? v : null))));
    const container = $('fleet-chart');
    if (!chart || chart.layout !== layout) {
      if (chart) chart.plot.destroy();
      container.replaceChildren();
      const bars = uPlot.paths.bars({ size: [0.8, 48] });
      chart = {
        layout,
        plot: new uPlot({
          width: Math.max(300, container.clientWidth || 900),
          height: 260,
          scales: { x: { time: true }, y: { range: (u, min, max) => [0, Math.max(1, max)] } },
          legend: { live: true },
          series: [{ label: 'bucket start' }].concat(order.map((k) => ({
            label: parts[k].key,
            stroke: PALETTE[k % PALETTE.length],
            fill: PALETTE[k % PALETTE.length] + 'cc',
            width: 1,
            paths: bars,
            points: { show: false },
            value: (u, v, s, i) => (i == null ? '–' : String(parts[k].counts[i])),
          }))),
          axes: [{}, { label: 'episodes' }],
        }, data, container),
      };
    } else {
      chart.plot.setData(data);
    }
    container.dataset.points = String(buckets);
    container.dataset.keys = parts.map((p) => p.key).join(',');
    container.dataset.total = String(parts.reduce((a, p) => a + p.counts.reduce((s, v) => s + v, 0), 0));
    const cut = $('fleet-truncated');
    cut.hidden = !summary.truncated;
    cut.textContent = 'More counts than the server answers at once ' +
      '(--history-summary-max-rows): the latest buckets are left out. ' +
      'Choose a longer bucket, a filter, or another split.';
  }

  // ------------------------------------------------------------- the lists

  function showTotals(s) {
    const box = $('totals');
    const figures = [['episodes', 'episodes'], ['anomalous', 'anomalous'],
      ['labelled', 'labelled'], ['corrected', 'corrected'], ['waiting', 'waiting for a label']];
    box.replaceChildren(...figures.map(([field, text]) => {
      box.dataset[field] = String(s[field] || 0);
      return el('span', {}, el('b', {}, String(s[field] || 0)), ' ' + text);
    }));
  }

  function showRobots(s) {
    const robots = s.worstRobots || [];
    $('fleet-robots').tBodies[0].replaceChildren(...robots.map((r) => {
      const row = el('tr', { title: 'show this robot only' },
        el('td', {}, r.robotId || '(no robot id)'),
        el('td', {}, String(r.episodes || 0)),
        el('td', {}, String(r.anomalous || 0)),
        el('td', {}, String(r.corrected || 0)),
        el('td', {}, String(r.waiting || 0)));
      row.dataset.robot = r.robotId || '';
      row.addEventListener('click', () => {
        $('fleet-robot').value = r.robotId || '';
        changed();
      });
      return row;
    }));
    $('no-robots').hidden = robots.length > 0;
  }

  function showEpisodes(table, empty, episodes, cells) {
    $(table).tBodies[0].replaceChildren(...episodes.map((e) => {
      const row = el('tr', { title: 'open the episode page' },
        el('td', {}, el('a', { href: recordLink(e) }, e.episodeId + ' #' + e.recordId)),
        ...cells(e).map((cell) => el('td', {}, cell)));
      row.dataset.record = String(e.recordId);
      row.dataset.episode = e.episodeId;
      row.addEventListener('click', (event) => {
        if (event.target.tagName !== 'A') location.href = recordLink(e);
      });
      return row;
    }));
    $(empty).hidden = episodes.length > 0;
  }

  async function refresh() {
    if (auth.waiting) return;
    const s = settings();
    // Buckets end on whole multiples of the bucket, the last one now.
    const until = Math.ceil(Date.now() / 1000 / s.bucket) * s.bucket;
    const since = until - s.span;
    const filters = { robot: s.robot, site: s.site, since };
    try {
      const [summary, waiting, labelled] = await Promise.all([
        getJson('/v1/history/summary?' + query(Object.assign({ until, bucket: s.bucket, by: s.by },
          filters))),
        getJson('/v1/history?' + query(Object.assign({ labelled: 'false', page_size: LISTED },
          filters))),
        getJson('/v1/history?' + query(Object.assign({ labelled: 'true', page_size: LISTED },
          filters))),
      ]);
      showTotals(summary);
      drawChart(summary);
      showRobots(summary);
      showEpisodes('fleet-waiting', 'no-waiting', waiting.episodes || [], (e) => [
        e.robotId || '–', causeSpan(served(e)), when(e.startedAtUs)]);
      showEpisodes('fleet-labelled', 'no-labelled', labelled.episodes || [], (e) => [
        causeSpan(served(e)), causeSpan(e.label.cause), e.label.principal || '–']);
      $('status').textContent = (summary.episodes || 0) + ' episodes in range · updated ' +
        new Date().toLocaleTimeString();
    } catch (error) {
      if (error.status === 401 || error.status === 403) return;  // the prompt tells
      $('status').textContent = (error.status ? 'server error: '
        : 'server unreachable: ') + error.message;
    }
  }

  function changed() {
    writeQuery();
    refresh();
  }

  readQuery();
  for (const id of ['fleet-range', 'fleet-by', 'fleet-robot', 'fleet-site']) {
    $(id).addEventListener('change', changed);
  }
  $('fleet-controls').addEventListener('submit', (event) => {
    event.preventDefault();
    changed();
  });
  window.addEventListener('resize', () => {
    if (chart) chart.plot.setSize({ width: Math.max(300, $('fleet-chart').clientWidth), height: 260 });
  });
  Wentwrong.start({ onToken: refresh });
  refresh();
  setInterval(refresh, POLL_MS);
}());
