"""docs/python.md's worked example (a camera on an arm), extracted from the page and run against
a real server, then checked against the motion it describes, so that the page stays true."""

import contextlib
import io
import os
import re

import numpy as np

import frametree
from frametree import Transform

SECTION = "## Worked example"


def example_code(repo_dir):
    with open(os.path.join(repo_dir, "docs", "python.md"), encoding="utf-8") as f:
        text = f.read()
    start = text.index(SECTION)
    end = text.find("\n## ", start + len(SECTION))
    section = text[start:end if end >= 0 else None]
    blocks = re.findall(r"```python\n(.*?)```", section, flags=re.S)
    assert blocks, "the worked example has no python code block"
    return "\n".join(blocks)


def test_the_worked_example_runs_and_is_right(start_server, repo_dir, monkeypatch):
    s = start_server()
    monkeypatch.setenv("FRAMETREE_SERVER", s.address)  # the example's Client() reads it
    code = example_code(repo_dir)
    namespace = {"__name__": "docs_python_example"}
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile(code, "docs/python.md (worked example)", "exec"), namespace)
    assert "camera origin in the world:" in out.getvalue()

    # The motion the page describes, computed here independently: 0.455 s is halfway between
    # the samples k = 45 and k = 46; the screw of each step is about and along z through the
    # origin, so ScLERP halfway is the yaw and the lift at k = 45.5.
    k = 45.5
    X_base_wrist = Transform.from_rpy(0.0, 0.0, (np.pi / 2) * k / 99,
                                      translation=(0.0, 0.0, 1.0 + 0.5 * k / 99))
    X_world_camera = (Transform(translation=(2.0, 0.0, 0.0)) @ X_base_wrist
                      @ Transform.from_rpy(0.0, np.pi / 2, 0.0, translation=(0.0, 0.0, 0.05)))
    assert namespace["X_world_camera"].isclose(X_world_camera, atol=1e-9)
    cloud_camera = namespace["cloud_camera"]
    cloud_world = namespace["cloud_world"]
    assert cloud_world.shape == (10_000, 3) and cloud_world.dtype == np.float64
    np.testing.assert_allclose(cloud_world, X_world_camera.apply(cloud_camera.astype(np.float64)),
                               rtol=0, atol=1e-9)
    # The example's writes are on the server: the wrist holds its 100 samples and one more.
    with frametree.Client(s.address) as c:
        wrist = c.get_frame("wrist").frame
        assert wrist.kind == "dynamic" and wrist.sample_count == 101
        assert c.get_frame("camera").frame.authority == "setup"
    namespace["client"].close()
