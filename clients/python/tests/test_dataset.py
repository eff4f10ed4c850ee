"""The data set reader: the shipped sample read whole, and malformed files
refused with the file and line named."""

import json
import os
import shutil
import tempfile
import unittest

import wentwrong_client as ww
from live_server import SAMPLE_DIR


def step_line(t, label="SAFE", **manipulation):
    m = {"laser_distance_m": 0.3, "gripper": "GRIPPER_STATE_OPEN",
         "objects": [{"id": "block_a", "type": "block",
                      "existence": "EXISTENCE_YES"}]}
    m.update(manipulation)
    return json.dumps({"observation": {"t": t, "manipulation": m},
                       "label": label})


class TinyDataset:
    """A two-episode data set in a temp folder, its files editable."""

    def __init__(self):
        self.dir = tempfile.mkdtemp(prefix="wentwrong-py-dataset-")
        os.mkdir(os.path.join(self.dir, "episodes"))
        self.write("dataset.json", [json.dumps(
            {"name": "tiny", "classes": ["SAFE", "LOC"],
             "observation_kind": "manipulation"})])
        self.write("manifest.jsonl", [
            json.dumps({"id": "a", "scenario": "pick", "cause": "SAFE",
                        "steps": 3}),
            json.dumps({"id": "b", "scenario": "push", "cause": "LOC",
                        "onset_t": 0.2, "onset_step": 2, "steps": 3})])
        self.write("episodes/a.jsonl", [step_line(0.0), step_line(0.1),
                                        step_line(0.2)])
        self.write("episodes/b.jsonl", [step_line(0.0), step_line(0.1),
                                        step_line(0.2, "LOC")])

    def path(self, name):
        return os.path.join(self.dir, name)

    def write(self, name, lines):
        with open(self.path(name), "w") as f:
            f.write("\n".join(lines) + "\n")

    def replace_line(self, name, number, text):
        with open(self.path(name)) as f:
            lines = f.read().splitlines()
        lines[number - 1] = text
        self.write(name, lines)

    def remove(self):
        shutil.rmtree(self.dir)


class SampleTest(unittest.TestCase):

    def test_reads_the_sample_in_manifest_order(self):
        dataset = ww.read_dataset(SAMPLE_DIR)
        self.assertEqual(list(dataset.info.classes),
                         ["SAFE", "LOC", "DIS", "UNB"])
        self.assertEqual(dataset.safe_class, "SAFE")
        with open(os.path.join(SAMPLE_DIR, "manifest.jsonl")) as f:
            manifest = [json.loads(line) for line in f if line.strip()]
        self.assertEqual([e.id for e in dataset.episodes],
                         [m["id"] for m in manifest])
        for episode, entry in zip(dataset.episodes, manifest):
            self.assertEqual(len(episode.steps), entry["steps"])
            self.assertEqual(episode.info.cause, entry["cause"])
            times = [s.observation.t for s in episode.steps]
            self.assertEqual(times, sorted(set(times)))

    def test_one_episode_file_keeps_its_manifest_truth(self):
        dataset = ww.read_episodes(
            os.path.join(SAMPLE_DIR, "episodes", "ep004-dis-pick.jsonl"))
        self.assertEqual([e.id for e in dataset.episodes], ["ep004-dis-pick"])
        episode = dataset.episodes[0]
        self.assertEqual(episode.info.cause, "DIS")
        self.assertEqual(episode.info.onset_step, 48)
        self.assertEqual(len(episode.steps), 124)


class MalformedTest(unittest.TestCase):

    def setUp(self):
        self.data = TinyDataset()
        self.addCleanup(self.data.remove)

    def assertRefused(self, file, line, *fragments):
        with self.assertRaises(ww.DatasetError) as caught:
            ww.read_dataset(self.data.dir)
        error = caught.exception
        self.assertEqual(error.path, self.data.path(file))
        self.assertEqual(error.line, line)
        where = self.data.path(file) + (f":{line}: " if line else ": ")
        self.assertTrue(str(error).startswith(where), str(error))
        for fragment in fragments:
            self.assertIn(fragment, str(error))
        return error

    def test_the_tiny_set_itself_is_fine(self):
        dataset = ww.read_dataset(self.data.dir)
        self.assertEqual([len(e.steps) for e in dataset.episodes], [3, 3])
        self.assertEqual(dataset.episodes[1].info.onset_step, 2)

    def test_a_line_that_is_not_json(self):
        self.data.replace_line("episodes/b.jsonl", 2, '{"observation": {"t"')
        self.assertRefused("episodes/b.jsonl", 2, "invalid JSON")

    def test_an_unknown_field(self):
        self.data.replace_line("episodes/a.jsonl", 3, step_line(
            0.2, laser=0.1))
        self.assertRefused("episodes/a.jsonl", 3, "invalid JSON", "laser")

    def test_a_number_that_is_not_finite(self):
        line = step_line(0.2).replace('"laser_distance_m": 0.3',
                                      '"laser_distance_m": "NaN"')
        self.data.replace_line("episodes/a.jsonl", 3, line)
        self.assertRefused(
            "episodes/a.jsonl", 3,
            "observation.manipulation.laser_distance_m is nan; every number "
            "must be finite")

    def test_a_label_outside_the_classes(self):
        self.data.replace_line("episodes/b.jsonl", 1, step_line(0.0, "FIRE"))
        self.assertRefused("episodes/b.jsonl", 1, 'label "FIRE"',
                           "(SAFE, LOC)")

    def test_times_that_do_not_increase(self):
        self.data.replace_line("episodes/a.jsonl", 3, step_line(0.1))
        self.assertRefused("episodes/a.jsonl", 3,
                           "observation.t 0.1 does not increase")

    def test_repeated_object_ids_and_phases_past_six(self):
        line = json.loads(step_line(0.1))
        objects = line["observation"]["manipulation"]["objects"]
        objects.append(dict(objects[0]))
        self.data.replace_line("episodes/a.jsonl", 2, json.dumps(line))
        self.assertRefused("episodes/a.jsonl", 2,
                           'objects[1].id "block_a" repeats objects[0]')
        self.data.replace_line("episodes/a.jsonl", 2, step_line(
            0.1, action={"type": "ACTION_TYPE_PUSH", "phase": 7}))
        self.assertRefused("episodes/a.jsonl", 2, "action.phase is 7")

    def test_a_step_count_that_does_not_match(self):
        self.data.write("episodes/b.jsonl", [step_line(0.0), step_line(0.1)])
        error = self.assertRefused("manifest.jsonl", 2,
                                   "steps is 3 but the episode has 2 steps")
        self.assertIn("b.jsonl", str(error))

    def test_a_manifest_entry_without_its_file(self):
        os.remove(self.data.path("episodes/b.jsonl"))
        self.assertRefused("manifest.jsonl", 2, 'episode "b" has no file')

    def test_duplicate_and_unsafe_ids(self):
        self.data.replace_line("manifest.jsonl", 2, json.dumps(
            {"id": "a", "cause": "SAFE", "steps": 3}))
        self.assertRefused("manifest.jsonl", 2,
                           'duplicate id "a" (first on line 1)')
        self.data.replace_line("manifest.jsonl", 2, json.dumps(
            {"id": "../b", "cause": "SAFE", "steps": 3}))
        self.assertRefused("manifest.jsonl", 2, "not a safe file name")

    def test_blank_lines_count_for_line_numbers(self):
        with open(self.data.path("episodes/a.jsonl")) as f:
            lines = f.read().splitlines()
        lines[2] = '{"label": 7}'
        self.data.write("episodes/a.jsonl", [lines[0], "", lines[1], lines[2]])
        self.assertRefused("episodes/a.jsonl", 4, "invalid JSON")

    def test_dataset_json_without_classes(self):
        self.data.write("dataset.json", ['{"name": "x", '
                                         '"observation_kind": "manipulation"}'])
        self.assertRefused("dataset.json", None, "classes is empty")

    def test_a_line_over_the_limit(self):
        with self.assertRaises(ww.DatasetError) as caught:
            ww.read_dataset(self.data.dir, max_line_bytes=64)
        self.assertIn("longer than 64 bytes (max_line_bytes)",
                      str(caught.exception))

    def test_one_episode_file_reads_only_that_episode(self):
        self.data.replace_line("episodes/b.jsonl", 2, "not json")
        dataset = ww.read_episodes(self.data.path("episodes/a.jsonl"))
        self.assertEqual([e.id for e in dataset.episodes], ["a"])
        with self.assertRaises(ww.DatasetError) as caught:
            ww.read_episodes(self.data.path("episodes/b.jsonl"))
        self.assertEqual(caught.exception.line, 2)
        self.data.write("episodes/c.jsonl", [step_line(0.0)])
        with self.assertRaises(ww.DatasetError) as caught:
            ww.read_episodes(self.data.path("episodes/c.jsonl"))
        self.assertIn('episode "c" is not in the manifest',
                      str(caught.exception))

    def test_neither_a_folder_nor_an_episode_file(self):
        with self.assertRaises(ww.DatasetError) as caught:
            ww.read_episodes(self.data.path("manifest.jsonl"))
        self.assertIn("neither a data set folder nor an episodes/<id>.jsonl "
                      "file", str(caught.exception))


if __name__ == "__main__":
    unittest.main()
