"""scripts/check_layering.py: the checkout's includes all point down the
layers, and an include that points up is caught."""

import os
import subprocess
import sys
import tempfile
import unittest

SOURCE = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
CHECK = os.path.join(SOURCE, "scripts", "check_layering.py")


def check(root):
    return subprocess.run([sys.executable, CHECK, root], capture_output=True,
                          text=True, timeout=60)


def write(root, path, text):
    os.makedirs(os.path.dirname(os.path.join(root, path)), exist_ok=True)
    with open(os.path.join(root, path), "w") as f:
        f.write(text)


class LayeringTest(unittest.TestCase):
    def test_the_checkout_points_down(self):
        checked = check(SOURCE)
        self.assertEqual(checked.returncode, 0, checked.stdout + checked.stderr)

    def test_an_include_that_points_up_is_named(self):
        with tempfile.TemporaryDirectory() as root:
            write(root, "engine/core/a.h", '#include "common/flags.h"\n')
            write(root, "service/b.cc", '#include "engine/core/a.h"\n')
            write(root, "service/store/c.cc", '#include "wentwrong/v1/x.pb.h"\n')
            self.assertEqual(check(root).returncode, 0)
            write(root, "service/main.cc", '#include <map>\n#include "clients/cli/x.h"\n')
            write(root, "service/store/d.cc", '#include "service/session.h"\n')
            write(root, "engine/e.cc", '  #  include "sim/world.h"\n')
            checked = check(root)
            self.assertEqual(checked.returncode, 1)
            self.assertIn("service/main.cc:2: service/ includes clients/cli/x.h", checked.stdout)
            self.assertIn("service/store/d.cc:1: service/store/ includes service/session.h",
                          checked.stdout)
            self.assertIn("engine/e.cc:1: engine/ includes sim/world.h", checked.stdout)
            self.assertIn("3 include(s)", checked.stdout)


if __name__ == "__main__":
    unittest.main()
