"""The request stream of a recorded episode and its derived plan events,
as the C++ client (clients/cpp/episode_requests.h) builds them."""

import unittest

import wentwrong_client as ww
from wentwrong.v1 import dataset_pb2
from wentwrong.v1 import observation_pb2 as obs
from wentwrong.v1 import service_pb2

Plan = service_pb2.PlanEvent


def action(type_=obs.ACTION_TYPE_UNSPECIFIED, phase=0, target="",
           support=""):
    return obs.ActionState(type=type_, phase=phase, target=target,
                           support=support)


def episode_of(actions):
    steps = [dataset_pb2.EpisodeStep(
        label="SAFE", observation=obs.Observation(
            t=0.1 * i, manipulation=obs.ManipulationObservation(action=a)))
        for i, a in enumerate(actions)]
    return ww.Episode(dataset_pb2.EpisodeInfo(id="ep", steps=len(steps)),
                      steps)


PICK = obs.ACTION_TYPE_PICK_UP
PUT = obs.ACTION_TYPE_PUT_DOWN_ON


class EpisodeRequestsTest(unittest.TestCase):

    def test_start_observations_end_with_consecutive_seqs(self):
        episode = episode_of([action()] * 4)
        requests = ww.episode_requests(
            episode, model_set="default", engines=["lstm", "hmm"],
            start_options={"identify_at_end_only": True})
        self.assertEqual([r.seq for r in requests], list(range(1, 7)))
        self.assertEqual([r.WhichOneof("kind") for r in requests],
                         ["start"] + ["observation"] * 4 + ["end"])
        start = requests[0].start
        self.assertEqual(start.episode_id, "ep")
        self.assertEqual(start.model_set, "default")
        self.assertEqual(list(start.engines), ["lstm", "hmm"])
        self.assertTrue(start.options.identify_at_end_only)
        self.assertEqual([r.observation for r in requests[1:5]],
                         [s.observation for s in episode.steps])
        self.assertEqual(ww.episode_requests(episode, episode_id="robot-7")[
            0].start.episode_id, "robot-7")

    def test_plan_events_before_the_observation_where_they_show(self):
        actions = [action(),
                   action(PICK, 1, "block_a"),
                   action(PICK, 2, "block_a"),
                   action(PICK, 2, "block_a"),
                   action(PUT, 1, "block_a", "block_b"),
                   action(PUT, 1, "block_a", "block_c"),
                   action()]
        requests = ww.episode_requests(episode_of(actions), plan_events=True)
        kinds = [r.WhichOneof("kind") if r.WhichOneof("kind") != "plan" else
                 Plan.Kind.Name(r.plan.kind) for r in requests]
        self.assertEqual(kinds, [
            "start", "observation",
            "KIND_ACTION_START", "observation",
            "KIND_ACTION_PHASE", "observation",
            "observation",
            "KIND_ACTION_END", "KIND_ACTION_START", "observation",
            "KIND_ACTION_END", "KIND_ACTION_START", "observation",
            "KIND_ACTION_END", "observation",
            "end"])
        self.assertEqual([r.seq for r in requests],
                         list(range(1, len(requests) + 1)))
        for i, r in enumerate(requests):
            if r.WhichOneof("kind") == "plan":
                following = next(n.observation for n in requests[i + 1:]
                                 if n.WhichOneof("kind") == "observation")
                self.assertEqual(r.plan.t, following.t)
        self.assertEqual(requests[2].plan.action, actions[1])
        self.assertEqual(requests[11].plan.action.support, "block_c")
        self.assertFalse(requests[13].plan.HasField("action"))

    def test_plan_events_between(self):
        self.assertEqual(ww.plan_events_between(action(), action(), 1.0), [])
        self.assertEqual(ww.plan_events_between(
            action(PICK, 3, "x"), action(PICK, 3, "x"), 1.0), [])
        events = ww.plan_events_between(action(PICK, 5, "x"),
                                        action(PICK, 5, "y"), 2.5)
        self.assertEqual([e.kind for e in events],
                         [Plan.KIND_ACTION_END, Plan.KIND_ACTION_START])
        self.assertEqual(events[1].action.target, "y")
        self.assertTrue(all(e.t == 2.5 for e in events))

    def test_identify_request_holds_the_same_stream(self):
        actions = [action(), action(PICK, 1, "a"), action(PICK, 2, "a")]
        episode = episode_of(actions)
        request = ww.identify_request(episode, plan_events=True,
                                      engines=["crf-arow"], include_steps=True)
        self.assertEqual(list(request.start.engines), ["crf-arow"])
        self.assertTrue(request.include_steps)
        self.assertEqual(list(request.observations),
                         [s.observation for s in episode.steps])
        self.assertEqual([p.kind for p in request.plan_events],
                         [Plan.KIND_ACTION_START, Plan.KIND_ACTION_PHASE])
        from_requests = ww.identify_request_from(
            ww.episode_requests(episode, plan_events=True,
                                engines=["crf-arow"]), include_steps=True)
        self.assertEqual(from_requests, request)

    def test_identify_request_from_needs_start_first(self):
        requests = ww.episode_requests(episode_of([action()]))
        with self.assertRaisesRegex(ValueError,
                                    "requests.0. must be a Start.*observation"):
            ww.identify_request_from(requests[1:])


if __name__ == "__main__":
    unittest.main()
