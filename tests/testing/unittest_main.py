"""Runs Python unittest modules for ctest: exit 0 when every test passed, 1 on a failure or an
error, and 77 (ctest's SKIP_RETURN_CODE for these tests) when none failed but any was skipped,
so that ctest reports the test as skipped (with the reasons printed here), never as passed.

    /usr/bin/python3 tests/testing/unittest_main.py MODULE [MODULE ...]   (run in the module's dir)
"""

import os
import sys
import unittest

SKIPPED = 77


def main(argv):
    if len(argv) < 2:
        print("usage: unittest_main.py MODULE [MODULE ...]", file=sys.stderr)
        return 2
    sys.path.insert(0, os.getcwd())
    suite = unittest.defaultTestLoader.loadTestsFromNames(argv[1:])
    result = unittest.TextTestRunner(verbosity=2).run(suite)
    if not result.wasSuccessful():
        return 1
    if result.testsRun == 0:
        print("no tests ran", file=sys.stderr)
        return 1
    if result.skipped:
        for test, reason in result.skipped:
            print(f"SKIPPED {test.id()}: {reason}", file=sys.stderr)
        return SKIPPED
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
