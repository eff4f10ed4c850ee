"""The request stream of a recorded episode: what a robot would have sent
wentwrongd while it ran the episode (service.proto, StreamEpisode), as
the C++ client builds it (clients/cpp/episode_requests.h).
"""

from wentwrong_client.proto import observation_pb2
from wentwrong_client.proto import service_pb2

_PlanEvent = service_pb2.PlanEvent


def start_message(episode_id, *, model_set="", engines=(),
                  start_options=None):
    """A Start: the episode's id, the model set (empty: the server's
    default), the engines (empty: every engine of the set) and the
    StartOptions (a message, a dict of its fields, or None: defaults)."""
    if isinstance(start_options, dict):
        start_options = service_pb2.StartOptions(**start_options)
    return service_pb2.Start(episode_id=episode_id, model_set=model_set,
                             engines=list(engines),
                             options=start_options)


def _same_action(a, b):
    return a.type == b.type and a.target == b.target and a.support == b.support


def plan_events_between(previous, current, t):
    """The plan events between two consecutive recorded actions.

    `previous` is the ActionState at the step before, `current` the one at
    time `t`. An ACTION_END when an action was running and another starts
    or none runs, an ACTION_START carrying `current` when one starts (type,
    target or support changed), or an ACTION_PHASE carrying `current` when
    only the phase changed; none when the actions are equal.
    """
    unspecified = observation_pb2.ACTION_TYPE_UNSPECIFIED
    was_running = previous.type != unspecified
    runs = current.type != unspecified
    if _same_action(previous, current):
        if runs and previous.phase != current.phase:
            return [_PlanEvent(t=t, kind=_PlanEvent.KIND_ACTION_PHASE,
                               action=current)]
        return []
    events = []
    if was_running:
        events.append(_PlanEvent(t=t, kind=_PlanEvent.KIND_ACTION_END))
    if runs:
        events.append(_PlanEvent(t=t, kind=_PlanEvent.KIND_ACTION_START,
                                 action=current))
    return events


def timeline(episode, *, plan_events=False):
    """The episode's observations, with the derived plan events before the
    observation they belong to when `plan_events`: a list of Observation
    and PlanEvent messages in stream order."""
    items = []
    previous = observation_pb2.ActionState()  # no action before step 0
    for step in episode.steps:
        observation = step.observation
        if plan_events and observation.HasField("manipulation"):
            action = observation.manipulation.action
            items.extend(plan_events_between(previous, action, observation.t))
            previous = action
        items.append(observation)
    return items


def episode_requests(episode, *, episode_id=None, model_set="", engines=(),
                     start_options=None, plan_events=False):
    """The EpisodeRequests of `episode` (a dataset.Episode) in stream order.

    Start (seq 1; episode_id defaults to the episode's own id), then one
    Observation per step (with the derived plan events before it when
    `plan_events`), seq 2, 3, ... without gaps, then End (the last seq).
    Never fails: the episode is sent as recorded and the server judges it.
    """
    start = start_message(episode_id or episode.info.id, model_set=model_set,
                          engines=engines, start_options=start_options)
    requests = [service_pb2.EpisodeRequest(seq=1, start=start)]
    for item in timeline(episode, plan_events=plan_events):
        seq = len(requests) + 1
        if isinstance(item, _PlanEvent):
            requests.append(service_pb2.EpisodeRequest(seq=seq, plan=item))
        else:
            requests.append(service_pb2.EpisodeRequest(seq=seq,
                                                       observation=item))
    requests.append(service_pb2.EpisodeRequest(seq=len(requests) + 1,
                                               end=service_pb2.End()))
    return requests


def identify_request(episode, *, episode_id=None, model_set="", engines=(),
                     start_options=None, plan_events=False,
                     include_steps=False):
    """The IdentifyRequest of `episode`: the same Start, observations and
    (with `plan_events`) derived plan events as episode_requests, for the
    whole-episode call."""
    start = start_message(episode_id or episode.info.id, model_set=model_set,
                          engines=engines, start_options=start_options)
    request = service_pb2.IdentifyRequest(start=start,
                                          include_steps=include_steps)
    for item in timeline(episode, plan_events=plan_events):
        if isinstance(item, _PlanEvent):
            request.plan_events.append(item)
        else:
            request.observations.append(item)
    return request


def identify_request_from(requests, *, include_steps=False):
    """The IdentifyRequest of a request stream: its Start (which must come
    first), observations, plan events and raw samples in order; End and
    seq numbers are dropped. ValueError when the first is not a Start or a
    kind has no place in an IdentifyRequest."""
    requests = list(requests)
    if not requests or requests[0].WhichOneof("kind") != "start":
        got = requests[0].WhichOneof("kind") if requests else "nothing"
        raise ValueError(f"requests[0] must be a Start for Identify, got {got}")
    request = service_pb2.IdentifyRequest(start=requests[0].start,
                                          include_steps=include_steps)
    fields = service_pb2.IdentifyRequest.DESCRIPTOR.fields_by_name
    for i, r in enumerate(requests[1:], start=1):
        kind = r.WhichOneof("kind")
        if kind == "observation":
            request.observations.append(r.observation)
        elif kind == "plan":
            request.plan_events.append(r.plan)
        elif kind == "raw" and "raw_samples" in fields:
            request.raw_samples.append(r.raw)
        elif kind != "end":
            raise ValueError(f"requests[{i}] (seq {r.seq}) is a {kind}, "
                             "which an IdentifyRequest cannot hold")
    return request
