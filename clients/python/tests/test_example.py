"""examples/replay_dataset.py against a live wentwrongd: the sample data
set replayed, one episode file, and the exit codes of its failures."""

import os
import socket
import subprocess
import sys
import unittest

from live_server import LiveServer
from live_server import SAMPLE_DIR

EXAMPLE = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..",
                       "examples", "replay_dataset.py")
SERVER = None


def setUpModule():
    global SERVER
    SERVER = LiveServer().start()


def tearDownModule():
    SERVER.stop()


def replay(*args):
    return subprocess.run([sys.executable, EXAMPLE, *args],
                          capture_output=True, text=True, timeout=120,
                          check=False)


class ReplayExampleTest(unittest.TestCase):

    def test_replays_the_sample(self):
        run = replay("--server", SERVER.target, SAMPLE_DIR, "--plan-events")
        self.assertEqual(run.returncode, 0, run.stderr)
        self.assertIn(f"== replaying 9 episodes to {SERVER.target}",
                      run.stdout)
        self.assertIn("== summary: 9 episodes streamed, 0 failed", run.stdout)
        self.assertIn("consensus  9/9 (100.0%)", run.stdout)
        self.assertIn("detection: 6/6 anomalous episodes detected (100.0%); "
                      "0/3 safe episodes flagged", run.stdout)
        self.assertEqual(run.stdout.count("  consensus  "), 9 + 1)

    def test_one_episode_file(self):
        run = replay("--server", SERVER.target, "--engines", "crf-arow",
                     os.path.join(SAMPLE_DIR, "episodes",
                                  "ep004-dis-pick.jsonl"))
        self.assertEqual(run.returncode, 0, run.stderr)
        self.assertIn("ep004-dis-pick (pick, 124 steps)  truth DIS at 4.80 s "
                      "(step 48)", run.stdout)
        self.assertIn("  consensus  DIS (agrees)", run.stdout)
        self.assertNotIn("lstm", run.stdout)

    def test_replicas_the_first_dead(self):
        with socket.socket() as s:  # a port nothing listens on
            s.bind(("127.0.0.1", 0))
            dead = f"127.0.0.1:{s.getsockname()[1]}"
        run = replay("--server", f"{dead},{SERVER.target}",
                     "--initial-backoff", "0.01", os.path.join(
                         SAMPLE_DIR, "episodes", "ep004-dis-pick.jsonl"))
        self.assertEqual(run.returncode, 0, run.stderr)
        self.assertIn(f"  stream broke on {dead} UNAVAILABLE: ", run.stdout)
        self.assertIn("  consensus  DIS (agrees)", run.stdout)
        run = replay("--server", SERVER.target, "--max-attempts", "0",
                     SAMPLE_DIR)
        self.assertEqual(run.returncode, 2)
        self.assertIn("RetryPolicy.max_attempts must be an int >= 1",
                      run.stderr)

    def test_failures(self):
        run = replay("--server", SERVER.target, "--model-set", "nope",
                     os.path.join(SAMPLE_DIR, "episodes",
                                  "ep001-safe-pick.jsonl"))
        self.assertEqual(run.returncode, 1)
        self.assertIn("stream failed: StreamEpisode to", run.stdout)
        self.assertIn('model set "nope"', run.stdout)
        self.assertIn("0 episodes streamed, 1 failed", run.stdout)
        run = replay("--server", SERVER.target, os.path.join(SAMPLE_DIR,
                                                             "dataset.json"))
        self.assertEqual(run.returncode, 1)
        self.assertIn("neither a data set folder", run.stderr)
        self.assertEqual(replay(SAMPLE_DIR).returncode, 2)  # no --server


if __name__ == "__main__":
    unittest.main()
