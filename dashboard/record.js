// A recorded episode on the page (/?record=<id>, docs/dashboard.md,
// "The episode page"): GET /v1/history/{id}'s answer (protobuf's JSON
// mapping, default values left out) turned into the live stream's events
// so that app.js draws it with the same charts, and the form that confirms
// or corrects its verdict through POST /v1/history/{id}/feedback with the
// viewer's token. The server's refusals (400, 401, 403) are shown on the
// form in its own words.
'use strict';

(function () {
  const { $, el, auth, errorMessage, refused, askForToken, postJson, isSafe, causeSpan, seconds } =
    Wentwrong;

  // "SOUND_CLASS_EGO_NOISE" -> "EGO_NOISE", as the live events name them.
  function short(name, prefix) {
    const text = name || prefix + 'UNSPECIFIED';
    return text.startsWith(prefix) ? text.slice(prefix.length) : text;
  }

  // A RecordedStep as the live stream's step event.
  function stepEvent(recorded) {
    const r = recorded.result || {};
    const event = {
      step: r.step || 0,
      t: r.t || 0,
      engines: (r.engines || []).map((e) => ({ engine: e.engine, p: e.probabilities || [] })),
      score: r.detectorScore || 0,
      detected: !!r.detected,
    };
    const m = (recorded.observation || {}).manipulation;
    if (m) {
      const action = m.action || {};
      Object.assign(event, {
        force: m.gripperForce || 0,
        finger: m.fingerPosition || 0,
        gripper: short(m.gripper, 'GRIPPER_STATE_'),
        sound: short(m.sound, 'SOUND_CLASS_'),
        laser: m.laserDistanceM || 0,
        objects: (m.objects || []).map((o) => ({
          id: o.id || '', existence: short(o.existence, 'EXISTENCE_'),
        })),
        action: { type: short(action.type, 'ACTION_TYPE_'), phase: action.phase || 0 },
      });
    }
    return event;
  }

  // An Identification as the live stream's identification event: defaults
  // filled in, and the consensus onset (that of the first engine that
  // voted the cause, as the server computes it for the live event).
  function identificationEvent(found) {
    const event = Object.assign({
      trigger: 'TRIGGER_UNSPECIFIED', steps: 0, t: 0, cause: '', unknown: false,
    }, found);
    event.verdicts = (found.verdicts || []).map((v) => Object.assign({ cause: '', confidence: 0 }, v));
    event.evidence = (found.evidence || []).map((e) => Object.assign({ t: 0, kind: '', text: '' }, e));
    if (found.detection) {
      event.detection = Object.assign({ t: 0, step: 0, source: '', reason: '' }, found.detection);
    }
    const onset = event.verdicts.find((v) => v.cause === event.cause && v.onsetT != null);
    event.onsetT = onset ? onset.onsetT : null;
    event.onsetStep = onset ? onset.onsetStep || 0 : null;
    return event;
  }

  // The events of a GetHistoryResponse: a snapshot, the steps, the
  // identifications in the order they were answered.
  function toEvents(answer) {
    const record = answer.record || {};
    const session = record.session || {};
    const entry = answer.entry || {};
    return {
      snapshot: {
        session: 'record ' + entry.recordId,
        episodeId: entry.episodeId || '',
        modelSet: entry.modelSet || '',
        modelVersion: entry.modelVersion || '',
        classes: session.classes || [],
        engines: session.engines || [],
        steps: 0,
        identification: null,
      },
      steps: (record.steps || []).map(stepEvent),
      identifications: (record.identifications || [])
        .filter((r) => r.identification)
        .map((r) => identificationEvent(r.identification)),
    };
  }

  function when(us) { return us ? new Date(Number(us) / 1000).toLocaleString() : '–'; }

  // The episode's line: robot, site, model, when, how it ended.
  function describe(answer) {
    const e = answer.entry || {};
    return [
      'recording #' + e.recordId,
      e.robotId ? 'robot ' + e.robotId : 'no robot id',
      e.site ? 'site ' + e.site : '',
      (e.modelSet || '') + '/' + (e.modelVersion || ''),
      'started ' + when(e.startedAtUs),
      (e.steps || 0) + ' steps, ' + seconds(e.durationSeconds || 0),
      short(e.ending, 'KIND_').toLowerCase() + (e.truncated ? ', truncated' : ''),
    ].filter((part) => part !== '').join(' · ');
  }

  // The label line: the latest feedback or that none was given.
  function showLabel(label, count) {
    const line = $('feedback-label');
    line.dataset.cause = label ? label.cause : '';
    if (!label) {
      line.replaceChildren('Waiting for a label.');
      return;
    }
    line.replaceChildren('Labelled ', causeSpan(label.cause),
      label.onsetSeconds != null ? ' from ' + seconds(label.onsetSeconds) : '',
      ' by ' + (label.principal || '?') + ', ' + when(label.atUs),
      label.note ? ' (“' + label.note + '”)' : '',
      count > 1 ? ' · ' + count + ' feedbacks, the latest wins' : '');
  }

  // What the form says after a send: `kind` ok or refused, and the text.
  function result(kind, text, status) {
    const line = $('feedback-result');
    line.className = kind === 'ok' ? 'feedback-ok' : 'warning';
    line.dataset.status = String(status);
    line.replaceChildren(text);
    line.hidden = false;
  }

  // The form, filled for `answer`: the served verdict to confirm, the
  // model's classes (or a new name) to correct it with.
  function showFeedback(answer, events) {
    const form = $('feedback');
    const entry = answer.entry || {};
    const classes = events.snapshot.classes;
    const last = events.identifications[events.identifications.length - 1];
    const served = last ? (last.unknown ? 'UNKNOWN' : last.cause) : '';
    const id = entry.recordId != null ? '#' + entry.recordId : entry.episodeId;
    form.dataset.record = String(entry.recordId);
    form.dataset.duration = String(entry.durationSeconds || 0);
    form.dataset.count = String(entry.feedbackCount || 0);
    showLabel(entry.label, entry.feedbackCount || 0);
    const confirm = $('feedback-confirm');
    confirm.textContent = served ? 'Confirm: ' + served : 'Nothing to confirm';
    confirm.disabled = !served || served === 'UNKNOWN';
    confirm.title = served === 'UNKNOWN' ? 'UNKNOWN is no cause: correct it with the cause it was' : '';
    const select = $('feedback-cause');
    select.replaceChildren(...classes.map((c) => el('option', { value: c }, c)),
      el('option', { value: '' }, 'a new cause…'));
    select.value = served && classes.includes(served) ? served : (classes[1] || '');
    $('feedback-new').value = '';
    $('feedback-onset').value = last && last.onsetT != null ? last.onsetT.toFixed(1) : '';
    $('feedback-note').value = '';
    $('feedback-result').hidden = true;
    newCauseShown();
    form.hidden = false;

    confirm.onclick = () => {
      const body = { cause: served };
      if (!isSafe(served) && last && last.onsetT != null) body.onset_seconds = last.onsetT;
      send(id, body);
    };
    form.onsubmit = (event) => {
      event.preventDefault();
      const cause = select.value || $('feedback-new').value.trim();
      const body = { cause };
      const onset = $('feedback-onset').value.trim();
      if (onset !== '') body.onset_seconds = Number(onset);
      const note = $('feedback-note').value.trim();
      if (note) body.note = note;
      send(id, body);
    };
  }

  function newCauseShown() {
    $('feedback-new-label').hidden = $('feedback-cause').value !== '';
  }

  // Sends the feedback and says what the server answered.
  async function send(id, body) {
    const sentToken = auth.token;
    $('feedback').dataset.sending = '1';
    let answer;
    try {
      answer = await postJson('/v1/history/' + encodeURIComponent(id) + '/feedback', body);
    } catch (error) {
      result('refused', 'The feedback was not sent: ' + error.message, 0);
      return;
    } finally {
      $('feedback').dataset.sending = '';
    }
    const said = errorMessage(answer.body, 'HTTP ' + answer.status);
    if (answer.status === 200) {
      const stored = JSON.parse(answer.body).feedback || {};
      const count = Number($('feedback').dataset.count || 0) + 1;
      $('feedback').dataset.count = String(count);
      showLabel(stored, count);
      result('ok', 'Saved: ' + stored.cause +
        (stored.onsetSeconds != null ? ' from ' + seconds(stored.onsetSeconds) : '') +
        ', by ' + stored.principal + '.', 200);
    } else if (answer.status === 401) {
      result('refused', 'The server wants a token (' + said + ').', 401);
      refused(401, answer.body, sentToken);
    } else if (answer.status === 403) {
      result('refused', 'The server refused the feedback: ' + said +
        '. Labels need a token with the label scope.', 403);
      const other = el('button', { type: 'button' }, 'Use another token');
      other.onclick = () => askForToken('A token with the label scope sends feedback (' + said + ').',
        '403');
      $('feedback-result').append(' ', other);
    } else {
      result('refused', 'The server refused the feedback: ' + said + '.', answer.status);
    }
  }

  $('feedback-cause').addEventListener('change', newCauseShown);

  window.WentwrongRecord = { toEvents, describe, showFeedback };
}());
